<?xml version="1.0"?>
<!--
  Franka Emika Panda as ManiSkill3's PushCube-v1 simulates it, reduced to its 10 rigid bodies.

  Written for streamrl (docs/tasks/push-cube.md, "Robot model") from ManiSkill's
  mani_skill/assets/robots/panda/panda_v2.urdf (ManiSkill, Apache-2.0; the kinematics and inertials are the
  standard Franka values of frankaemika/franka_ros franka_description, Apache-2.0):
  * kinematics: joint origins, rpy, axes and limits exactly as in ManiSkill's URDF; effort and
    velocity are the URDF's, unused (ManiSkill drives every joint with K = 1e3, D = 1e2, force limit 100).
  * inertials: links 0-6 and the fingers as in ManiSkill's URDF. The fixed chain panda_link7 ->
    panda_link8 (+0.107 z) -> panda_hand (rpy 0 0 -pi/4) -> panda_hand_tcp (+0.1034 z) is merged into one
    body "panda_link7": link7 (0.735522 kg) + hand (0.73 kg) = 1.465522 kg, COM and inertia (about the COM,
    link7 axes) by the parallel-axis theorem; this reproduces the composite of ManiSkill's links (COM (0.00176, -0.00139,
    -0.09916) and diag (0.016396, 0.013973, 0.006675) in world axes at q = 0, where link7 = Rx(pi) of the
    world). panda_hand_tcp is a frame of that body: T(0 0 0.107) Rz(-pi/4) T(0 0 0.1034), computed in code.
  * fingers: prismatic, on the merged body at T(0 0 0.107) Rz(-pi/4) T(0 0 0.0584) (the hand frame shifted
    +0.0584 z), axes +y / -y of the hand, limits [0, 0.04]; their 4 collision boxes each are the URDF's own.
  * colliders of links 0-7 and the hand (ManiSkill: one convex hull per collision mesh) are primitives
    sized from the hull AABBs of ManiSkill's collision meshes (radius = half the hull's thickness across the primitive's
    axis, 0.044-0.055 m, where Franka's own capsule approximation uses 0.04-0.06 m):
      link0 box = its AABB; link1 capsule along z (z -0.192..0.055) + capsule along y (y -0.129..0.055) for
      the joint-2 housing; link2 capsule along z (joint-2 housing, z -0.055..0.1295) + capsule along -y to
      -0.194; link3 capsule along z (z -0.121..0.055) + capsule along y at x = 0.0825 (joint-4 housing, y
      -0.055..0.111); link4 capsule along z (joint-4 housing, z -0.055..0.111) + capsule along y at
      x = -0.0825 (to y 0.124); link5 capsule along z (z -0.265..0.055) + capsule along z at y = 0.075
      (the forearm's offset part, AABB y max 0.13); link6 capsule along z (joint-6 housing, r 0.048) +
      capsule along y at x = 0.088 (joint-7 housing, r 0.044); link7 flange cylinder r 0.044 (z 0.052..0.107)
      + a sphere r 0.03 for the connector bump Franka places at 45 deg; the hand is a box = its AABB.
    Franka's capsules for link1 (down to z -0.393, i.e. through the table top) and the hand's second capsule
    (which covers the fingers) are not used: they would touch the table or the cube where the hull does not.
  Gravity is off on every robot link (ManiSkill balance_passive_force); the simulator sets it.
  Collision names give each collider's role; finger colliders carry friction 2.0 (docs/tasks/push-cube.md).
-->
<robot name="panda">
  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.041018 -0.00014 0.049974" rpy="0 0 0"/>
      <mass value="0.629769"/>
      <inertia ixx="0.00315" ixy="8.2904e-07" ixz="0.00015" iyy="0.00388" iyz="8.2299e-06" izz="0.004285"/>
    </inertial>
    <collision name="link0">
      <origin xyz="-0.04125 0.00005 0.07" rpy="0 0 0"/>
      <geometry><box size="0.2257 0.1893 0.14"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.1750"/>
  </joint>
  <link name="panda_link1">
    <inertial>
      <origin xyz="0.003875 0.002081 -0.04762" rpy="0 0 0"/>
      <mass value="4.970684"/>
      <inertia ixx="0.70337" ixy="-0.000139" ixz="0.006772" iyy="0.70661" iyz="0.019169" izz="0.009117"/>
    </inertial>
    <collision name="link1_column">
      <origin xyz="0 0 -0.0685" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.137"/></geometry>
    </collision>
    <collision name="link1_joint2_housing">
      <origin xyz="0 -0.0372 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.0744"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.1750"/>
  </joint>
  <link name="panda_link2">
    <inertial>
      <origin xyz="-0.003141 -0.02872 0.003495" rpy="0 0 0"/>
      <mass value="0.646926"/>
      <inertia ixx="0.007962" ixy="-0.003925" ixz="0.010254" iyy="0.02811" iyz="0.000704" izz="0.025995"/>
    </inertial>
    <collision name="link2_joint2_housing">
      <origin xyz="0 0 0.03725" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.0745"/></geometry>
    </collision>
    <collision name="link2_upper_arm">
      <origin xyz="0 -0.0695 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.139"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.1750"/>
  </joint>
  <link name="panda_link3">
    <inertial>
      <origin xyz="0.027518 0.039252 -0.066502" rpy="0 0 0"/>
      <mass value="3.228604"/>
      <inertia ixx="0.037242" ixy="-0.004761" ixz="-0.011396" iyy="0.036155" iyz="-0.012805" izz="0.01083"/>
    </inertial>
    <collision name="link3_upper_arm">
      <origin xyz="0 0 -0.033" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.066"/></geometry>
    </collision>
    <collision name="link3_joint4_housing">
      <origin xyz="0.0825 0.028 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.056"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.1750"/>
  </joint>
  <link name="panda_link4">
    <inertial>
      <origin xyz="-0.05317 0.104419 0.027454" rpy="0 0 0"/>
      <mass value="3.587895"/>
      <inertia ixx="0.025853" ixy="0.007796" ixz="-0.001332" iyy="0.019552" iyz="0.008641" izz="0.028323"/>
    </inertial>
    <collision name="link4_joint4_housing">
      <origin xyz="0 0 0.028" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.056"/></geometry>
    </collision>
    <collision name="link4_forearm">
      <origin xyz="-0.0825 0.0345 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.069"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.6100"/>
  </joint>
  <link name="panda_link5">
    <inertial>
      <origin xyz="-0.011953 0.041065 -0.038437" rpy="0 0 0"/>
      <mass value="1.225946"/>
      <inertia ixx="0.035549" ixy="-0.002117" ixz="-0.004037" iyy="0.029474" iyz="0.000229" izz="0.008627"/>
    </inertial>
    <collision name="link5_forearm">
      <origin xyz="0 0 -0.105" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.21"/></geometry>
    </collision>
    <collision name="link5_forearm_offset">
      <origin xyz="0 0.075 -0.13" rpy="0 0 0"/>
      <geometry><capsule radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.6100"/>
  </joint>
  <link name="panda_link6">
    <inertial>
      <origin xyz="0.060149 -0.014117 -0.010517" rpy="0 0 0"/>
      <mass value="1.666555"/>
      <inertia ixx="0.001964" ixy="0.000109" ixz="-0.001158" iyy="0.004354" iyz="0.000341" izz="0.005433"/>
    </inertial>
    <collision name="link6_joint6_housing">
      <origin xyz="0 0 0.00615" rpy="0 0 0"/>
      <geometry><capsule radius="0.048" length="0.0043"/></geometry>
    </collision>
    <collision name="link6_joint7_housing">
      <origin xyz="0.088 0.01515 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.044" length="0.0451"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.6100"/>
  </joint>
  <!-- panda_link7 + panda_link8 + panda_hand (+ the panda_hand_tcp frame), merged. -->
  <link name="panda_link7">
    <inertial>
      <origin xyz="0.0017561 0.0013882 0.0991564" rpy="0 0 0"/>
      <mass value="1.465522"/>
      <inertia ixx="0.01639604" ixy="0.00039496" ixz="-0.00071012" iyy="0.0139734" iyz="-0.00105381" izz="0.00667531"/>
    </inertial>
    <collision name="link7_flange">
      <origin xyz="0 0 0.0794" rpy="0 0 0"/>
      <geometry><cylinder radius="0.044" length="0.0548"/></geometry>
    </collision>
    <collision name="link7_connector">
      <origin xyz="0.05 0.05 0.08" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
    </collision>
    <!-- The hand's hull AABB (hand frame: x -0.0316..0.0316, y -0.104..0.1004, z -0.0259..0.066), placed by
         T(0 0 0.107) Rz(-pi/4). -->
    <collision name="hand">
      <origin xyz="-0.00127279 -0.00127279 0.12705" rpy="0 0 -0.7853981633974483"/>
      <geometry><box size="0.0632 0.2044 0.0919"/></geometry>
    </collision>
  </link>

  <joint name="panda_finger_joint1" type="prismatic">
    <parent link="panda_link7"/>
    <child link="panda_leftfinger"/>
    <origin xyz="0 0 0.1654" rpy="0 0 -0.7853981633974483"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
  </joint>
  <link name="panda_leftfinger">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
    <collision name="leftfinger_base">
      <origin xyz="0 0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.020"/></geometry>
    </collision>
    <collision name="leftfinger_base_inner">
      <origin xyz="0 0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <collision name="leftfinger_slope">
      <origin xyz="0 0.0159 0.02835" rpy="0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <collision name="leftfinger_pad">
      <origin xyz="0 0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>

  <joint name="panda_finger_joint2" type="prismatic">
    <parent link="panda_link7"/>
    <child link="panda_rightfinger"/>
    <origin xyz="0 0 0.1654" rpy="0 0 -0.7853981633974483"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.04" effort="100" velocity="0.2"/>
  </joint>
  <link name="panda_rightfinger">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.015"/>
      <inertia ixx="2.375e-06" ixy="0" ixz="0" iyy="2.375e-06" iyz="0" izz="7.5e-07"/>
    </inertial>
    <collision name="rightfinger_base">
      <origin xyz="0 -0.0185 0.011" rpy="0 0 0"/>
      <geometry><box size="0.022 0.015 0.020"/></geometry>
    </collision>
    <collision name="rightfinger_base_inner">
      <origin xyz="0 -0.0068 0.0022" rpy="0 0 0"/>
      <geometry><box size="0.022 0.0088 0.0038"/></geometry>
    </collision>
    <collision name="rightfinger_slope">
      <origin xyz="0 -0.0159 0.02835" rpy="-0.5235987755982988 0 0"/>
      <geometry><box size="0.0175 0.007 0.0235"/></geometry>
    </collision>
    <collision name="rightfinger_pad">
      <origin xyz="0 -0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>
</robot>
