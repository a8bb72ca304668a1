"""Launch the simulated air motor and its speed controller, optionally recording a bag.

    ros2 launch airmotor_sim airmotor.launch.py [vanes:=8] [record:=false] [bag:=DIR]
        [real_time_factor:=F]

motor_node (node ``air_motor``) gets ``config/motor.yaml`` of the installed package, or
``motor_n4.yaml``/``motor_n5.yaml``/``motor_n16.yaml`` for vanes:=4/5/16, or motor.yaml
with ``vanes`` set to any other N; speed_controller gets ``config/speed_controller.yaml``.
With record:=true the ``record`` executable writes the default topics to the bag
directory ``bag`` (default: rosbag2_<date>-<time> in the current directory).
With real_time_factor:=F the motor runs on its simulated clock at F times the wall
clock (0: as fast as possible) and publishes it on /clock; the controller and the
recorder follow /clock (docs/sim_time.md).
Publish a setpoint with e.g.
``ros2 topic pub --once /speed_setpoint std_msgs/msg/Float64 "{data: 40.0}"``.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from airmotor_sim.launch_config import (CONTROLLER_FILE, motor_parameters, recorder_arguments,
                                        sim_time_parameters)

PACKAGE = 'airmotor_sim'


def _nodes(context):
    config = Path(get_package_share_directory(PACKAGE)) / 'config'
    vanes = LaunchConfiguration('vanes').perform(context)
    bag = LaunchConfiguration('bag').perform(context)
    factor = LaunchConfiguration('real_time_factor').perform(context)
    motor_sim, controller_sim = sim_time_parameters(factor)
    return [
        Node(package=PACKAGE, executable='motor_node', name='air_motor', output='screen',
             parameters=motor_parameters(vanes, config) + [motor_sim]),
        Node(package=PACKAGE, executable='speed_controller', name='speed_controller',
             output='screen', parameters=[str(config / CONTROLLER_FILE), controller_sim]),
        Node(package=PACKAGE, executable='record', name='airmotor_recorder', output='screen',
             arguments=recorder_arguments(bag, factor), condition=IfCondition(
                 LaunchConfiguration('record'))),
    ]


def generate_launch_description():
    """Return the launch description: the arguments, then the nodes they configure."""
    return LaunchDescription([
        DeclareLaunchArgument('vanes', default_value='8',
                              description='number of vanes N: 4, 5, 8, 16 select the '
                                          "paper's parameter files, other N set vanes"),
        DeclareLaunchArgument('record', default_value='false', choices=['true', 'false'],
                              description='record the default topics into a bag'),
        DeclareLaunchArgument('bag', default_value='',
                              description='bag directory for record:=true '
                                          '(default rosbag2_<date>-<time>)'),
        DeclareLaunchArgument('real_time_factor', default_value='',
                              description='run on simulated time at this factor of the wall '
                                          'clock (0: as fast as possible); empty: node clock'),
        OpaqueFunction(function=_nodes),
    ])
