<?xml version="1.0"?>
<!-- Kinova Gen3 6-DOF kinematics (joint origins and limits from Kinova's BSD-licensed ros_kortex description).
     Every joint rotates about its local z axis. Inertias are omitted: trajplan plans kinematics only. -->
<robot name="kinova_gen3_6dof">
  <link name="base_link"/>
  <link name="shoulder_link"/>
  <link name="bicep_link"/>
  <link name="forearm_link"/>
  <link name="spherical_wrist_1_link"/>
  <link name="spherical_wrist_2_link"/>
  <link name="bracelet_link"/>
  <link name="end_effector_link"/>

  <joint name="joint_1" type="continuous">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.15643" rpy="-3.1416 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="shoulder_link"/>
    <child link="bicep_link"/>
    <origin xyz="0 0.005375 -0.12838" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.24" upper="2.24" effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="bicep_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.41 0" rpy="3.1416 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.57" upper="2.57" effort="39" velocity="1.3963"/>
  </joint>
  <joint name="joint_4" type="continuous">
    <parent link="forearm_link"/>
    <child link="spherical_wrist_1_link"/>
    <origin xyz="0 0.20843 -0.006375" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="spherical_wrist_1_link"/>
    <child link="spherical_wrist_2_link"/>
    <origin xyz="0 -0.00017505 -0.10593" rpy="-1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="2.09" effort="9" velocity="1.2218"/>
  </joint>
  <joint name="joint_6" type="continuous">
    <parent link="spherical_wrist_2_link"/>
    <child link="bracelet_link"/>
    <origin xyz="0 0.10593 -0.00017505" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="9" velocity="1.2218"/>
  </joint>
  <joint name="end_effector" type="fixed">
    <parent link="bracelet_link"/>
    <child link="end_effector_link"/>
    <origin xyz="0 0 -0.061525" rpy="3.14159265358979 0 3.14159265358979"/>
  </joint>
</robot>
