<?xml version="1.0"?>
<!--
HIRO (Kawada HIRO, 15 DoF: chest yaw, head yaw/pitch, two 6-DoF arms), written for
snapsense by robots/hiro.py from shared/spec/hiro.md. Regenerate with
`python -m robots.hiro`; do not edit by hand.

Sources per block (tags of hiro.md 1):
- joint origins, axes, rpy: PA model/main_pivot.wrl (hiro.md 3.1); RARM_JOINT5 offset
  (-0.019, 0.0, -0.08) (ikfast: 'sim' = main_pivot.wrl, the simulated world; 'ikfast' = the controller /
  logged chain, hiro.md 3.2, 8).
- position limits: PA main_pivot.wrl for the head; NX HiroNX.urdf / NXO for the rest
  (LARM_JOINT3 mirrored as NXO).
- velocity limits: NXO main.wrl uvlimit.
- effort limits: PLACEHOLDERS (NXO 100 / 150 / 200 N m); no source gives real values.
- inertials: PA main_pivot.wrl (= HIRO-NX VRML), tensors about the CoM in link axes; the
  left arm mirrors the right arm in y (hiro.md 4).
- r_wrist_ft / l_wrist_ft: wrist F/T sensor frames at the wrist-roll link origins, link axes
  (PA main_pivot.wrl ForceSensor lfsensor, hiro.md 5.1).
- r_tool: TCP ePh = (-0.051, 0.002, -0.0225) in RARM_LINK5, eRh = I (PA
  forceSensorPlugin_impl.cpp, PIVOTAPPROACH; hiro.md 5.3). l_tool: (0.0715, 0, 0) (5.3).
- r_male_part: male cover part frame M, xyz (-0.05135, 0.0037, 0.00114) rpy (0, pi/2, 0) in
  RARM_LINK5 (hiro.md 5.2, parts.md 2).
