"""The xr1 policy node alone, for a real robot (wall-clock time, dry run unless told).

    ros2 launch xr1_bringup policy.launch.py checkpoint:=DIR dry_run:=false [record:=BAG_DIR]

Expects the robot's drivers to publish the camera, /joint_states topics and a ros2_control
joint_trajectory_controller to accept /joint_trajectory_controller/joint_trajectory.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import LaunchConfigurationNotEquals
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare("xr1_bringup"), "config"])
    arg = LaunchConfiguration
    return LaunchDescription([
        DeclareLaunchArgument("node_params", default_value=PathJoinSubstitution([config, "node.yaml"]),
                              description="params file of the policy node"),
        DeclareLaunchArgument("checkpoint", default_value="", description="checkpoint directory"),
        DeclareLaunchArgument("dry_run", default_value="true", choices=["true", "false"],
                              description="compute everything but publish no command"),
        DeclareLaunchArgument("use_sim_time", default_value="false", choices=["true", "false"]),
        DeclareLaunchArgument("record", default_value="",
                              description="record the episode into this new bag directory"),
        Node(package="xr1_policy_node", executable="xr1_policy_node", name="xr1_policy_node",
             output="screen",
             # --config gives the defaults; ROS parameters (file, then these) win, as usual.
             arguments=["--config", arg("node_params"), "--checkpoint", arg("checkpoint")],
             parameters=[arg("node_params"), {"dry_run": arg("dry_run"),
                                              "use_sim_time": arg("use_sim_time")}]),
        Node(package="xr1_policy_node", executable="recording", name="xr1_recorder",
             output="screen", condition=LaunchConfigurationNotEquals("record", ""),
             arguments=["record", "--out", arg("record")]),
    ])
