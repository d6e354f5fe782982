<?xml version="1.0"?>
<!-- The paper's SCARA (Hyun et al. 1988, Table 1) as a URDF: two revolute
     joints about vertical axes, uniform rods (m l²/12 about their centre)
     of 2.7 kg x 0.4 m and 1.7 kg x 0.3 m, and a 0.6 kg point payload at the
     tip. Gravity runs along the joint axes, so it loads neither joint.
     pointwise's closed-form model (crates/core/src/model/scara.rs) is the
     reference this file is tested against (crates/driver/src/urdf/tests.rs).
     The visuals (boxes along the links, the same colours as the recorder's
     scene) are for Foxglove's URDF layer; the link names are the frames of
     the recorder's /pointwise/<robot>/transforms. -->
<robot name="scara">
  <link name="base">
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0" />
      <geometry><cylinder radius="0.05" length="0.06" /></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1" /></material>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base" />
    <child link="link1" />
    <origin xyz="0 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="4.0" velocity="10.0" />
  </joint>
  <link name="link1">
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0" />
      <geometry><box size="0.4 0.04 0.04" /></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.9 1" /></material>
    </visual>
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0" />
      <mass value="2.7" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.036" iyz="0" izz="0.036" />
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1" />
    <child link="link2" />
    <origin xyz="0.4 0 0" rpy="0 0 0" />
    <axis xyz="0 0 1" />
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="2.0" velocity="10.0" />
  </joint>
  <link name="link2">
    <visual>
      <origin xyz="0.15 0 0" rpy="0 0 0" />
      <geometry><box size="0.3 0.04 0.04" /></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1" /></material>
    </visual>
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0" />
      <mass value="1.7" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.01275" iyz="0" izz="0.01275" />
    </inertial>
  </link>
  <joint name="tool" type="fixed">
    <parent link="link2" />
    <child link="tip" />
    <origin xyz="0.3 0 0" rpy="0 0 0" />
  </joint>
  <link name="tip">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry><sphere radius="0.015" /></geometry>
      <material name="red"><color rgba="0.9 0.1 0.1 1" /></material>
    </visual>
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <mass value="0.6" />
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0" />
    </inertial>
  </link>
</robot>
