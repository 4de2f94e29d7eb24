<?xml version="1.0"?>
<!--
  PUMA 560, standard DH parameters as in Corke's Robotics Toolbox (models.DH.Puma560):
  d1 = 0.67183, a2 = 0.4318, d3 = 0.15005, a3 = 0.0203, d4 = 0.4318 m; alpha = 90, 0, -90, 90, -90, 0 deg.
  Each URDF joint origin is the previous DH transform Tz(d) Tx(a) Rx(alpha), so link_i's frame is
  DH frame i-1 rotated by q_i. Limits of joints 1-3 are neuroplan's seed grid preset
  (widths 320, 250, 210 degrees, containing the seed's start [0,0,0] and goal [170,-45,80]);
  joints 4-6 use the toolbox's limits. Collision geometry: cylinders and spheres sized after the real arm.
-->
<robot name="puma560">
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.15 1"/></material>

  <link name="base_link">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.27" rpy="0 0 0"/><geometry><cylinder radius="0.1" length="0.54"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.27" rpy="0 0 0"/><geometry><cylinder radius="0.1" length="0.54"/></geometry></collision>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.443460952792061" upper="3.141592653589793" effort="100" velocity="2.0"/>
  </joint>
  <link name="link1">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.6" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.14"/></geometry><material name="orange"/></visual>
    <visual><origin xyz="0 0 0.67183" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.2"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0 0 0.6" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.14"/></geometry></collision>
    <collision><origin xyz="0 0 0.67183" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.2"/></geometry></collision>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.67183" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.0471975511965976" upper="3.3161255787892263" effort="100" velocity="2.0"/>
  </joint>
  <link name="link2">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.2159 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.07" length="0.4318"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.2159 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.07" length="0.4318"/></geometry></collision>
  </link>

  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.4318 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.9198621771937625" effort="100" velocity="2.0"/>
  </joint>
  <link name="link3">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.075" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.19"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0 0 0.075" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.19"/></geometry></collision>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.0203 0 0.15005" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.9198621771937625" upper="2.9670597283903604" effort="50" velocity="2.0"/>
  </joint>
  <link name="link4">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.2159" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.4318"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.2159" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.4318"/></geometry></collision>
  </link>

  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.4318" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7453292519943295" upper="1.7453292519943295" effort="50" velocity="2.0"/>
  </joint>
  <link name="link5">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.06"/></geometry><material name="orange"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.06"/></geometry></collision>
  </link>

  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.642575810304917" upper="4.642575810304917" effort="20" velocity="2.0"/>
  </joint>
  <link name="link6">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.1"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.1"/></geometry></collision>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="link6"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="flange"><inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>
