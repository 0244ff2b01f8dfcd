<?xml version="1.0"?>
<!-- Test fixture for rnea_bench: 7-joint serial arm, fixed base. -->
<robot name="test_arm_7dof">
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
      <origin xyz="0.01 0 0.125" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.023333" ixy="0" ixz="0" iyy="0.023333" iyz="0" izz="0.005000"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="-0.01 0 0.175" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.037917" ixy="0" ixz="0" iyy="0.037917" iyz="0" izz="0.004375"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.35" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.01 0 0.150" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.024375" ixy="0" ixz="0" iyy="0.024375" iyz="0" izz="0.003750"/>
    </inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="-0.01 0 0.200" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.034896" ixy="0" ixz="0" iyy="0.034896" iyz="0" izz="0.003125"/>
    </inertial>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0.01 0 0.100" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.007917" ixy="0" ixz="0" iyy="0.007917" iyz="0" izz="0.002500"/>
    </inertial>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="-0.01 0 0.150" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.012187" ixy="0" ixz="0" iyy="0.012187" iyz="0" izz="0.001875"/>
    </inertial>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="150" velocity="2.5"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0.01 0 0.100" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.003958" ixy="0" ixz="0" iyy="0.003958" iyz="0" izz="0.001250"/>
    </inertial>
  </link>
</robot>
