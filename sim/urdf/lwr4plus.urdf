<?xml version="1.0"?>
<!-- KUKA LWR4+ for phri's simulator.
     Joint origins (ISIR layout) and link masses, centres of mass and inertias: the ISIR
     SolidWorks export, kuka-isir/rtt_lwr lwr_description/urdf/lwr.urdf.xacro at commit
     da09857 (licence CeCILL-C), rounded to five digits as in shared/specs/lwr4.md table 2.2.
     Axes and limit set A: CentroEPiaggio/kuka-lwr lwr_description/model/kuka_lwr.urdf.xacro
     (specs/lwr4.md sections 1.2 and 1.5). Link-side rigid model, no friction, no rotors. Visuals: a cylinder per link from its joint
     to the next (link 7: the flange plate), as server/src/scene.rs draws the arm.
     sim/src/lwr4.rs holds the same numbers as typed constants; sim/tests/urdf.rs checks them. -->
<robot name="kuka_lwr4plus">
  <link name="lwr_link_0">
    <inertial>
      <origin xyz="-0.00064 1e-05 0.04823" rpy="0 0 0"/>
      <mass value="1.2103"/>
      <inertia ixx="0.002626" ixy="-5.3e-07" ixz="3.78e-05" iyy="0.002807" iyz="-2.6e-07" izz="0.00307"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.051" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.102"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <link name="lwr_link_1">
    <inertial>
      <origin xyz="0.0 0.02333 0.11815" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.015608" ixy="6e-08" ixz="-1.6e-07" iyy="0.015347" iyz="0.003192" izz="0.004407"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10425" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2085"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a1_joint" type="revolute">
    <parent link="lwr_link_0"/>
    <child link="lwr_link_1"/>
    <origin xyz="0 0 0.102" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.919862" effort="176"/>
  </joint>
  <link name="lwr_link_2">
    <inertial>
      <origin xyz="0.0 -0.03275 0.07366" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.014235" ixy="-3.7e-08" ixz="1.7e-07" iyy="0.014132" iyz="0.002281" izz="0.004248"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09575" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1915"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a2_joint" type="revolute">
    <parent link="lwr_link_1"/>
    <child link="lwr_link_2"/>
    <origin xyz="0 0 0.2085" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.919862" effort="176"/>
  </joint>
  <link name="lwr_link_3">
    <inertial>
      <origin xyz="0.0 -0.02333 0.11815" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.01561" ixy="4.8e-08" ixz="1.2e-07" iyy="0.015348" iyz="-0.003192" izz="0.004407"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10425" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2085"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_e1_joint" type="revolute">
    <parent link="lwr_link_2"/>
    <child link="lwr_link_3"/>
    <origin xyz="0 0 0.1915" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="2.234021" effort="100"/>
  </joint>
  <link name="lwr_link_4">
    <inertial>
      <origin xyz="0.0 0.03274 0.07366" rpy="0 0 0"/>
      <mass value="2.3034"/>
      <inertia ixx="0.014234" ixy="-5.9e-08" ixz="-1.6e-07" iyy="0.014132" iyz="-0.002281" izz="0.004248"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09575" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1915"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a3_joint" type="revolute">
    <parent link="lwr_link_3"/>
    <child link="lwr_link_4"/>
    <origin xyz="0 0 0.2085" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.234021" effort="100"/>
  </joint>
  <link name="lwr_link_5">
    <inertial>
      <origin xyz="0.0 0.02078 0.08621" rpy="0 0 0"/>
      <mass value="1.6006"/>
      <inertia ixx="0.008808" ixy="1.2e-07" ixz="-5.7e-08" iyy="0.008135" iyz="0.002614" izz="0.003597"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09925" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1985"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a4_joint" type="revolute">
    <parent link="lwr_link_4"/>
    <child link="lwr_link_5"/>
    <origin xyz="0 0 0.1915" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="3.560472" effort="100"/>
  </joint>
  <link name="lwr_link_6">
    <inertial>
      <origin xyz="0.0 -0.00452 -0.00295" rpy="0 0 0"/>
      <mass value="1.493"/>
      <inertia ixx="0.002985" ixy="-4e-09" ixz="-1.7e-09" iyy="0.002998" iyz="-2.54e-05" izz="0.003236"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.039" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.078"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a5_joint" type="revolute">
    <parent link="lwr_link_5"/>
    <child link="lwr_link_6"/>
    <origin xyz="0 0 0.1985" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="3.211406" effort="38"/>
  </joint>
  <link name="lwr_link_7">
    <inertial>
      <origin xyz="0 0 -0.01581" rpy="0 0 0"/>
      <mass value="0.10869"/>
      <inertia ixx="4.18e-05" ixy="0" ixz="0" iyy="4.18e-05" iyz="0" izz="7.01e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.03"/></geometry>
      <material name="phri_orange"><color rgba="0.85 0.55 0.15 1"/></material>
    </visual>
  </link>
  <joint name="lwr_a6_joint" type="revolute">
    <parent link="lwr_link_6"/>
    <child link="lwr_link_7"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="3.211406" effort="38"/>
  </joint>
</robot>
