"""Launch the simulated air motor and its speed controller, optionally recording a bag.

    ros2 launch airmotor_sim airmotor.launch.py [vanes:=8] [record:=false] [bag:=DIR]
        [real_time_factor:=F] [namespace:=NS] [params_file:=FILE] [sensors:=ideal]
        [lifecycle:=false] [live_view:=false] [live_view_port:=8765]
        [description:=false] [ros2_control:=false]

motor_node (node ``air_motor``) gets ``config/motor.yaml`` of the installed package, or
``motor_n4.yaml``/``motor_n5.yaml``/``motor_n16.yaml`` for vanes:=4/5/16, or motor.yaml
with ``vanes`` set to any other N, then ``config/sensors_realistic.yaml`` with
sensors:=realistic, then params_file:=FILE, one's own (later files override);
lifecycle:=true starts the managed motor_lifecycle_node in its place.
speed_controller gets ``config/speed_controller.yaml``.
With record:=true the ``record`` executable writes the default topics to the bag
directory ``bag`` (default: rosbag2_<date>-<time> in the current directory); with
live_view:=true live_view serves them to the Foxglove app on live_view_port.
With real_time_factor:=F the motor runs on its simulated clock at F times the wall
clock (0: as fast as possible) and publishes it on /clock; the controller and the
recorder follow /clock (docs/sim_time.md). namespace:=NS (left, /left and /left/ are
the same) puts the motor, the controller, the recorder and live_view in NS.
description:=true also runs robot_state_publisher with urdf/airmotor.urdf.xacro where
it is installed; ros2_control:=true makes the motor and the controller (in namespace
airmotor unless NS is given) the hardware of ros2_control: ros2_control_node with
config/ros2_controllers.yaml, robot_state_publisher and the controller spawners
(docs/launch.md; README.md, "Using it with ros2_control").
Publish a setpoint with e.g.
``ros2 topic pub --once /speed_setpoint std_msgs/msg/Float64 "{data: 40.0}"``.
``ros2 launch airmotor_sim airmotor.launch.py --show-args`` lists the arguments.

The arguments and the nodes are those of :mod:`airmotor_sim.ros.launch_config`; this
file only turns them into launch actions.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from airmotor_sim.ros.launch_config import LAUNCH_ARGUMENTS, PACKAGE, launch_plan


def _nodes(context):
    config = Path(get_package_share_directory(PACKAGE)) / 'config'
    values = {argument.name: LaunchConfiguration(argument.name).perform(context)
              for argument in LAUNCH_ARGUMENTS}
    plan = launch_plan(values, config)
    return [LogInfo(msg=note) for note in plan.notes] + [
        Node(package=node.package, executable=node.executable, name=node.name or None,
             namespace=node.namespace, output='screen', parameters=node.parameters,
             arguments=node.arguments, remappings=node.remappings)
        for node in plan.nodes]


def generate_launch_description():
    """Return the launch description: the arguments, then the nodes they configure."""
    return LaunchDescription([
        *(DeclareLaunchArgument(argument.name, default_value=argument.default,
                                description=argument.description,
                                **({'choices': list(argument.choices)}
                                   if argument.choices else {}))
          for argument in LAUNCH_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
