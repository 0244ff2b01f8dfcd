<?xml version="1.0"?>
<!-- Test fixture for rnea_bench: 2-joint serial arm, fixed base. -->
<robot name="test_arm_2dof">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.01 0 0.200" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.041875" ixy="0" ixz="0" iyy="0.041875" iyz="0" izz="0.003750"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="-0.01 0 0.150" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.012187" ixy="0" ixz="0" iyy="0.012187" iyz="0" izz="0.001875"/>
    </inertial>
  </link>
</robot>
