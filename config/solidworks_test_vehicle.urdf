<?xml version="1.0"?>
<!-- Generated from the robot file solidworks_test_vehicle by the urdf command of ddmr_twin
     (python -m ddmr_twin urdf): do not edit. Lengths in m, masses in kg. -->
<robot name="solidworks_test_vehicle">
  <link name="base_link">
  </link>
  <link name="chassis">
    <inertial>
      <origin xyz="0.799835 -0.418734 0.517672" rpy="0 0 0"/>
      <mass value="1481.3"/>
      <inertia ixx="748.367" ixy="0" ixz="0" iyy="805.15" iyz="0" izz="1870.26"/>
    </inertial>
    <visual><origin xyz="0.875 0 0.5" rpy="0 0 0"/><geometry><box size="2.35 2.25 0.5"/></geometry></visual>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_link"/>
    <child link="chassis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="28.8"/>
      <inertia ixx="0.4635" ixy="0" ixz="0" iyy="0.9" iyz="0" izz="0.4635"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.25" length="0.075"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.25" length="0.075"/></geometry></collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 1.125 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_contact">
  </link>
  <joint name="wheel_left_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_left_contact"/>
    <origin xyz="0 1.125 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_king_pin">
  </link>
  <joint name="caster_left_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_left_king_pin"/>
    <origin xyz="2 1.125 0.2" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_swivel_link">
    <inertial>
      <origin xyz="-0.05 0 -0.05" rpy="0 0 0"/>
      <mass value="7.85155"/>
      <inertia ixx="0.0130859" ixy="0" ixz="0" iyy="0.0130859" iyz="0" izz="0.0130859"/>
    </inertial>
  </link>
  <joint name="caster_left_swivel_joint" type="continuous">
    <parent link="caster_left_king_pin"/>
    <child link="caster_left_swivel_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="caster_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="7.85155"/>
      <inertia ixx="0.0202177" ixy="0" ixz="0" iyy="0.0392578" iyz="0" izz="0.0202177"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.03"/></geometry></collision>
  </link>
  <joint name="caster_left_wheel_joint" type="continuous">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_wheel_link"/>
    <origin xyz="-0.1 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_left_contact">
  </link>
  <joint name="caster_left_contact_joint" type="fixed">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_contact"/>
    <origin xyz="-0.1 0 -0.2" rpy="0 0 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="28.8"/>
      <inertia ixx="0.4635" ixy="0" ixz="0" iyy="0.9" iyz="0" izz="0.4635"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.25" length="0.075"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.25" length="0.075"/></geometry></collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -1.125 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_contact">
  </link>
  <joint name="wheel_right_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_right_contact"/>
    <origin xyz="0 -1.125 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_king_pin">
  </link>
  <joint name="caster_right_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_right_king_pin"/>
    <origin xyz="2 -1.125 0.2" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_swivel_link">
    <inertial>
      <origin xyz="-0.05 0 -0.05" rpy="0 0 0"/>
      <mass value="7.85155"/>
      <inertia ixx="0.0130859" ixy="0" ixz="0" iyy="0.0130859" iyz="0" izz="0.0130859"/>
    </inertial>
  </link>
  <joint name="caster_right_swivel_joint" type="continuous">
    <parent link="caster_right_king_pin"/>
    <child link="caster_right_swivel_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="caster_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="7.85155"/>
      <inertia ixx="0.0202177" ixy="0" ixz="0" iyy="0.0392578" iyz="0" izz="0.0202177"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.03"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.1" length="0.03"/></geometry></collision>
  </link>
  <joint name="caster_right_wheel_joint" type="continuous">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_wheel_link"/>
    <origin xyz="-0.1 0 -0.1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_right_contact">
  </link>
  <joint name="caster_right_contact_joint" type="fixed">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_contact"/>
    <origin xyz="-0.1 0 -0.2" rpy="0 0 0"/>
  </joint>
</robot>
