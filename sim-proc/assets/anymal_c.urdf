<?xml version="1.0"?>
<!--
  ANYmal C as ManiSkill3's AnymalC-Reach-v1 simulates it, reduced to its 13 moving rigid bodies.

  Written for streamrl (docs/tasks/quadruped-reach.md, "Robot model") from the URDF ManiSkill loads,
  haosulab/ManiSkill-ANYmalC@v0.1.1 urdf/anymal.urdf (BSD-3-Clause, Copyright 2020 ANYbotics AG):
  * every group of links joined by fixed joints is merged into one composite link (base + shells, battery,
    faces, cameras, lidar and the 4 HAA drives; HIP + hip_fixed + HFE drive; THIGH + thigh_fixed + KFE drive;
    SHANK + shank_fixed + FOOT). Masses, COMs and inertias (about the COM) are those of the composites.
  * all link frames are base-aligned at q = 0 (the original rpy rotations cancel about the joint axes), so
    every origin below has rpy = 0 and the axes are HAA +x, HFE/KFE +y.
  * joint limits are ManiSkill's; effort/velocity are the URDF's (unused: the PD drives clamp at 100 N m).
  * colliders are ManiSkill's primitives only: base cylinder, knee cylinders (on the thigh composite, the
    KFE drive housing), shank cylinders and foot spheres (r = 0.03). Collider names give their role.
  Gravity acts only on the original base link (6.222 kg at (-0.018, -0.002, 0.024)); a URDF cannot say
  that, so the simulator applies it (docs/tasks/common.md, "Pitfalls" 1).
