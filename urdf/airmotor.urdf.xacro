<?xml version="1.0"?>
<!--
  The simulated air motor of airmotor_sim as a robot description, with a ros2_control
  system that drives it through joint_state_topic_hardware_interface/JointStateTopicSystem
  (README.md, "Using it with ros2_control").

    xacro airmotor.urdf.xacro [mock_hardware:=false] [hardware_namespace:=NS]
        [motor_params:=FILE] [controller_params:=FILE]

  The joint name, the rotor's inertia and its initial angle and speed are read from the
  motor's params file, the command threshold from the speed controller's, so that the
  description cannot drift from what the nodes run with. hardware_namespace is the
  namespace of motor_node and speed_controller, spelt as for the nodes (left, /left
  and /left/ are the same); by default none, as `ros2 run` starts them (xacro takes an
  empty `hardware_namespace:=` as not given, so the root namespace is the default).
  The launch file's ros2_control:=true passes its namespace, airmotor unless told
  otherwise: the nodes' joint_states must not be the /joint_states that
  joint_state_broadcaster publishes. mock_hardware:=true switches the hardware to
  mock_components/GenericSystem, the usual fake that mirrors commands, for comparison.
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="airmotor">
  <xacro:arg name="mock_hardware" default="false"/>
  <xacro:arg name="hardware_namespace" default=""/>
  <xacro:arg name="motor_params" default="$(find airmotor_sim)/config/motor.yaml"/>
  <xacro:arg name="controller_params"
             default="$(find airmotor_sim)/config/speed_controller.yaml"/>

  <xacro:property name="motor"
                  value="${xacro.load_yaml('$(arg motor_params)')['/**']['ros__parameters']}"/>
  <xacro:property name="controller"
                  value="${xacro.load_yaml('$(arg controller_params)')['/**']['ros__parameters']}"/>
  <!-- The namespace without its leading and trailing slashes ('' for the root), as
       airmotor_sim.ros.launch_config.normalised_namespace spells it. -->
  <xacro:property name="hardware_namespace" value="${'$(arg hardware_namespace)'.strip('/')}"/>
  <xacro:property name="topic_prefix"
                  value="${'/' + hardware_namespace if hardware_namespace else ''}"/>

  <!-- The rotor as a solid cylinder of the rotor radius r and the vane length L whose
       mass makes its inertia about the axis the model's J (which includes the load):
       m = 2 J / r^2, I_zz = J, I_xx = I_yy = m (3 r^2 + L^2) / 12. -->
  <xacro:property name="r" value="${motor['rotor_radius']}"/>
  <xacro:property name="length" value="${motor['vane_length']}"/>
  <xacro:property name="inertia" value="${motor['inertia']}"/>
  <xacro:property name="mass" value="${2.0 * inertia / r**2}"/>
  <xacro:property name="transverse" value="${mass * (3.0 * r**2 + length**2) / 12.0}"/>

  <!-- The housing: the stator bore of radius B, its centre the eccentricity e from the
       rotor axis (the joint's axis, z). -->
  <link name="base_link">
    <visual>
      <origin xyz="${-motor['eccentricity']} 0 0" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="${motor['body_radius']}" length="${length}"/>
      </geometry>
    </visual>
  </link>

  <link name="rotor_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="${mass}"/>
      <inertia ixx="${transverse}" ixy="0" ixz="0" iyy="${transverse}" iyz="0" izz="${inertia}"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="${r}" length="${1.05 * length}"/>
      </geometry>
    </visual>
    <!-- A mark on the rotor, to see it turn. -->
    <visual>
      <origin xyz="${0.5 * r} 0 ${0.55 * length}" rpy="0 0 0"/>
      <geometry>
        <box size="${r} ${0.2 * r} ${0.05 * length}"/>
      </geometry>
    </visual>
  </link>

  <!-- phi of the model: unwrapped, positive when chamber A drives. -->
  <joint name="${motor['joint_name']}" type="continuous">
    <parent link="base_link"/>
    <child link="rotor_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <ros2_control name="airmotor" type="system">
    <hardware>
      <xacro:if value="$(arg mock_hardware)">
        <plugin>mock_components/GenericSystem</plugin>
        <param name="calculate_dynamics">true</param>
      </xacro:if>
      <xacro:unless value="$(arg mock_hardware)">
        <plugin>joint_state_topic_hardware_interface/JointStateTopicSystem</plugin>
        <param name="joint_commands_topic">${topic_prefix}/joint_commands</param>
        <param name="joint_states_topic">${topic_prefix}/joint_states</param>
        <param name="trigger_joint_command_threshold">${controller['trigger_joint_command_threshold']}</param>
      </xacro:unless>
    </hardware>
    <joint name="${motor['joint_name']}">
      <command_interface name="velocity"/>
      <command_interface name="position"/>
      <state_interface name="position">
        <param name="initial_value">${motor['initial_angle']}</param>
      </state_interface>
      <state_interface name="velocity">
        <param name="initial_value">${motor['initial_velocity']}</param>
      </state_interface>
      <state_interface name="effort"/>
    </joint>
  </ros2_control>
</robot>