- visual/collision geometry: our own simple primitives (not from any source).
Frame links (r_wrist_ft, r_tool, ...) are frames, not bodies: they carry a 1e-6 kg token
inertial only because PyBullet would otherwise give each of them 1 kg.
-->
<robot name="hiro">
  <material name="dark"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="white"><color rgba="0.93 0.93 0.93 1"/></material>
  <!-- base = world frame W -->
  <link name="WAIST">
    <inertial><origin xyz="-0.00038809 1.66e-06 0.16466017" rpy="0 0 0"/><mass value="3.11081"/><inertia ixx="0.0347318" ixy="5.78e-06" ixz="-3.341e-05" iyy="0.03474816" iyz="6.3e-07" izz="0.00438238"/></inertial>
    <visual><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><box size="0.2 0.22 0.3"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><box size="0.2 0.22 0.3"/></geometry></collision>
  </link>
  <link name="CHEST_LINK0">
    <inertial><origin xyz="-0.00493378 -0.00097682 0.34405202" rpy="0 0 0"/><mass value="6.20761"/><inertia ixx="0.06395752" ixy="-0.00022833" ixz="0.00011172" iyy="0.03108451" iyz="6.48e-05" izz="0.05011067"/></inertial>
    <visual><origin xyz="-0.01 0 0.3" rpy="0 0 0"/><geometry><box size="0.2 0.26 0.26"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.01 0 0.3" rpy="0 0 0"/><geometry><box size="0.2 0.26 0.26"/></geometry></collision>
  </link>
  <link name="HEAD_LINK0">
    <inertial><origin xyz="-2.292e-05 0.00547848 -0.00784016" rpy="0 0 0"/><mass value="0.317929"/><inertia ixx="0.00027682" ixy="3e-08" ixz="-3.3e-07" iyy="0.00013009" iyz="-1.092e-05" izz="0.00020954"/></inertial>
    <visual><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.05"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.05"/></geometry></collision>
  </link>
  <link name="HEAD_LINK1">
    <inertial><origin xyz="5.02e-06 -0.01667768 0.01631533" rpy="0 0 0"/><mass value="0.08085931"/><inertia ixx="8.07e-05" ixy="-3e-08" ixz="0" iyy="3.025e-05" iyz="-1.277e-05" izz="6.637e-05"/></inertial>
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.1 0.14 0.1"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><box size="0.1 0.14 0.1"/></geometry></collision>
  </link>
  <link name="RARM_LINK0">
    <inertial><origin xyz="-0.00226388 0.00521383 0.01560807" rpy="0 0 0"/><mass value="1.32626"/><inertia ixx="0.00207537" ixy="-0.00011276" ixz="8.927e-05" iyy="0.00240295" iyz="4.57e-05" izz="0.00141912"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="RARM_LINK1">
    <inertial><origin xyz="-5.236e-05 -0.05831338 -0.10706059" rpy="0 0 0"/><mass value="1.14898"/><inertia ixx="0.01541678" ixy="-9.7e-07" ixz="3.52e-06" iyy="0.01471175" iyz="-0.00213705" izz="0.00126575"/></inertial>
    <visual><origin xyz="0 -0.05 -0.12" rpy="0 0 0"/><geometry><box size="0.07 0.06 0.3"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 -0.05 -0.12" rpy="0 0 0"/><geometry><box size="0.07 0.06 0.3"/></geometry></collision>
  </link>
  <link name="RARM_LINK2">
    <inertial><origin xyz="-2.254e-05 -0.00167107 -0.07151163" rpy="0 0 0"/><mass value="0.57751838"/><inertia ixx="0.00143966" ixy="3e-07" ixz="1.2e-06" iyy="0.00141763" iyz="7.596e-05" izz="0.0001972"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry></collision>
  </link>
  <link name="RARM_LINK3">
    <inertial><origin xyz="-1.788e-05 0.00395812 -0.2027305" rpy="0 0 0"/><mass value="0.45741788"/><inertia ixx="0.00069205" ixy="-3e-08" ixz="5.2e-07" iyy="0.00068903" iyz="1.915e-05" izz="0.00013509"/></inertial>
    <visual><origin xyz="-0.005 0 -0.13" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.2"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.005 0 -0.13" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.2"/></geometry></collision>
  </link>
  <link name="RARM_LINK4">
    <inertial><origin xyz="0.00243131 -0.00379733 -0.05770359" rpy="0 0 0"/><mass value="0.41843443"/><inertia ixx="0.00052016" ixy="-1.69e-06" ixz="7.9e-06" iyy="0.00050569" iyz="5.377e-05" izz="0.00014004"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.035" length="0.07"/></geometry><material name="white"/></visual>
    <visual><origin xyz="-0.02 0 -0.05" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.07"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.035" length="0.07"/></geometry></collision>
    <collision><origin xyz="-0.02 0 -0.05" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.07"/></geometry></collision>
  </link>
  <link name="RARM_LINK5">
    <inertial><origin xyz="-0.04847597 3.2e-06 -0.03889875" rpy="0 0 0"/><mass value="1.05156"/><inertia ixx="0.00194072" ixy="-1.1e-07" ixz="-0.00042482" iyy="0.00209392" iyz="-1.2e-07" izz="0.00035788"/></inertial>
    <visual><origin xyz="-0.01 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.022" length="0.02"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="-0.01 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.022" length="0.02"/></geometry></collision>
  </link>
  <link name="LARM_LINK0">
    <inertial><origin xyz="-0.00226388 -0.00521383 0.01560807" rpy="0 0 0"/><mass value="1.32626"/><inertia ixx="0.00207537" ixy="0.00011276" ixz="8.927e-05" iyy="0.00240295" iyz="-4.57e-05" izz="0.00141912"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.09"/></geometry></collision>
  </link>
  <link name="LARM_LINK1">
    <inertial><origin xyz="-5.236e-05 0.05831338 -0.10706059" rpy="0 0 0"/><mass value="1.14898"/><inertia ixx="0.01541678" ixy="9.7e-07" ixz="3.52e-06" iyy="0.01471175" iyz="0.00213705" izz="0.00126575"/></inertial>
    <visual><origin xyz="0 0.05 -0.12" rpy="0 0 0"/><geometry><box size="0.07 0.06 0.3"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0.05 -0.12" rpy="0 0 0"/><geometry><box size="0.07 0.06 0.3"/></geometry></collision>
  </link>
  <link name="LARM_LINK2">
    <inertial><origin xyz="-2.254e-05 0.00167107 -0.07151163" rpy="0 0 0"/><mass value="0.57751838"/><inertia ixx="0.00143966" ixy="-3e-07" ixz="1.2e-06" iyy="0.00141763" iyz="-7.596e-05" izz="0.0001972"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry></collision>
  </link>
  <link name="LARM_LINK3">
    <inertial><origin xyz="-1.788e-05 -0.00395812 -0.2027305" rpy="0 0 0"/><mass value="0.45741788"/><inertia ixx="0.00069205" ixy="3e-08" ixz="5.2e-07" iyy="0.00068903" iyz="-1.915e-05" izz="0.00013509"/></inertial>
    <visual><origin xyz="-0.005 0 -0.13" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.2"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.005 0 -0.13" rpy="0 0 0"/><geometry><box size="0.06 0.06 0.2"/></geometry></collision>
  </link>
  <link name="LARM_LINK4">
    <inertial><origin xyz="0.00243131 0.00379733 -0.05770359" rpy="0 0 0"/><mass value="0.41843443"/><inertia ixx="0.00052016" ixy="1.69e-06" ixz="7.9e-06" iyy="0.00050569" iyz="-5.377e-05" izz="0.00014004"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.035" length="0.07"/></geometry><material name="white"/></visual>
    <visual><origin xyz="-0.02 0 -0.05" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.07"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0" rpy="1.570796327 0 0"/><geometry><cylinder radius="0.035" length="0.07"/></geometry></collision>
    <collision><origin xyz="-0.02 0 -0.05" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.07"/></geometry></collision>
  </link>
  <link name="LARM_LINK5">
    <inertial><origin xyz="-0.04847597 -3.2e-06 -0.03889875" rpy="0 0 0"/><mass value="1.05156"/><inertia ixx="0.00194072" ixy="1.1e-07" ixz="-0.00042482" iyy="0.00209392" iyz="1.2e-07" izz="0.00035788"/></inertial>
    <visual><origin xyz="-0.01 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.022" length="0.02"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="-0.01 0 0" rpy="0 1.570796327 0"/><geometry><cylinder radius="0.022" length="0.02"/></geometry></collision>
  </link>
  <!-- wrist F/T sensor frame; carries the gripper stand-in (visual) -->
  <link name="r_wrist_ft">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
    <visual><origin xyz="-0.037 0 0.03" rpy="0 0 0"/><geometry><box size="0.01 0.024 0.05"/></geometry><material name="dark"/></visual>
    <visual><origin xyz="-0.018 0 0.04" rpy="0 0 0"/><geometry><box size="0.03 0.03 0.03"/></geometry><material name="dark"/></visual>
  </link>
  <link name="l_wrist_ft">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
  </link>
  <!-- Pivot Approach TCP (ePh) -->
  <link name="r_tool">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
  </link>
  <link name="l_tool">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
  </link>
  <!-- male cover frame M (coincides with F when mated) -->
  <link name="r_male_part">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/><inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/></inertial>
  </link>
  <joint name="CHEST_JOINT0" type="revolute">
    <parent link="WAIST"/><child link="CHEST_LINK0"/><origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.84489" upper="2.84489" velocity="1.9199" effort="100"/>
  </joint>
  <joint name="HEAD_JOINT0" type="revolute">
    <parent link="CHEST_LINK0"/><child link="HEAD_LINK0"/><origin xyz="0 0 0.4855" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.785398" upper="0.785398" velocity="2.618" effort="100"/>
  </joint>
  <joint name="HEAD_JOINT1" type="revolute">
    <parent link="HEAD_LINK0"/><child link="HEAD_LINK1"/><origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.523599" upper="0.785398" velocity="4.3633" effort="100"/>
  </joint>
  <joint name="RARM_JOINT0" type="revolute">
    <parent link="CHEST_LINK0"/><child link="RARM_LINK0"/><origin xyz="0 -0.15 0.355" rpy="0.261799 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.53589" upper="1.53589" velocity="3.002" effort="150"/>
  </joint>
  <joint name="RARM_JOINT1" type="revolute">
    <parent link="RARM_LINK0"/><child link="RARM_LINK1"/><origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.44346" upper="1.0472" velocity="2.3213" effort="200"/>
  </joint>
  <joint name="RARM_JOINT2" type="revolute">
    <parent link="RARM_LINK1"/><child link="RARM_LINK2"/><origin xyz="0 -0.08 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.75762" upper="0" velocity="3.7525" effort="100"/>
  </joint>
  <joint name="RARM_JOINT3" type="revolute">
    <parent link="RARM_LINK2"/><child link="RARM_LINK3"/><origin xyz="-0.02 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.87979" upper="1.8326" velocity="4.6077" effort="100"/>
  </joint>
  <joint name="RARM_JOINT4" type="revolute">
    <parent link="RARM_LINK3"/><child link="RARM_LINK4"/><origin xyz="0 0 -0.23" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.74533" upper="1.74533" velocity="3.9095" effort="100"/>
  </joint>
  <joint name="RARM_JOINT5" type="revolute">
    <parent link="RARM_LINK4"/><child link="RARM_LINK5"/><origin xyz="-0.019 0 -0.08" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.84489" upper="2.84489" velocity="5.236" effort="100"/>
  </joint>
  <joint name="LARM_JOINT0" type="revolute">
    <parent link="CHEST_LINK0"/><child link="LARM_LINK0"/><origin xyz="0 0.15 0.355" rpy="-0.261799 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.53589" upper="1.53589" velocity="3.002" effort="150"/>
  </joint>
  <joint name="LARM_JOINT1" type="revolute">
    <parent link="LARM_LINK0"/><child link="LARM_LINK1"/><origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.44346" upper="1.0472" velocity="2.3213" effort="200"/>
  </joint>
  <joint name="LARM_JOINT2" type="revolute">
    <parent link="LARM_LINK1"/><child link="LARM_LINK2"/><origin xyz="0 0.08 -0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.75762" upper="0" velocity="3.9968" effort="100"/>
  </joint>
  <joint name="LARM_JOINT3" type="revolute">
    <parent link="LARM_LINK2"/><child link="LARM_LINK3"/><origin xyz="-0.02 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.8326" upper="2.87979" velocity="4.6077" effort="100"/>
  </joint>
  <joint name="LARM_JOINT4" type="revolute">
    <parent link="LARM_LINK3"/><child link="LARM_LINK4"/><origin xyz="0 0 -0.23" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.74533" upper="1.74533" velocity="3.9095" effort="100"/>
  </joint>
  <joint name="LARM_JOINT5" type="revolute">
    <parent link="LARM_LINK4"/><child link="LARM_LINK5"/><origin xyz="-0.019 0 -0.08" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.84489" upper="2.84489" velocity="5.236" effort="100"/>
  </joint>
  <joint name="RARM_FT_JOINT" type="fixed">
    <parent link="RARM_LINK5"/><child link="r_wrist_ft"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="LARM_FT_JOINT" type="fixed">
    <parent link="LARM_LINK5"/><child link="l_wrist_ft"/><origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="RARM_TOOL_JOINT" type="fixed">
    <parent link="r_wrist_ft"/><child link="r_tool"/><origin xyz="-0.051 0.002 -0.0225" rpy="0 0 0"/>
  </joint>
  <joint name="LARM_TOOL_JOINT" type="fixed">
    <parent link="l_wrist_ft"/><child link="l_tool"/><origin xyz="0.0715 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="RARM_PART_JOINT" type="fixed">
    <parent link="r_wrist_ft"/><child link="r_male_part"/><origin xyz="-0.05135 0.0037 0.00114" rpy="0 1.570796327 0"/>
  </joint>
</robot>
