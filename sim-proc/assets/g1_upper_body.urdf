<?xml version="1.0"?>
<!--
  Unitree G1 upper body as ManiSkill3's UnitreeG1TransportBox-v1 simulates it: a welded pelvis, the torso,
  two 5-joint arms and two 7-joint three-finger hands (25 revolute joints), 26 rigid bodies.

  Written for streamrl (docs/tasks/transport-box.md, "Robot model") from ManiSkill's
  mani_skill/assets/robots/g1_humanoid/g1_simplified_upper_body.urdf (from unitreerobotics/unitree_ros
  g1_description, BSD-3-Clause, Copyright 2016-2022 HangZhou YuShu TECHNOLOGY CO., LTD):
  * kinematics: every joint origin, rpy, axis and limit exactly as in ManiSkill's URDF; effort and
    velocity are the URDF's, unused (ManiSkill drives all 25 joints with K = 1e3, D = 1e2, force limit 100).
  * inertials: as ManiSkill's per-link values, with the fixed groups merged by the parallel-axis theorem:
    torso_link + head_link + logo_link = 7.52036 kg and left/right elbow_roll_link + palm_link (+0.12 x) =
    0.50826 kg; both reproduce the composites of ManiSkill's links. The palm's children (zero, three, five) hang on the
    merged elbow_roll body at their palm origins + 0.12 x. The tcp links are frames computed in code (palm +
    (0.07, -/+0.035, 0)). The pelvis keeps its own inertial; the legs (all joints fixed, no colliders) and
    the collider-free imu are omitted, as nothing of them moves or touches anything.
  * colliders (ManiSkill: one convex hull per mesh, plus the URDF's primitives) are primitives sized from the
    hull AABBs of ManiSkill's collision meshes: torso = its AABB split at z = 0.21 into a full-width chest (y +-0.128) and a
    waist narrowed to y +-0.11 (the AABB's +-0.128 is the chest's shoulder-motor width; at full width the
    waist box would touch the shoulder_yaw hulls, y >= 0.125, whenever the arms hang down); head = its AABB;
    shoulder_roll = the URDF's cylinder (r 0.03, L 0.03); shoulder_yaw = capsule along z (r 0.033 = half the
    AABB's x/y width); elbow_pitch = capsule along x (r 0.033); elbow_roll = capsule along x (r 0.03);
    palm, two, three/five, four/six = boxes = their AABBs; one = the URDF's box 0.02 x 0.03 x 0.02.
    The right side mirrors the left in y (as the meshes do). Collision names give each collider's role.
  Gravity is off on every link (balance_passive_force) and ManiSkill's self-collision groups are applied by the
  simulator; fingers and palms carry friction 2.0 (docs/tasks/transport-box.md).
-->
<robot name="g1_upper_body">
  <!-- Welded to the world (fix_root_link); the legs, fixed to it and collider-free, are omitted. -->
  <link name="pelvis">
    <inertial>
      <origin xyz="0 0 -0.07605" rpy="0 0 0"/>
      <mass value="2.86"/>
      <inertia ixx="0.0079143" ixy="0" ixz="1.6e-06" iyy="0.0069837" iyz="0" izz="0.0059404"/>
    </inertial>
  </link>

  <joint name="torso_joint" type="revolute">
    <parent link="pelvis"/>
    <child link="torso_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="88" velocity="32"/>
  </joint>
  <!-- torso_link + head_link + logo_link, merged (all at the torso origin, rpy 0). -->
  <link name="torso_link">
    <inertial>
      <origin xyz="0.001877909 0.002294569 0.208747457" rpy="0 0 0"/>
      <mass value="7.52036333"/>
      <inertia ixx="0.1284642783" ixy="-0.000101624266" ixz="0.001191630086" iyy="0.1117417496" iyz="0.00095407162" izz="0.0350665187"/>
    </inertial>
    <collision name="torso_chest">
      <origin xyz="0.0005 5e-05 0.26535" rpy="0 0 0"/>
      <geometry><box size="0.1702 0.2559 0.1107"/></geometry>
    </collision>
    <collision name="torso_waist">
      <origin xyz="0.0005 0 0.09185" rpy="0 0 0"/>
      <geometry><box size="0.1702 0.22 0.2363"/></geometry>
    </collision>
    <collision name="head">
      <origin xyz="-0.00345 0.0001 0.4089" rpy="0 0 0"/>
      <geometry><box size="0.1351 0.1888 0.202"/></geometry>
    </collision>
  </link>

  <!-- left arm -->
  <joint name="left_shoulder_pitch_joint" type="revolute">
    <parent link="torso_link"/>
    <child link="left_shoulder_pitch_link"/>
    <origin xyz="-0.0025 0.10396 0.25928" rpy="0.27925 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9671" upper="2.7925" effort="21" velocity="53"/>
  </joint>
  <link name="left_shoulder_pitch_link">
    <inertial>
      <origin xyz="-0.001431 0.048811 0.001304" rpy="0 0 0"/>
      <mass value="0.713"/>
      <inertia ixx="0.0004614" ixy="-9.3e-06" ixz="1e-05" iyy="0.0004146" iyz="5.5e-06" izz="0.0004416"/>
    </inertial>
  </link>
  <joint name="left_shoulder_roll_joint" type="revolute">
    <parent link="left_shoulder_pitch_link"/>
    <child link="left_shoulder_roll_link"/>
    <origin xyz="0 0.052 0" rpy="-0.27925 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5882" upper="2.2515" effort="21" velocity="53"/>
  </joint>
  <link name="left_shoulder_roll_link">
    <inertial>
      <origin xyz="-0.003415 0.006955 -0.064598" rpy="0 0 0"/>
      <mass value="0.642"/>
      <inertia ixx="0.0006159" ixy="0" ixz="-5.6e-06" iyy="0.0006835" iyz="2.1e-06" izz="0.000373"/>
    </inertial>
    <collision name="left_shoulder_roll">
      <origin xyz="-0.004 0.006 -0.053" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="left_shoulder_yaw_joint" type="revolute">
    <parent link="left_shoulder_roll_link"/>
    <child link="left_shoulder_yaw_link"/>
    <origin xyz="-0.00354 0.0062424 -0.1032" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="21" velocity="53"/>
  </joint>
  <link name="left_shoulder_yaw_link">
    <inertial>
      <origin xyz="0.000375 -0.00444 -0.072374" rpy="0 0 0"/>
      <mass value="0.713"/>
      <inertia ixx="0.0009699" ixy="7.1e-06" ixz="7.8e-06" iyy="0.0009691" iyz="-4.49e-05" izz="0.0003826"/>
    </inertial>
    <collision name="left_shoulder_yaw">
      <origin xyz="-5e-05 -0.0012 -0.0434" rpy="0 0 0"/>
      <geometry><capsule radius="0.033" length="0.0844"/></geometry>
    </collision>
  </link>
  <joint name="left_elbow_pitch_joint" type="revolute">
    <parent link="left_shoulder_yaw_link"/>
    <child link="left_elbow_pitch_link"/>
    <origin xyz="0 0.00189 -0.0855" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2268" upper="3.4208" effort="21" velocity="53"/>
  </joint>
  <link name="left_elbow_pitch_link">
    <inertial>
      <origin xyz="0.064497 0.002873 0" rpy="0 0 0"/>
      <mass value="0.601"/>
      <inertia ixx="0.0002845" ixy="8.06e-05" ixz="9e-09" iyy="0.0004647" iyz="5e-09" izz="0.0004712"/>
    </inertial>
    <collision name="left_elbow_pitch">
      <origin xyz="0.035 0 0" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.033" length="0.064"/></geometry>
    </collision>
  </link>
  <joint name="left_elbow_roll_joint" type="revolute">
    <parent link="left_elbow_pitch_link"/>
    <child link="left_elbow_roll_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0943" upper="2.0943" effort="21" velocity="53"/>
  </joint>
  <!-- left_elbow_roll_link + left_palm_link (fixed at +0.12 x), merged; left_tcp_link is a frame of it. -->
  <link name="left_elbow_roll_link">
    <inertial>
      <origin xyz="0.133813769 0.001471207 0.000265832" rpy="0 0 0"/>
      <mass value="0.50826043"/>
      <inertia ixx="0.000285902235" ixy="-2.2388763e-05" ixz="-1.3225765e-05" iyy="0.002397382621" iyz="1.012262e-06" izz="0.00226631264"/>
    </inertial>
    <collision name="left_elbow_roll">
      <origin xyz="0.06055 -0.0002 0" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.03" length="0.0611"/></geometry>
    </collision>
    <collision name="left_palm">
      <origin xyz="0.1675 -0.00025 0" rpy="0 0 0"/>
      <geometry><box size="0.095 0.0335 0.082"/></geometry>
    </collision>
  </link>

  <!-- right arm -->
  <joint name="right_shoulder_pitch_joint" type="revolute">
    <parent link="torso_link"/>
    <child link="right_shoulder_pitch_link"/>
    <origin xyz="-0.0025 -0.10396 0.25928" rpy="-0.27925 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.9671" upper="2.7925" effort="21" velocity="53"/>
  </joint>
  <link name="right_shoulder_pitch_link">
    <inertial>
      <origin xyz="-0.001431 -0.048811 0.001304" rpy="0 0 0"/>
      <mass value="0.713"/>
      <inertia ixx="0.0004614" ixy="9.3e-06" ixz="1e-05" iyy="0.0004146" iyz="-5.5e-06" izz="0.0004416"/>
    </inertial>
  </link>
  <joint name="right_shoulder_roll_joint" type="revolute">
    <parent link="right_shoulder_pitch_link"/>
    <child link="right_shoulder_roll_link"/>
    <origin xyz="0 -0.052 0" rpy="0.27925 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.2515" upper="1.5882" effort="21" velocity="53"/>
  </joint>
  <link name="right_shoulder_roll_link">
    <inertial>
      <origin xyz="-0.003415 -0.006955 -0.064598" rpy="0 0 0"/>
      <mass value="0.642"/>
      <inertia ixx="0.0006159" ixy="0" ixz="-5.6e-06" iyy="0.0006835" iyz="-2.1e-06" izz="0.000373"/>
    </inertial>
    <collision name="right_shoulder_roll">
      <origin xyz="-0.004 -0.006 -0.053" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="right_shoulder_yaw_joint" type="revolute">
    <parent link="right_shoulder_roll_link"/>
    <child link="right_shoulder_yaw_link"/>
    <origin xyz="-0.00354 -0.0062424 -0.1032" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="21" velocity="53"/>
  </joint>
  <link name="right_shoulder_yaw_link">
    <inertial>
      <origin xyz="0.000375 0.00444 -0.072374" rpy="0 0 0"/>
      <mass value="0.713"/>
      <inertia ixx="0.0009699" ixy="-7.1e-06" ixz="7.8e-06" iyy="0.0009691" iyz="4.49e-05" izz="0.0003826"/>
    </inertial>
    <collision name="right_shoulder_yaw">
      <origin xyz="-5e-05 0.0012 -0.0434" rpy="0 0 0"/>
      <geometry><capsule radius="0.033" length="0.0844"/></geometry>
    </collision>
  </link>
  <joint name="right_elbow_pitch_joint" type="revolute">
    <parent link="right_shoulder_yaw_link"/>
    <child link="right_elbow_pitch_link"/>
    <origin xyz="0 -0.00189 -0.0855" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2268" upper="3.4208" effort="21" velocity="53"/>
  </joint>
  <link name="right_elbow_pitch_link">
    <inertial>
      <origin xyz="0.064497 -0.002873 0" rpy="0 0 0"/>
      <mass value="0.601"/>
      <inertia ixx="0.0002845" ixy="-8.06e-05" ixz="9e-09" iyy="0.0004647" iyz="-5e-09" izz="0.0004712"/>
    </inertial>
    <collision name="right_elbow_pitch">
      <origin xyz="0.035 0 0" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.033" length="0.064"/></geometry>
    </collision>
  </link>
  <joint name="right_elbow_roll_joint" type="revolute">
    <parent link="right_elbow_pitch_link"/>
    <child link="right_elbow_roll_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0943" upper="2.0943" effort="21" velocity="53"/>
  </joint>
  <!-- right_elbow_roll_link + right_palm_link (fixed at +0.12 x), merged; right_tcp_link is a frame of it. -->
  <link name="right_elbow_roll_link">
    <inertial>
      <origin xyz="0.133813769 -0.001471207 0.000265832" rpy="0 0 0"/>
      <mass value="0.50826043"/>
      <inertia ixx="0.000285902235" ixy="2.2388763e-05" ixz="-1.3225765e-05" iyy="0.002397382621" iyz="-1.012262e-06" izz="0.00226631264"/>
    </inertial>
    <collision name="right_elbow_roll">
      <origin xyz="0.06055 0.0002 0" rpy="0 1.570796327 0"/>
      <geometry><capsule radius="0.03" length="0.0611"/></geometry>
    </collision>
    <collision name="right_palm">
      <origin xyz="0.1675 0.00025 0" rpy="0 0 0"/>
      <geometry><box size="0.095 0.0335 0.082"/></geometry>
    </collision>
  </link>

  <!-- left hand: thumb zero -> one -> two, fingers three -> four and five -> six -->
  <joint name="left_zero_joint" type="revolute">
    <parent link="left_elbow_roll_link"/>
    <child link="left_zero_link"/>
    <origin xyz="0.17 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.523598" upper="0.523598" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_zero_link">
    <inertial>
      <origin xyz="-0.02604664462 -0.0087751118 1.086048e-05" rpy="0 0 0"/>
      <mass value="0.05098927"/>
      <inertia ixx="6.7982186e-06" ixy="-9.8281498e-07" ixz="-4.06407e-09" iyy="5.01631802e-06" iyz="2.83345e-08" izz="8.68017156e-06"/>
    </inertial>
  </link>
  <joint name="left_one_joint" type="revolute">
    <parent link="left_zero_link"/>
    <child link="left_one_link"/>
    <origin xyz="-0.02652502957 -0.0188 -5e-05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1.2" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_one_link">
    <inertial>
      <origin xyz="-0.00181538145 -0.03270571529 -0.00018587117" rpy="0 0 0"/>
      <mass value="0.04776204"/>
      <inertia ixx="8.00634866e-06" ixy="-2.081135e-07" ixz="-4.687654e-08" iyy="3.66333777e-06" iyz="5.133915e-08" izz="7.85913677e-06"/>
    </inertial>
    <collision name="left_one">
      <origin xyz="-0.001 -0.032 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.03 0.02"/></geometry>
    </collision>
  </link>
  <joint name="left_two_joint" type="revolute">
    <parent link="left_one_link"/>
    <child link="left_two_link"/>
    <origin xyz="0 -0.0431 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.84" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_two_link">
    <inertial>
      <origin xyz="-0.00135257289 -0.02375910756 -0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="2.54698095e-06" ixy="-1.008631e-07" ixz="-3.2571e-09" iyy="9.4744556e-07" iyz="3.605469e-08" izz="2.04288618e-06"/>
    </inertial>
    <collision name="left_two">
      <origin xyz="0 -0.0196 -0.0001" rpy="0 0 0"/>
      <geometry><box size="0.014 0.0532 0.0238"/></geometry>
    </collision>
  </link>
  <joint name="left_three_joint" type="revolute">
    <parent link="left_elbow_roll_link"/>
    <child link="left_three_link"/>
    <origin xyz="0.205 0.004 0.02395" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.84" upper="0.3" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_three_link">
    <inertial>
      <origin xyz="0.03625612321 -0.00157250459 0.00026989918" rpy="0 0 0"/>
      <mass value="0.04884689"/>
      <inertia ixx="3.83218469e-06" ixy="3.239984e-08" ixz="1.923377e-08" iyy="8.90974599e-06" iyz="-4.4298e-08" izz="8.65612355e-06"/>
    </inertial>
    <collision name="left_three">
      <origin xyz="0.02455 -0.0018 0.00015" rpy="0 0 0"/>
      <geometry><box size="0.0631 0.0216 0.0243"/></geometry>
    </collision>
  </link>
  <joint name="left_four_joint" type="revolute">
    <parent link="left_three_link"/>
    <child link="left_four_link"/>
    <origin xyz="0.0471 -0.0036 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.84" upper="0" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_four_link">
    <inertial>
      <origin xyz="0.02375910756 0.00135257289 0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="9.4744556e-07" ixy="-1.008631e-07" ixz="3.605469e-08" iyy="2.54698095e-06" iyz="-3.2571e-09" izz="2.04288618e-06"/>
    </inertial>
    <collision name="left_four">
      <origin xyz="0.0196 0 0.0001" rpy="0 0 0"/>
      <geometry><box size="0.0532 0.014 0.0238"/></geometry>
    </collision>
  </link>
  <joint name="left_five_joint" type="revolute">
    <parent link="left_elbow_roll_link"/>
    <child link="left_five_link"/>
    <origin xyz="0.205 0.004 -0.02395" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.84" upper="0.3" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_five_link">
    <inertial>
      <origin xyz="0.03625612321 -0.00157250459 0.00026989918" rpy="0 0 0"/>
      <mass value="0.04884689"/>
      <inertia ixx="3.83218469e-06" ixy="3.239984e-08" ixz="1.923377e-08" iyy="8.90974599e-06" iyz="-4.4298e-08" izz="8.65612355e-06"/>
    </inertial>
    <collision name="left_five">
      <origin xyz="0.02455 -0.0018 0.00015" rpy="0 0 0"/>
      <geometry><box size="0.0631 0.0216 0.0243"/></geometry>
    </collision>
  </link>
  <joint name="left_six_joint" type="revolute">
    <parent link="left_five_link"/>
    <child link="left_six_link"/>
    <origin xyz="0.0471 -0.0036 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.84" upper="0" effort="0.7" velocity="23"/>
  </joint>
  <link name="left_six_link">
    <inertial>
      <origin xyz="0.02375910756 0.00135257289 0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="9.4744556e-07" ixy="-1.008631e-07" ixz="3.605469e-08" iyy="2.54698095e-06" iyz="-3.2571e-09" izz="2.04288618e-06"/>
    </inertial>
    <collision name="left_six">
      <origin xyz="0.0196 0 0.0001" rpy="0 0 0"/>
      <geometry><box size="0.0532 0.014 0.0238"/></geometry>
    </collision>
  </link>

  <!-- right hand: thumb zero -> one -> two, fingers three -> four and five -> six -->
  <joint name="right_zero_joint" type="revolute">
    <parent link="right_elbow_roll_link"/>
    <child link="right_zero_link"/>
    <origin xyz="0.17 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.523598" upper="0.523598" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_zero_link">
    <inertial>
      <origin xyz="-0.02604664462 0.0087751118 1.086048e-05" rpy="0 0 0"/>
      <mass value="0.05098927"/>
      <inertia ixx="6.7982186e-06" ixy="9.8281498e-07" ixz="-4.06407e-09" iyy="5.01631802e-06" iyz="-2.83345e-08" izz="8.68017156e-06"/>
    </inertial>
  </link>
  <joint name="right_one_joint" type="revolute">
    <parent link="right_zero_link"/>
    <child link="right_one_link"/>
    <origin xyz="-0.02652502957 0.0188 -5e-05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_one_link">
    <inertial>
      <origin xyz="-0.00181538145 0.03270571529 -0.00018587117" rpy="0 0 0"/>
      <mass value="0.04776204"/>
      <inertia ixx="8.00634866e-06" ixy="2.081135e-07" ixz="-4.687654e-08" iyy="3.66333777e-06" iyz="-5.133915e-08" izz="7.85913677e-06"/>
    </inertial>
    <collision name="right_one">
      <origin xyz="-0.001 0.032 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.03 0.02"/></geometry>
    </collision>
  </link>
  <joint name="right_two_joint" type="revolute">
    <parent link="right_one_link"/>
    <child link="right_two_link"/>
    <origin xyz="0 0.0431 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.84" upper="0" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_two_link">
    <inertial>
      <origin xyz="-0.00135257289 0.02375910756 -0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="2.54698095e-06" ixy="1.008631e-07" ixz="-3.2571e-09" iyy="9.4744556e-07" iyz="-3.605469e-08" izz="2.04288618e-06"/>
    </inertial>
    <collision name="right_two">
      <origin xyz="0 0.0196 -0.0001" rpy="0 0 0"/>
      <geometry><box size="0.014 0.0532 0.0238"/></geometry>
    </collision>
  </link>
  <joint name="right_three_joint" type="revolute">
    <parent link="right_elbow_roll_link"/>
    <child link="right_three_link"/>
    <origin xyz="0.205 -0.004 0.02395" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="1.84" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_three_link">
    <inertial>
      <origin xyz="0.03625612321 0.00157250459 0.00026989918" rpy="0 0 0"/>
      <mass value="0.04884689"/>
      <inertia ixx="3.83218469e-06" ixy="-3.239984e-08" ixz="1.923377e-08" iyy="8.90974599e-06" iyz="4.4298e-08" izz="8.65612355e-06"/>
    </inertial>
    <collision name="right_three">
      <origin xyz="0.02455 0.0018 0.00015" rpy="0 0 0"/>
      <geometry><box size="0.0631 0.0216 0.0243"/></geometry>
    </collision>
  </link>
  <joint name="right_four_joint" type="revolute">
    <parent link="right_three_link"/>
    <child link="right_four_link"/>
    <origin xyz="0.0471 0.0036 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.84" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_four_link">
    <inertial>
      <origin xyz="0.02375910756 -0.00135257289 0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="9.4744556e-07" ixy="1.008631e-07" ixz="3.605469e-08" iyy="2.54698095e-06" iyz="3.2571e-09" izz="2.04288618e-06"/>
    </inertial>
    <collision name="right_four">
      <origin xyz="0.0196 0 0.0001" rpy="0 0 0"/>
      <geometry><box size="0.0532 0.014 0.0238"/></geometry>
    </collision>
  </link>
  <joint name="right_five_joint" type="revolute">
    <parent link="right_elbow_roll_link"/>
    <child link="right_five_link"/>
    <origin xyz="0.205 -0.004 -0.02395" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="1.84" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_five_link">
    <inertial>
      <origin xyz="0.03625612321 0.00157250459 0.00026989918" rpy="0 0 0"/>
      <mass value="0.04884689"/>
      <inertia ixx="3.83218469e-06" ixy="-3.239984e-08" ixz="1.923377e-08" iyy="8.90974599e-06" iyz="4.4298e-08" izz="8.65612355e-06"/>
    </inertial>
    <collision name="right_five">
      <origin xyz="0.02455 0.0018 0.00015" rpy="0 0 0"/>
      <geometry><box size="0.0631 0.0216 0.0243"/></geometry>
    </collision>
  </link>
  <joint name="right_six_joint" type="revolute">
    <parent link="right_five_link"/>
    <child link="right_six_link"/>
    <origin xyz="0.0471 0.0036 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1.84" effort="0.7" velocity="23"/>
  </joint>
  <link name="right_six_link">
    <inertial>
      <origin xyz="0.02375910756 -0.00135257289 0.00011966865" rpy="0 0 0"/>
      <mass value="0.01385835"/>
      <inertia ixx="9.4744556e-07" ixy="1.008631e-07" ixz="3.605469e-08" iyy="2.54698095e-06" iyz="3.2571e-09" izz="2.04288618e-06"/>
    </inertial>
    <collision name="right_six">
      <origin xyz="0.0196 0 0.0001" rpy="0 0 0"/>
      <geometry><box size="0.0532 0.014 0.0238"/></geometry>
    </collision>
  </link>

</robot>