-->
<robot name="anymal_c">
  <link name="base">
    <inertial>
      <origin xyz="-0.01779 -0.00018 0.0085" rpy="0 0 0"/>
      <mass value="26.37317"/>
      <inertia ixx="0.216712" ixy="0.008224" ixz="0.057933" iyy="1.785162" iyz="-0.001164" izz="1.833699"/>
    </inertial>
    <collision name="base">
      <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.075" length="0.75"/></geometry>
    </collision>
  </link>

  <!-- LF leg -->
  <joint name="LF_HAA" type="revolute">
    <parent link="base"/>
    <child link="LF_HIP"/>
    <origin xyz="0.2999 0.104 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.51" upper="0.49" effort="80" velocity="7.5"/>
  </joint>
  <link name="LF_HIP">
    <inertial>
      <origin xyz="0.05666 0.01739 -0.00046" rpy="0 0 0"/>
      <mass value="2.781"/>
      <inertia ixx="0.003296" ixy="-4.5e-05" ixz="-9.8e-05" iyy="0.004938" iyz="0.000136" izz="0.005833"/>
    </inertial>
  </link>
  <joint name="LF_HFE" type="revolute">
    <parent link="LF_HIP"/>
    <child link="LF_THIGH"/>
    <origin xyz="0.0599 0.08381 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1" upper="0.9" effort="80" velocity="7.5"/>
  </joint>
  <link name="LF_THIGH">
    <inertial>
      <origin xyz="-5e-05 0.03081 -0.2457" rpy="0 0 0"/>
      <mass value="3.071"/>
      <inertia ixx="0.029904" ixy="-4.4e-05" ixz="-9.4e-05" iyy="0.029564" iyz="0.004142" izz="0.004861"/>
    </inertial>
    <collision name="LF_KNEE">
      <origin xyz="0 0.0303 -0.285" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="LF_KFE" type="revolute">
    <parent link="LF_THIGH"/>
    <child link="LF_SHANK"/>
    <origin xyz="0 0.1003 -0.285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.3" upper="-0.3" effort="80" velocity="7.5"/>
  </joint>
  <link name="LF_SHANK">
    <inertial>
      <origin xyz="0.06125 0.00546 -0.08066" rpy="0 0 0"/>
      <mass value="0.58842"/>
      <inertia ixx="0.00881" ixy="5.4e-05" ixz="0.001819" iyy="0.010161" iyz="-2.3e-05" izz="0.00155"/>
    </inertial>
    <collision name="LF_SHANK">
      <origin xyz="0.1 0.01 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.2"/></geometry>
    </collision>
    <collision name="LF_FOOT">
      <origin xyz="0.08795 0.01305 -0.31547" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>

  <!-- RF leg -->
  <joint name="RF_HAA" type="revolute">
    <parent link="base"/>
    <child link="RF_HIP"/>
    <origin xyz="0.2999 -0.104 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.49" upper="0.51" effort="80" velocity="7.5"/>
  </joint>
  <link name="RF_HIP">
    <inertial>
      <origin xyz="0.05676 -0.01739 -0.00046" rpy="0 0 0"/>
      <mass value="2.781"/>
      <inertia ixx="0.003296" ixy="-4.5e-05" ixz="0.0001" iyy="0.00494" iyz="-0.000136" izz="0.005835"/>
    </inertial>
  </link>
  <joint name="RF_HFE" type="revolute">
    <parent link="RF_HIP"/>
    <child link="RF_THIGH"/>
    <origin xyz="0.0599 -0.08381 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.1" upper="0.9" effort="80" velocity="7.5"/>
  </joint>
  <link name="RF_THIGH">
    <inertial>
      <origin xyz="5e-05 -0.03081 -0.2457" rpy="0 0 0"/>
      <mass value="3.071"/>
      <inertia ixx="0.029904" ixy="-4.4e-05" ixz="0.000115" iyy="0.029564" iyz="-0.004142" izz="0.004861"/>
    </inertial>
    <collision name="RF_KNEE">
      <origin xyz="0 -0.0303 -0.285" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="RF_KFE" type="revolute">
    <parent link="RF_THIGH"/>
    <child link="RF_SHANK"/>
    <origin xyz="0 -0.1003 -0.285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.3" upper="-0.3" effort="80" velocity="7.5"/>
  </joint>
  <link name="RF_SHANK">
    <inertial>
      <origin xyz="0.06125 -0.00546 -0.08066" rpy="0 0 0"/>
      <mass value="0.58842"/>
      <inertia ixx="0.00881" ixy="-5.4e-05" ixz="0.001819" iyy="0.010161" iyz="2.3e-05" izz="0.00155"/>
    </inertial>
    <collision name="RF_SHANK">
      <origin xyz="0.1 -0.01 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.2"/></geometry>
    </collision>
    <collision name="RF_FOOT">
      <origin xyz="0.08795 -0.01305 -0.31547" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>

  <!-- LH leg -->
  <joint name="LH_HAA" type="revolute">
    <parent link="base"/>
    <child link="LH_HIP"/>
    <origin xyz="-0.2999 0.104 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.51" upper="0.49" effort="80" velocity="7.5"/>
  </joint>
  <link name="LH_HIP">
    <inertial>
      <origin xyz="-0.05676 0.01739 -0.00046" rpy="0 0 0"/>
      <mass value="2.781"/>
      <inertia ixx="0.003296" ixy="-4.5e-05" ixz="-0.0001" iyy="0.00494" iyz="0.000136" izz="0.005835"/>
    </inertial>
  </link>
  <joint name="LH_HFE" type="revolute">
    <parent link="LH_HIP"/>
    <child link="LH_THIGH"/>
    <origin xyz="-0.0599 0.08381 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.1" effort="80" velocity="7.5"/>
  </joint>
  <link name="LH_THIGH">
    <inertial>
      <origin xyz="-5e-05 0.03081 -0.2457" rpy="0 0 0"/>
      <mass value="3.071"/>
      <inertia ixx="0.029904" ixy="-4.4e-05" ixz="-0.000115" iyy="0.029564" iyz="0.004142" izz="0.004861"/>
    </inertial>
    <collision name="LH_KNEE">
      <origin xyz="0 0.0303 -0.285" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="LH_KFE" type="revolute">
    <parent link="LH_THIGH"/>
    <child link="LH_SHANK"/>
    <origin xyz="0 0.1003 -0.285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.3" upper="1.3" effort="80" velocity="7.5"/>
  </joint>
  <link name="LH_SHANK">
    <inertial>
      <origin xyz="-0.06125 0.00546 -0.08066" rpy="0 0 0"/>
      <mass value="0.58842"/>
      <inertia ixx="0.00881" ixy="-5.4e-05" ixz="-0.001819" iyy="0.010161" iyz="-2.3e-05" izz="0.00155"/>
    </inertial>
    <collision name="LH_SHANK">
      <origin xyz="-0.1 0.01 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.2"/></geometry>
    </collision>
    <collision name="LH_FOOT">
      <origin xyz="-0.08795 0.01305 -0.31547" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>

  <!-- RH leg -->
  <joint name="RH_HAA" type="revolute">
    <parent link="base"/>
    <child link="RH_HIP"/>
    <origin xyz="-0.2999 -0.104 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.49" upper="0.51" effort="80" velocity="7.5"/>
  </joint>
  <link name="RH_HIP">
    <inertial>
      <origin xyz="-0.05666 -0.01739 -0.00046" rpy="0 0 0"/>
      <mass value="2.781"/>
      <inertia ixx="0.003296" ixy="-4.5e-05" ixz="9.8e-05" iyy="0.004938" iyz="-0.000136" izz="0.005833"/>
    </inertial>
  </link>
  <joint name="RH_HFE" type="revolute">
    <parent link="RH_HIP"/>
    <child link="RH_THIGH"/>
    <origin xyz="-0.0599 -0.08381 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.1" effort="80" velocity="7.5"/>
  </joint>
  <link name="RH_THIGH">
    <inertial>
      <origin xyz="5e-05 -0.03081 -0.2457" rpy="0 0 0"/>
      <mass value="3.071"/>
      <inertia ixx="0.029904" ixy="-4.4e-05" ixz="9.4e-05" iyy="0.029564" iyz="-0.004142" izz="0.004861"/>
    </inertial>
    <collision name="RH_KNEE">
      <origin xyz="0 -0.0303 -0.285" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
  </link>
  <joint name="RH_KFE" type="revolute">
    <parent link="RH_THIGH"/>
    <child link="RH_SHANK"/>
    <origin xyz="0 -0.1003 -0.285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.3" upper="1.3" effort="80" velocity="7.5"/>
  </joint>
  <link name="RH_SHANK">
    <inertial>
      <origin xyz="-0.06125 -0.00546 -0.08066" rpy="0 0 0"/>
      <mass value="0.58842"/>
      <inertia ixx="0.00881" ixy="5.4e-05" ixz="-0.001819" iyy="0.010161" iyz="2.3e-05" izz="0.00155"/>
    </inertial>
    <collision name="RH_SHANK">
      <origin xyz="-0.1 -0.01 -0.2" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0175" length="0.2"/></geometry>
    </collision>
    <collision name="RH_FOOT">
      <origin xyz="-0.08795 -0.01305 -0.31547" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
  </link>
</robot>
