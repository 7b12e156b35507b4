<?xml version="1.0"?>
<!-- Generated from the robot file nico_bot by the urdf command of ddmr_twin
     (python -m ddmr_twin urdf): do not edit. Lengths in m, masses in kg. -->
<robot name="nico_bot">
  <link name="base_link">
  </link>
  <link name="chassis">
    <inertial>
      <origin xyz="0.273379 0 0.37684" rpy="0 0 0"/>
      <mass value="75.7725"/>
      <inertia ixx="7.50713" ixy="0" ixz="0" iyy="10.4523" iyz="0" izz="10.2664"/>
    </inertial>
    <visual><origin xyz="0.3465 0 0.35" rpy="0 0 0"/><geometry><box size="1.0795 0.836 0.35"/></geometry></visual>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_link"/>
    <child link="chassis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.30277"/>
      <inertia ixx="0.0309" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.0309"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.167" length="0.0501"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.167" length="0.0501"/></geometry></collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.418 0.167" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_contact">
  </link>
  <joint name="wheel_left_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_left_contact"/>
    <origin xyz="0 0.418 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_king_pin">
  </link>
  <joint name="caster_left_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_left_king_pin"/>
    <origin xyz="0.86 0.276 0.1336" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_swivel_link">
    <inertial>
      <origin xyz="-0.02625 0 -0.0334" rpy="0 0 0"/>
      <mass value="0.4305"/>
      <inertia ixx="0.000320166" ixy="0" ixz="0" iyy="0.000320166" iyz="0" izz="0.000320166"/>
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
      <mass value="0.4305"/>
      <inertia ixx="0.000494656" ixy="0" ixz="0" iyy="0.000960497" iyz="0" izz="0.000494656"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0668" length="0.02004"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0668" length="0.02004"/></geometry></collision>
  </link>
  <joint name="caster_left_wheel_joint" type="continuous">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_wheel_link"/>
    <origin xyz="-0.0525 0 -0.0668" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_left_contact">
  </link>
  <joint name="caster_left_contact_joint" type="fixed">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_contact"/>
    <origin xyz="-0.0525 0 -0.1336" rpy="0 0 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.30277"/>
      <inertia ixx="0.0309" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.0309"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.167" length="0.0501"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.167" length="0.0501"/></geometry></collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.418 0.167" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_contact">
  </link>
  <joint name="wheel_right_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_right_contact"/>
    <origin xyz="0 -0.418 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_king_pin">
  </link>
  <joint name="caster_right_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_right_king_pin"/>
    <origin xyz="0.86 -0.276 0.1336" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_swivel_link">
    <inertial>
      <origin xyz="-0.02625 0 -0.0334" rpy="0 0 0"/>
      <mass value="0.4305"/>
      <inertia ixx="0.000320166" ixy="0" ixz="0" iyy="0.000320166" iyz="0" izz="0.000320166"/>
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
      <mass value="0.4305"/>
      <inertia ixx="0.000494656" ixy="0" ixz="0" iyy="0.000960497" iyz="0" izz="0.000494656"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0668" length="0.02004"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.0668" length="0.02004"/></geometry></collision>
  </link>
  <joint name="caster_right_wheel_joint" type="continuous">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_wheel_link"/>
    <origin xyz="-0.0525 0 -0.0668" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_right_contact">
  </link>
  <joint name="caster_right_contact_joint" type="fixed">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_contact"/>
    <origin xyz="-0.0525 0 -0.1336" rpy="0 0 0"/>
  </joint>
</robot>
