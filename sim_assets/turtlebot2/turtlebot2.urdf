<?xml version="1.0"?>
<!--
  TurtleBot 2 for PyBullet, authored for gesturebot from the Kobuki's and TurtleBot 2's
  published dimensions (primitive shapes only, no meshes).

  Frames follow REP 103 (x forward, y left, z up). base_link sits on the wheel axle,
  0.035 m above the ground (the wheel radius). Masses: Kobuki base 2.4 kg, wheels
  0.10 kg each, casters 0.01 kg, three plates with standoffs 0.35 kg each, netbook
  1.3 kg, Kinect 0.55 kg: 5.5 kg in all (a TurtleBot 2 weighs about 6.3 kg with its
  cables and mounts). Inertias are those of the solid primitives drawn.

  Kobuki: 0.351 m across, wheel radius 0.035 m, wheel separation 0.230 m.
  camera_link is the depth sensor's frame (x along the optical axis), 0.50 m up.
-->
<robot name="turtlebot2">
  <material name="dark"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="grey"><color rgba="0.55 0.55 0.55 1"/></material>
  <material name="plate"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="silver"><color rgba="0.8 0.8 0.82 1"/></material>

  <!-- Kobuki body: a cylinder 0.351 m across from 0.015 m to 0.105 m above the ground -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.025"/>
      <mass value="2.4"/>
      <inertia ixx="0.0202" ixy="0" ixz="0" iyy="0.0202" iyz="0" izz="0.0370"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025"/>
      <geometry><cylinder radius="0.1755" length="0.09"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025"/>
      <geometry><cylinder radius="0.1755" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left_link"/>
    <origin xyz="0 0.115 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_left_link">
    <inertial>
      <mass value="0.10"/>
      <inertia ixx="3.4e-5" ixy="0" ixz="0" iyy="6.1e-5" iyz="0" izz="3.4e-5"/>
    </inertial>
    <visual>
      <origin rpy="-1.5707963 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0206"/></geometry>
      <material name="grey"/>
    </visual>
    <!-- a sphere, not the cylinder: Bullet's cylinder is faceted, and rolling on its
         facets makes the effective radius wobble by 2 % -->
    <collision>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/></contact>
  </link>

  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right_link"/>
    <origin xyz="0 -0.115 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_right_link">
    <inertial>
      <mass value="0.10"/>
      <inertia ixx="3.4e-5" ixy="0" ixz="0" iyy="6.1e-5" iyz="0" izz="3.4e-5"/>
    </inertial>
    <visual>
      <origin rpy="-1.5707963 0 0"/>
      <geometry><cylinder radius="0.035" length="0.0206"/></geometry>
      <material name="grey"/>
    </visual>
    <!-- a sphere, not the cylinder: Bullet's cylinder is faceted, and rolling on its
         facets makes the effective radius wobble by 2 % -->
    <collision>
      <geometry><sphere radius="0.035"/></geometry>
    </collision>
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/></contact>
  </link>

  <!-- casters: frictionless spheres touching the ground, front and back -->
  <joint name="caster_front_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_front_link"/>
    <origin xyz="0.115 0 -0.0178"/>
  </joint>
  <link name="caster_front_link">
    <inertial>
      <mass value="0.01"/>
      <inertia ixx="1.2e-6" ixy="0" ixz="0" iyy="1.2e-6" iyz="0" izz="1.2e-6"/>
    </inertial>
    <collision><geometry><sphere radius="0.017"/></geometry></collision>
    <contact><lateral_friction value="0.0"/><rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/></contact>
  </link>
  <joint name="caster_back_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster_back_link"/>
    <origin xyz="-0.135 0 -0.0178"/>
  </joint>
  <link name="caster_back_link">
    <inertial>
      <mass value="0.01"/>
      <inertia ixx="1.2e-6" ixy="0" ixz="0" iyy="1.2e-6" iyz="0" izz="1.2e-6"/>
    </inertial>
    <collision><geometry><sphere radius="0.017"/></geometry></collision>
    <contact><lateral_friction value="0.0"/><rolling_friction value="0.0"/>
      <spinning_friction value="0.0"/></contact>
  </link>

  <!-- the stacked plates (0.145, 0.265 and 0.420 m above the ground) on standoffs -->
  <joint name="plate_bottom_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_bottom_link"/>
    <origin xyz="0 0 0.110"/>
  </joint>
  <link name="plate_bottom_link">
    <inertial>
      <origin xyz="0 0 -0.02"/>
      <mass value="1.65"/>
      <inertia ixx="0.011" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.020"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
      <material name="plate"/>
    </visual>
    <!-- the netbook on the bottom plate -->
    <visual>
      <origin xyz="-0.02 0 0.02"/>
      <geometry><box size="0.20 0.26 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
    </collision>
  </link>
  <joint name="plate_middle_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_middle_link"/>
    <origin xyz="0 0 0.230"/>
  </joint>
  <link name="plate_middle_link">
    <inertial>
      <origin xyz="0 0 -0.06"/>
      <mass value="0.35"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0045"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
      <material name="plate"/>
    </visual>
    <visual>
      <origin xyz="0.10 0.10 -0.06"/>
      <geometry><cylinder radius="0.006" length="0.12"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="0.10 -0.10 -0.06"/>
      <geometry><cylinder radius="0.006" length="0.12"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="-0.10 0.10 -0.06"/>
      <geometry><cylinder radius="0.006" length="0.12"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="-0.10 -0.10 -0.06"/>
      <geometry><cylinder radius="0.006" length="0.12"/></geometry>
      <material name="silver"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
    </collision>
  </link>
  <joint name="plate_top_joint" type="fixed">
    <parent link="base_link"/>
    <child link="plate_top_link"/>
    <origin xyz="0 0 0.385"/>
  </joint>
  <link name="plate_top_link">
    <inertial>
      <origin xyz="0 0 -0.078"/>
      <mass value="0.35"/>
      <inertia ixx="0.0029" ixy="0" ixz="0" iyy="0.0029" iyz="0" izz="0.0045"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
      <material name="plate"/>
    </visual>
    <visual>
      <origin xyz="0.10 0.10 -0.078"/>
      <geometry><cylinder radius="0.006" length="0.155"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="0.10 -0.10 -0.078"/>
      <geometry><cylinder radius="0.006" length="0.155"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="-0.10 0.10 -0.078"/>
      <geometry><cylinder radius="0.006" length="0.155"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="-0.10 -0.10 -0.078"/>
      <geometry><cylinder radius="0.006" length="0.155"/></geometry>
      <material name="silver"/>
    </visual>
    <collision>
      <geometry><cylinder radius="0.16" length="0.006"/></geometry>
    </collision>
  </link>

  <!-- the Kinect on the top plate; camera_link at its depth sensor, 0.50 m up -->
  <joint name="kinect_joint" type="fixed">
    <parent link="plate_top_link"/>
    <child link="kinect_link"/>
    <origin xyz="-0.02 0 0.048"/>
  </joint>
  <link name="kinect_link">
    <inertial>
      <mass value="0.55"/>
      <inertia ixx="0.0036" ixy="0" ixz="0" iyy="0.00045" iyz="0" izz="0.0036"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015"/>
      <geometry><box size="0.064 0.28 0.038"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.02"/>
      <geometry><box size="0.05 0.07 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015"/>
      <geometry><box size="0.064 0.28 0.038"/></geometry>
    </collision>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="kinect_link"/>
    <child link="camera_link"/>
    <origin xyz="0.033 -0.02 0.032"/>
  </joint>
  <link name="camera_link">
    <inertial>
      <mass value="0.001"/>
      <inertia ixx="1e-8" ixy="0" ixz="0" iyy="1e-8" iyz="0" izz="1e-8"/>
    </inertial>
  </link>
</robot>
