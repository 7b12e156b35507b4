<?xml version="1.0"?>
<!-- Generated from the robot file archie_junior by the urdf command of ddmr_twin
     (python -m ddmr_twin urdf): do not edit. Lengths in m, masses in kg. -->
<robot name="archie_junior">
  <link name="base_link">
  </link>
  <link name="chassis">
    <inertial>
      <origin xyz="1.71951 0 1.24868" rpy="0 0 0"/>
      <mass value="944.983"/>
      <inertia ixx="705.706" ixy="0" ixz="0" iyy="1840.49" iyz="0" izz="1777.41"/>
    </inertial>
    <visual><origin xyz="1.6735 0 1.164" rpy="0 0 0"/><geometry><box size="4.237 1.882 1.164"/></geometry></visual>
  </link>
  <joint name="chassis_joint" type="fixed">
    <parent link="base_link"/>
    <child link="chassis"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="38.0886"/>
      <inertia ixx="1.41625" ixy="0" ixz="0" iyy="2.75" iyz="0" izz="1.41625"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.38" length="0.114"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.38" length="0.114"/></geometry></collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.941 0.38" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_contact">
  </link>
  <joint name="wheel_left_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_left_contact"/>
    <origin xyz="0 0.941 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_king_pin">
  </link>
  <joint name="caster_left_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_left_king_pin"/>
    <origin xyz="3.727 0.757 0.304" rpy="0 0 0"/>
  </joint>
  <link name="caster_left_swivel_link">
    <inertial>
      <origin xyz="-0.065 0 -0.076" rpy="0 0 0"/>
      <mass value="5.21"/>
      <inertia ixx="0.020062" ixy="0" ixz="0" iyy="0.020062" iyz="0" izz="0.020062"/>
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
      <mass value="5.21"/>
      <inertia ixx="0.0309957" ixy="0" ixz="0" iyy="0.0601859" iyz="0" izz="0.0309957"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.152" length="0.0456"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.152" length="0.0456"/></geometry></collision>
  </link>
  <joint name="caster_left_wheel_joint" type="continuous">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_wheel_link"/>
    <origin xyz="-0.13 0 -0.152" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_left_contact">
  </link>
  <joint name="caster_left_contact_joint" type="fixed">
    <parent link="caster_left_swivel_link"/>
    <child link="caster_left_contact"/>
    <origin xyz="-0.13 0 -0.304" rpy="0 0 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="38.0886"/>
      <inertia ixx="1.41625" ixy="0" ixz="0" iyy="2.75" iyz="0" izz="1.41625"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.38" length="0.114"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.38" length="0.114"/></geometry></collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.941 0.38" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_contact">
  </link>
  <joint name="wheel_right_contact_joint" type="fixed">
    <parent link="base_link"/>
    <child link="wheel_right_contact"/>
    <origin xyz="0 -0.941 0" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_king_pin">
  </link>
  <joint name="caster_right_king_pin_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_right_king_pin"/>
    <origin xyz="3.727 -0.757 0.304" rpy="0 0 0"/>
  </joint>
  <link name="caster_right_swivel_link">
    <inertial>
      <origin xyz="-0.065 0 -0.076" rpy="0 0 0"/>
      <mass value="5.21"/>
      <inertia ixx="0.020062" ixy="0" ixz="0" iyy="0.020062" iyz="0" izz="0.020062"/>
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
      <mass value="5.21"/>
      <inertia ixx="0.0309957" ixy="0" ixz="0" iyy="0.0601859" iyz="0" izz="0.0309957"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.152" length="0.0456"/></geometry></visual>
    <collision><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.152" length="0.0456"/></geometry></collision>
  </link>
  <joint name="caster_right_wheel_joint" type="continuous">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_wheel_link"/>
    <origin xyz="-0.13 0 -0.152" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="caster_right_contact">
  </link>
  <joint name="caster_right_contact_joint" type="fixed">
    <parent link="caster_right_swivel_link"/>
    <child link="caster_right_contact"/>
    <origin xyz="-0.13 0 -0.304" rpy="0 0 0"/>
  </joint>
</robot>
