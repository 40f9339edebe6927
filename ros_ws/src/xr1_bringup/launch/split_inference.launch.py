"""Split inference: the model on a GPU machine, the 100 Hz control loop on the robot.

On the GPU machine (publishes /xr1/action_chunk from the robot's observations):
    ros2 launch xr1_bringup split_inference.launch.py role:=inference checkpoint:=DIR
On the robot (executes the chunks: IK, smoothing, safety, commands):
    ros2 launch xr1_bringup split_inference.launch.py role:=executor [with_sim:=true]

Both machines need the same ROS_DOMAIN_ID and a network on which DDS discovery works (see
docs/ROS.md); with_sim:=true also starts the MuJoCo bridge next to the executor, on sim time.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare("xr1_bringup"), "config"])
    arg = LaunchConfiguration
    return LaunchDescription([
        DeclareLaunchArgument("role", choices=["inference", "executor"],
                              description="which half of the policy node runs here"),
        DeclareLaunchArgument("node_params", default_value=PathJoinSubstitution([config, "node.yaml"])),
        DeclareLaunchArgument("sim_params", default_value=PathJoinSubstitution([config, "sim.yaml"])),
        DeclareLaunchArgument("checkpoint", default_value="", description="checkpoint directory"),
        DeclareLaunchArgument("with_sim", default_value="false", choices=["true", "false"],
                              description="also start the MuJoCo bridge here (executor side)"),
        DeclareLaunchArgument("use_sim_time", default_value="false", choices=["true", "false"],
                              description="true when the robot is the sim bridge"),
        Node(package="sim_bridge", executable="sim_bridge", name="sim_bridge", output="screen",
             arguments=["--config", arg("sim_params")], condition=IfCondition(arg("with_sim"))),
        # Named by role so both halves can share one ROS graph without a name clash.
        Node(package="xr1_policy_node", executable="xr1_policy_node",
             name=["xr1_policy_", arg("role")], output="screen",
             arguments=["--config", arg("node_params"), "--role", arg("role"),
                        "--checkpoint", arg("checkpoint")],
             parameters=[{"use_sim_time": arg("use_sim_time")}]),
    ])
