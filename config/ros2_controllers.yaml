# ros2_control controllers for the simulated air motor (urdf/airmotor.urdf.xacro), for
# controller_manager's ros2_control_node (README.md, "Using it with ros2_control").
# update_rate is the cycle in which JointStateTopicSystem reads joint_states and sends
# joint_commands; speed_controller's joint_command_timeout (0.2 s) is 20 of them.
controller_manager:
  ros__parameters:
    update_rate: 100  # [Hz]
    joint_state_broadcaster:
      type: joint_state_broadcaster/JointStateBroadcaster
    velocity_controller:
      type: forward_command_controller/ForwardCommandController
    position_controller:
      type: forward_command_controller/ForwardCommandController

# Speed setpoints in rad/s on /velocity_controller/commands (std_msgs/Float64MultiArray).
velocity_controller:
  ros__parameters:
    joints:
      - rotor_joint
    interface_name: velocity

# Angle setpoints in rad (the unwrapped rotor angle) on /position_controller/commands;
# loaded inactive by the launch file: switch to it with
# ros2 control switch_controllers --deactivate velocity_controller --activate position_controller
position_controller:
  ros__parameters:
    joints:
      - rotor_joint
    interface_name: position
