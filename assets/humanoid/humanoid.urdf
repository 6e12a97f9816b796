<?xml version="1.0"?>
<!-- Fixed-base humanoid upper body modelled on the robot of Bhounsule & Yamane:
     1.8 m tall, body width 0.28 m (shoulder to shoulder), right hand 0.67 m
     (shoulder to hand tip). Joints are numbered as in the paper's Fig. 1:
     1-7 body (7 bends the torso fore-aft), 19-26 right arm (20 moves the
     shoulder front-back, 23 is the elbow). Frames: x forward, y left, z up;
     the root frame is on the floor under the pelvis. In the zero pose the arm
     hangs straight down. Flexion axes point so that positive angles move the
     arm forward and up. No meshes: the model is kinematic. -->
<robot name="ilc_humanoid">
  <link name="base_link"/>
  <link name="pelvis"/>
  <link name="hip_1"/>
  <link name="hip_2"/>
  <link name="abdomen"/>
  <link name="waist_1"/>
  <link name="waist_2"/>
  <link name="lower_torso"/>
  <link name="chest"/>
  <link name="r_clavicle"/>
  <link name="r_shoulder_1"/>
  <link name="r_shoulder_2"/>
  <link name="r_upper_arm"/>
  <link name="r_forearm_1"/>
  <link name="r_forearm"/>
  <link name="r_wrist"/>
  <link name="r_hand"/>
  <link name="head"/>
  <link name="r_hand_tip"/>
  <joint name="base_to_pelvis" type="fixed"><parent link="base_link"/><child link="pelvis"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <joint name="j01_hip_pitch" type="revolute"><parent link="pelvis"/><child link="hip_1"/><origin xyz="0 0 0.9" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.15" upper="0.25" effort="200" velocity="0.8"/></joint>
  <joint name="j02_hip_roll" type="revolute"><parent link="hip_1"/><child link="hip_2"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.1" upper="0.1" effort="200" velocity="0.8"/></joint>
  <joint name="j03_hip_yaw" type="revolute"><parent link="hip_2"/><child link="abdomen"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.3" upper="0.3" effort="200" velocity="0.8"/></joint>
  <joint name="j04_waist_pitch" type="revolute"><parent link="abdomen"/><child link="waist_1"/><origin xyz="0 0 0.15" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.2" upper="0.35" effort="200" velocity="1"/></joint>
  <joint name="j05_waist_roll" type="revolute"><parent link="waist_1"/><child link="waist_2"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.15" upper="0.15" effort="200" velocity="1"/></joint>
  <joint name="j06_waist_yaw" type="revolute"><parent link="waist_2"/><child link="lower_torso"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.5" upper="0.5" effort="200" velocity="1"/></joint>
  <joint name="j07_torso_pitch" type="revolute"><parent link="lower_torso"/><child link="chest"/><origin xyz="0 0 0.15" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.2" upper="0.5" effort="200" velocity="1"/></joint>
  <joint name="j19_r_clavicle" type="revolute"><parent link="chest"/><child link="r_clavicle"/><origin xyz="0 -0.06 0.22" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-0.2" upper="0.3" effort="200" velocity="1.5"/></joint>
  <joint name="j20_r_shoulder_flex" type="revolute"><parent link="r_clavicle"/><child link="r_shoulder_1"/><origin xyz="0 -0.08 0.03" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-0.8" upper="2.8" effort="200" velocity="2"/></joint>
  <joint name="j21_r_shoulder_abd" type="revolute"><parent link="r_shoulder_1"/><child link="r_shoulder_2"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/><limit lower="-0.3" upper="1.8" effort="200" velocity="2"/></joint>
  <joint name="j22_r_humeral_rot" type="revolute"><parent link="r_shoulder_2"/><child link="r_upper_arm"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1.2" upper="1.2" effort="200" velocity="2"/></joint>
  <joint name="j23_r_elbow" type="revolute"><parent link="r_upper_arm"/><child link="r_forearm_1"/><origin xyz="0 0 -0.3" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="0" upper="2.4" effort="200" velocity="2.5"/></joint>
  <joint name="j24_r_forearm_rot" type="revolute"><parent link="r_forearm_1"/><child link="r_forearm"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="200" velocity="2.5"/></joint>
  <joint name="j25_r_wrist_pitch" type="revolute"><parent link="r_forearm"/><child link="r_wrist"/><origin xyz="0 0 -0.28" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-1" upper="1" effort="200" velocity="3"/></joint>
  <joint name="j26_r_wrist_roll" type="revolute"><parent link="r_wrist"/><child link="r_hand"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="-1 0 0"/><limit lower="-0.6" upper="0.6" effort="200" velocity="3"/></joint>
  <joint name="neck" type="fixed"><parent link="chest"/><child link="head"/><origin xyz="0 0 0.38" rpy="0 0 0"/></joint>
  <!-- hand tip: 0.09 m hand beyond the wrist; 0.30 + 0.28 + 0.09 = 0.67 m -->
  <joint name="r_hand_tip_joint" type="fixed"><parent link="r_hand"/><child link="r_hand_tip"/><origin xyz="0 0 -0.09" rpy="0 0 0"/></joint>
</robot>
