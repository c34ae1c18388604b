<?xml version="1.0"?>
<!-- The paper's two-link planar arm (eq. 6): point masses m1 = m2 = 1 kg at the link ends,
     link lengths a1 = a2 = 1 m, gravity 9.81 m/s² along −z.
     The arm moves in the x–z plane. Both joints turn about −y, so q = 0 is the arm stretched
     along +x (horizontal) and a positive angle lifts the link: the angles are measured from the
     horizontal, as in arm/src/dynamics.rs, and M, V, G of this model equal arm::ArmParams's
     closed forms (robot/tests/paper_arm.rs checks it to 1e-12 relative).
     A point mass has zero rotational inertia about its centre: the inertia tensors are zero.
     Written for this project; MIT OR Apache-2.0 like the rest of it. -->
<robot name="paper-2link">
  <link name="base"/>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
