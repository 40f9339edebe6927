"""MuJoCo sim bridge + xr1 policy node on sim time (the bridge publishes /clock).

    ros2 launch xr1_bringup sim.launch.py [checkpoint:=DIR] [seed:=N] [record:=BAG_DIR]

The same processes and parameters that `make demo` starts without ROS launch.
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
        DeclareLaunchArgument("sim_params", default_value=PathJoinSubstitution([config, "sim.yaml"]),
                              description="params file of the sim bridge (sim_bridge: ros__parameters)"),
        DeclareLaunchArgument("node_params", default_value=PathJoinSubstitution([config, "node.yaml"]),
                              description="params file of the policy node"),
        DeclareLaunchArgument("checkpoint", default_value="",
                              description="checkpoint directory (empty: the one in node_params)"),
        DeclareLaunchArgument("seed", default_value="0", description="base seed of the episodes"),
        DeclareLaunchArgument("record", default_value="",
                              description="record the episode into this new bag directory"),
        Node(package="sim_bridge", executable="sim_bridge", name="sim_bridge", output="screen",
             arguments=["--config", arg("sim_params"), "--seed", arg("seed")]),
        Node(package="xr1_policy_node", executable="xr1_policy_node", name="xr1_policy_node",
             output="screen",
             # --config gives the defaults; ROS parameters (file, then these) win, as usual.
             arguments=["--config", arg("node_params"), "--checkpoint", arg("checkpoint")],
             parameters=[arg("node_params"), {"use_sim_time": True}]),
        Node(package="xr1_policy_node", executable="recording", name="xr1_recorder",
             output="screen", condition=LaunchConfigurationNotEquals("record", ""),
             arguments=["record", "--out", arg("record"), "--use-sim-time"]),
    ])
