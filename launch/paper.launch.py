"""ros2 launch gpi_ros paper.launch.py [clock_mode:=realtime|lockstep]

The paper experiment on a full ROS 2 install: GPI and LQR side by side, each driving its own
plant (namespaces /gpi and /lqr), with the parameters of config/paper_params.yaml (generated
from config/paper.yaml). The damage (k3 -> 0.3 N/m with a state reset at t = 30 s of simulation
time) is scheduled on both plants through their inject_damage service, as `gpi-ros launch` does.
Record with: ros2 bag record -s mcap /gpi/state /gpi/command /gpi/gpi_status /gpi/plant_params \
/lqr/state /lqr/command /lqr/plant_params
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, TimerAction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

DAMAGE = ("{names: [k3], values: [0.3], reset_state: true, at_time: 30.0}")


def generate_launch_description() -> LaunchDescription:
    params = os.path.join(get_package_share_directory("gpi_ros"), "config", "paper_params.yaml")
    clock_mode = LaunchConfiguration("clock_mode")
    actions = [DeclareLaunchArgument("clock_mode", default_value="realtime",
                                     description="realtime (wall-clock) or lockstep (deterministic)")]
    for name, executable in (("gpi", "gpi_controller"), ("lqr", "lqr_controller")):
        ns = "/" + name
        actions.append(Node(package="gpi_ros", executable=executable, name=name, namespace=ns,
                            parameters=[params], output="screen"))
        actions.append(Node(package="gpi_ros", executable="plant_sim", name="plant_sim", namespace=ns,
                            parameters=[params, {"clock_mode": clock_mode}],
                            remappings=[("/clock", f"{ns}/clock")], output="screen"))
        actions.append(TimerAction(period=2.0, actions=[ExecuteProcess(
            cmd=["ros2", "service", "call", f"{ns}/inject_damage", "gpi_ros_interfaces/srv/InjectDamage", DAMAGE],
            output="screen")]))
    return LaunchDescription(actions)
