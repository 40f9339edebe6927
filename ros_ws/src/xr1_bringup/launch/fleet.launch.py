"""A fleet: one inference node (GPU box) serving N robots, each robot running its executor.

On the GPU machine (one fleet node for robot1 .. robot4, requests batched):
    ros2 launch xr1_bringup fleet.launch.py robots:=4 checkpoint:=DIR
    ros2 launch xr1_bringup fleet.launch.py robots:=arm_a,arm_b checkpoint:=DIR   # by name
On each robot (its executor, in its namespace):
    ros2 launch xr1_bringup fleet.launch.py robots:=robot2 fleet:=false executors:=true
All in one place, with a MuJoCo bridge per robot (each sim's /clock in its namespace; the
nodes then run on the wall clock):
    ros2 launch xr1_bringup fleet.launch.py robots:=2 executors:=true with_sim:=true

`robots`: a number N (robot1 .. robotN) or a comma-separated list of namespaces. Every
machine needs the same ROS_DOMAIN_ID and working DDS discovery between them (docs/FLEET.md).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def robot_names(spec: str) -> list[str]:
    """`3` -> robot1, robot2, robot3; `a,b` -> a, b."""
    spec = spec.strip()
    if spec.isdigit():
        return [f"robot{i}" for i in range(1, int(spec) + 1)]
    return [name.strip().strip("/") for name in spec.split(",") if name.strip()]


def _nodes(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    robots = robot_names(arg("robots"))
    with_sim = arg("with_sim") == "true"
    # Several sims, one clock each: the nodes follow the wall clock and time inputs on receipt.
    clock = ({"use_sim_time": False, "time_base": "receive"} if with_sim
             else {"use_sim_time": arg("use_sim_time") == "true"})
    wall = [] if not with_sim else ["--set", "use_sim_time=false", "--set", "time_base=receive"]
    out = []
    if arg("fleet") == "true":
        out.append(Node(
            package="xr1_policy_node", executable="xr1_policy_node", name="xr1_policy_fleet",
            output="screen",
            arguments=["--config", arg("node_params"), "--role", "fleet",
                       "--set", f"robots=[{', '.join(robots)}]",
                       "--set", f"batch_window_s={arg('batch_window_s')}",
                       "--checkpoint", arg("checkpoint"), *wall],
            parameters=[clock]))
    for i, robot in enumerate(robots):
        remap = [("/clock", f"/{robot}/clock")] if with_sim else []
        if with_sim:
            out.append(Node(package="sim_bridge", executable="sim_bridge", name="sim_bridge",
                            namespace=robot, output="screen", remappings=remap,
                            arguments=["--config", arg("sim_params"), "--seed", str(i)]))
        if arg("executors") == "true":
            out.append(Node(package="xr1_policy_node", executable="xr1_policy_node",
                            name="xr1_policy_node", namespace=robot, output="screen",
                            remappings=remap,
                            arguments=["--config", arg("node_params"), "--role", "executor",
                                       *wall],
                            parameters=[clock]))
    return out


def generate_launch_description() -> LaunchDescription:
    config = PathJoinSubstitution([FindPackageShare("xr1_bringup"), "config"])
    return LaunchDescription([
        DeclareLaunchArgument("robots", default_value="2",
                              description="N (robot1 .. robotN) or namespaces, comma-separated"),
        DeclareLaunchArgument("checkpoint", default_value="", description="checkpoint directory"),
        DeclareLaunchArgument("node_params", default_value=PathJoinSubstitution([config, "node.yaml"])),
        DeclareLaunchArgument("sim_params", default_value=PathJoinSubstitution([config, "sim.yaml"])),
        DeclareLaunchArgument("batch_window_s", default_value="0.005",
                              description="requests due within this window go as one batch [s]"),
        DeclareLaunchArgument("fleet", default_value="true", choices=["true", "false"],
                              description="start the fleet inference node here"),
        DeclareLaunchArgument("executors", default_value="false", choices=["true", "false"],
                              description="start each robot's executor here (in its namespace)"),
        DeclareLaunchArgument("with_sim", default_value="false", choices=["true", "false"],
                              description="a MuJoCo bridge per robot (implies the wall clock)"),
        DeclareLaunchArgument("use_sim_time", default_value="false", choices=["true", "false"]),
        OpaqueFunction(function=_nodes),
    ])
