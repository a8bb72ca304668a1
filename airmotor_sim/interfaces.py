"""The package's ROS interface by name: topics, services and their message types.

Defined once here and used by the nodes (:mod:`airmotor_sim.ros`), the driver core
(:mod:`airmotor_sim.driver`), the recorder's default topic list
(:mod:`airmotor_sim.recording`) and the harness. Relative names resolve against the
node's namespace (``-r __ns:=/left``); names with a leading slash are global. Types
are spelt as rosbag2 stores them (``package/msg/Name``), so that this module imports
no ROS package.
"""

from __future__ import annotations

JOINT_STATES = 'joint_states'
CHAMBER_A_PRESSURE = 'chamber_a/pressure'
CHAMBER_B_PRESSURE = 'chamber_b/pressure'
#: Published only with ``thermal_model: energy``.
CHAMBER_A_TEMPERATURE = 'chamber_a/temperature'
CHAMBER_B_TEMPERATURE = 'chamber_b/temperature'
#: Published only with ``volume_model: cells``: the true pressure of every cell in Pa.
CELL_PRESSURES = 'cell_pressures'
VALVE_A_COMMAND = 'valve_a/command'
VALVE_B_COMMAND = 'valve_b/command'
SPEED_SETPOINT = 'speed_setpoint'
#: speed_controller's speed setpoint in force (std_msgs/Float64, rad/s, transient local),
#: whichever source set it: its ``initial_setpoint`` parameter is configuration only.
SETPOINT_IN_FORCE = '~/setpoint_in_force'
#: speed_controller's input from ros2_control (JointStateTopicSystem's joint_commands_topic).
JOINT_COMMANDS = 'joint_commands'
LOAD_TORQUE = 'load_torque'
#: motor_node's true state beside the measurements, with a sensor model on.
GROUND_TRUTH_JOINT_STATES = 'ground_truth/joint_states'
GROUND_TRUTH_PRESSURE_A = 'ground_truth/chamber_a/pressure'
GROUND_TRUTH_PRESSURE_B = 'ground_truth/chamber_b/pressure'
#: motor_node's injected faults, comma-separated ('' for none), transient local.
FAULTS = 'faults'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'

#: The private reset service of both nodes (std_srvs/srv/Trigger).
RESET_SERVICE = '~/reset'
#: motor_node's fault services (std_srvs/srv/SetBool) are this prefix and the fault's name.
FAULT_SERVICE_PREFIX = '~/fault/'

#: motor_node's node name (``-r __node:=NAME`` renames it).
MOTOR_NODE = 'air_motor'
#: The record executable's node name.
RECORDER_NODE = 'airmotor_recorder'
#: The task of motor_node's diagnostic status, named ``<node FQN>: <task>``.
MOTOR_DIAGNOSTIC_TASK = 'simulated air motor'


def fully_qualified_name(namespace: str, name: str) -> str:
    """Return the fully qualified name of node ``name`` in ``namespace`` (``/left/air_motor``)."""
    return '/' + '/'.join(part for part in (*namespace.split('/'), name) if part)


def motor_status_name(node_fqn: str) -> str:
    """Return the name of motor_node's diagnostic status for the node ``node_fqn``.

    The fully qualified name tells motors in different namespaces apart in diagnostic
    tools (``/left/air_motor: simulated air motor``); ``config/diagnostic_aggregator.yaml``
    groups the statuses by it.
    """
    return f'{node_fqn}: {MOTOR_DIAGNOSTIC_TASK}'

#: Every topic of motor_node and speed_controller with its message type: what the
#: recorder records by default.
TOPIC_TYPES: dict[str, str] = {
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    CHAMBER_A_PRESSURE: 'sensor_msgs/msg/FluidPressure',
    CHAMBER_B_PRESSURE: 'sensor_msgs/msg/FluidPressure',
    CHAMBER_A_TEMPERATURE: 'sensor_msgs/msg/Temperature',
    CHAMBER_B_TEMPERATURE: 'sensor_msgs/msg/Temperature',
    CELL_PRESSURES: 'std_msgs/msg/Float64MultiArray',
    VALVE_A_COMMAND: 'std_msgs/msg/Float64',
    VALVE_B_COMMAND: 'std_msgs/msg/Float64',
    SPEED_SETPOINT: 'std_msgs/msg/Float64',
    LOAD_TORQUE: 'std_msgs/msg/Float64',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    GROUND_TRUTH_JOINT_STATES: 'sensor_msgs/msg/JointState',
    GROUND_TRUTH_PRESSURE_A: 'sensor_msgs/msg/FluidPressure',
    GROUND_TRUTH_PRESSURE_B: 'sensor_msgs/msg/FluidPressure',
    FAULTS: 'std_msgs/msg/String',
}
