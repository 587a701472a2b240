<?xml version="1.0"?>
<!--
  The VSM ankle test rig for robot_state_publisher / RViz, driven by /joint_states from the driver.
  Frames as config/rig.yaml: base_link = {s} (top plate, z up, x forward to the front leg 3);
  the joint centre lies u = (0, 0, -0.30) m below it. Rotation R = Rx(roll) * Ry(pitch) (intrinsic,
  the thesis default): the outer joint (plate) is roll about x, the inner (ring) is pitch about y,
  so end_effector = {b}.
  The three VSM legs are drawn as prismatic joints hanging from their top attachment points s_i
  (the actuator coordinate q_a); URDF has no closed chains, so the legs do not tilt with the pose.
  Dimensions are the design values of config/rig.yaml (to be measured on the rig).
-->
<robot name="vsm_rig">
  <material name="frame"><color rgba="0.55 0.55 0.6 1"/></material>
  <material name="ring"><color rgba="0.2 0.45 0.8 1"/></material>
  <material name="plate"><color rgba="0.85 0.55 0.15 1"/></material>
  <material name="leg"><color rgba="0.3 0.7 0.35 1"/></material>

  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.08" length="0.01"/></geometry>
      <material name="frame"/>
    </visual>
  </link>

  <joint name="ankle_roll" type="revolute">
    <parent link="base_link"/>
    <child link="roll_plate"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1745" upper="0.1745" effort="100" velocity="5"/>
  </joint>
  <link name="roll_plate">
    <visual>
      <geometry><box size="0.16 0.02 0.01"/></geometry>
      <material name="plate"/>
    </visual>
  </link>

  <joint name="ankle_pitch" type="revolute">
    <parent link="roll_plate"/>
    <child link="end_effector"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="0.5236" effort="100" velocity="5"/>
  </joint>
  <link name="end_effector">
    <visual>
      <origin xyz="0 0 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.01"/></geometry>
      <material name="ring"/>
    </visual>
  </link>

  <!-- VSM legs: s_1 = (-0.03, 0.052, 0), s_2 = (-0.03, -0.052, 0), s_3 = (0.06, 0, 0) -->
  <joint name="leg_1" type="prismatic">
    <parent link="base_link"/><child link="leg_1_rod"/>
    <origin xyz="-0.03 0.05196 0" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0.255" upper="0.375" effort="1200" velocity="0.2"/>
  </joint>
  <link name="leg_1_rod">
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.30"/></geometry><material name="leg"/></visual>
  </link>
  <joint name="leg_2" type="prismatic">
    <parent link="base_link"/><child link="leg_2_rod"/>
    <origin xyz="-0.03 -0.05196 0" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0.255" upper="0.375" effort="1200" velocity="0.2"/>
  </joint>
  <link name="leg_2_rod">
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.30"/></geometry><material name="leg"/></visual>
  </link>
  <joint name="leg_3" type="prismatic">
    <parent link="base_link"/><child link="leg_3_rod"/>
    <origin xyz="0.06 0 0" rpy="0 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0.255" upper="0.375" effort="1200" velocity="0.2"/>
  </joint>
  <link name="leg_3_rod">
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.008" length="0.30"/></geometry><material name="leg"/></visual>
  </link>
</robot>
