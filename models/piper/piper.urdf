<?xml version="1.0"?>
<!-- PiPER-like 6-DOF arm with a parallel gripper, written from the modified DH table of the AgileX PiPER
     (a = [0, 0, 285.03, -21.98, 0, 0] mm, alpha = [0, -pi/2, 0, pi/2, -pi/2, pi/2],
     d = [123, 0, 0, 250.75, 0, 91] mm, theta offsets [0, -172.22, -102.78, 0, 0, 0] deg).
     Joint i rotates about the DH z_i axis (positive = right-handed about z_i); the theta offsets sit in the
     joint origins. Frames link3 and link5 are the DH frames 3 and 5 turned by pi about their z axis, which
     puts the joint4 origin at (+0.02198, +0.25075, 0) and the joint6 origin at (0, +0.091, 0); every other
     link frame is its DH frame. The joint4 x is the DH a3 = 21.98 mm (some published URDFs carry 0.021984,
     4 micrometres off the table). The TCP sits 0.13503 m along link6 z (where the finger frames are).
     Geometry is primitive shapes; inertials are those of the shapes. -->
<robot name="piper">
  <material name="dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="grey"><color rgba="0.72 0.73 0.75 1"/></material>
  <material name="steel"><color rgba="0.45 0.47 0.5 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.035" rpy="0 0 0"/><mass value="1.0"/><inertia ixx="1.164583e-03" ixy="0" ixz="0" iyy="1.164583e-03" iyz="0" izz="1.512500e-03"/></inertial>
    <visual><origin xyz="0 0 0.035" rpy="0 0 0"/><geometry><cylinder radius="0.055" length="0.07"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 0.035" rpy="0 0 0"/><geometry><cylinder radius="0.055" length="0.07"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 -0.01" rpy="0 0 0"/><mass value="0.7"/><inertia ixx="8.268750e-04" ixy="0" ixz="0" iyy="8.268750e-04" iyz="0" izz="7.087500e-04"/></inertial>
    <visual><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0.142515 0 0" rpy="0 1.5707963267949 0"/><mass value="1.0"/><inertia ixx="6.995175e-03" ixy="0" ixz="0" iyy="6.995175e-03" iyz="0" izz="4.500000e-04"/></inertial>
    <visual><origin xyz="0.142515 0 0" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.03" length="0.28503"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.142515 0 0" rpy="0 1.5707963267949 0"/><geometry><cylinder radius="0.03" length="0.28503"/></geometry></collision>
  </link>
  <link name="link3">
    <inertial><origin xyz="0.01099 0.125375 0" rpy="-1.5707963267949 0 -0.0874335466187607"/><mass value="0.55"/><inertia ixx="2.989877e-03" ixy="0" ixz="0" iyy="2.989877e-03" iyz="0" izz="1.718750e-04"/></inertial>
    <visual><origin xyz="0.01099 0.125375 0" rpy="-1.5707963267949 0 -0.0874335466187607"/><geometry><cylinder radius="0.025" length="0.251712"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.01099 0.125375 0" rpy="-1.5707963267949 0 -0.0874335466187607"/><geometry><cylinder radius="0.025" length="0.251712"/></geometry></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 -0.03" rpy="0 0 0"/><mass value="0.35"/><inertia ixx="1.736000e-04" ixy="0" ixz="0" iyy="1.736000e-04" iyz="0" izz="1.372000e-04"/></inertial>
    <visual><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.028" length="0.06"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.028" length="0.06"/></geometry></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0.0455 0" rpy="1.5707963267949 0 0"/><mass value="0.3"/><inertia ixx="2.539000e-04" ixy="0" ixz="0" iyy="2.539000e-04" iyz="0" izz="9.375000e-05"/></inertial>
    <visual><origin xyz="0 0.0455 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.025" length="0.091"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0.0455 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.025" length="0.091"/></geometry></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0.0475" rpy="0 0 0"/><mass value="0.45"/><inertia ixx="6.421875e-04" ixy="0" ixz="0" iyy="4.734375e-04" iyz="0" izz="4.387500e-04"/></inertial>
    <visual><origin xyz="0 0 0.0475" rpy="0 0 0"/><geometry><box size="0.06 0.09 0.095"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 0.0475" rpy="0 0 0"/><geometry><box size="0.06 0.09 0.095"/></geometry></collision>
  </link>
  <link name="link7">
    <inertial><origin xyz="0 0.005 -0.02" rpy="0 0 0"/><mass value="0.03"/><inertia ixx="4.250000e-06" ixy="0" ixz="0" iyy="5.000000e-06" iyz="0" izz="1.250000e-06"/></inertial>
    <visual><origin xyz="0 0.005 -0.02" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.04"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="0 0.005 -0.02" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.04"/></geometry></collision>
  </link>
  <link name="link8">
    <inertial><origin xyz="0 -0.005 -0.02" rpy="0 0 0"/><mass value="0.03"/><inertia ixx="4.250000e-06" ixy="0" ixz="0" iyy="5.000000e-06" iyz="0" izz="1.250000e-06"/></inertial>
    <visual><origin xyz="0 -0.005 -0.02" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.04"/></geometry><material name="steel"/></visual>
    <collision><origin xyz="0 -0.005 -0.02" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.04"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.123" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="12.0" velocity="3.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 -0.135786615805159 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.14" effort="12.0" velocity="3.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.28503 0 0" rpy="0 0 1.34774324839002"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="0.0" effort="12.0" velocity="3.0"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.02198 0.25075 0" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.832" upper="1.832" effort="4.0" velocity="3.0"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.22" upper="1.22" effort="4.0" velocity="3.0"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0.091 0" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="4.0" velocity="3.0"/>
  </joint>
  <joint name="joint7" type="prismatic">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.13503" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="10.0" velocity="0.1"/>
  </joint>
  <joint name="joint8" type="prismatic">
    <parent link="link6"/><child link="link8"/>
    <origin xyz="0 0 0.13503" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="10.0" velocity="0.1"/>
  </joint>
</robot>
