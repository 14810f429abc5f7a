<?xml version="1.0"?>
<!-- Test arm (not shipped), written for this project: a 5-joint desktop arm shaped like the
     SO-101 (shoulder pan, shoulder lift, elbow flex, wrist flex, wrist roll; hobby servos of
     about 3 N m), with its joint frames turned by rounded angles the way the SO-100 and SO-101
     URDFs write them: rpy="1.5708 ..." and "3.14159" (7e-6 and 3e-6 short of pi/2 and pi).
     Exactly, the base parameters lose some combinations; rounded, they keep them in
     directions the torques barely see. -->
<robot name="so101_rounded">
  <link name="base"/>
  <link name="shoulder">
    <inertial><origin xyz="0 -0.03 0.02" rpy="0 0 0"/><mass value="0.25"/>
      <inertia ixx="4e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="4e-4"/></inertial>
  </link>
  <link name="upper_arm">
    <inertial><origin xyz="-0.058 0 0.01" rpy="0 0 0"/><mass value="0.15"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1.8e-4" iyz="0" izz="1.8e-4"/></inertial>
  </link>
  <link name="lower_arm">
    <inertial><origin xyz="-0.067 0 0.005" rpy="0 0 0"/><mass value="0.12"/>
      <inertia ixx="8e-6" ixy="0" ixz="0" iyy="1.9e-4" iyz="0" izz="1.9e-4"/></inertial>
  </link>
  <link name="wrist">
    <inertial><origin xyz="0 -0.02 0" rpy="0 0 0"/><mass value="0.08"/>
      <inertia ixx="2e-5" ixy="0" ixz="0" iyy="2e-5" iyz="0" izz="2e-5"/></inertial>
  </link>
  <link name="gripper">
    <inertial><origin xyz="0.01 0 -0.05" rpy="0 0 0"/><mass value="0.1"/>
      <inertia ixx="9e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-6"/></inertial>
  </link>
  <joint name="shoulder_pan" type="revolute">
    <parent link="base"/><child link="shoulder"/>
    <origin xyz="0 0 0.1" rpy="0 0 3.14159"/><axis xyz="0 0 1"/>
    <limit lower="-1.92" upper="1.92" effort="3" velocity="4"/>
    <dynamics damping="0.05" friction="0.05"/>
  </joint>
  <joint name="shoulder_lift" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 -0.03 0.05" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.745" upper="1.745" effort="3" velocity="4"/>
    <dynamics damping="0.05" friction="0.05"/>
  </joint>
  <joint name="elbow_flex" type="revolute">
    <parent link="upper_arm"/><child link="lower_arm"/>
    <origin xyz="-0.116 0 0" rpy="0 0 1.5708"/><axis xyz="0 0 1"/>
    <limit lower="-1.69" upper="1.69" effort="3" velocity="4"/>
    <dynamics damping="0.05" friction="0.05"/>
  </joint>
  <joint name="wrist_flex" type="revolute">
    <parent link="lower_arm"/><child link="wrist"/>
    <origin xyz="-0.135 0 0" rpy="0 0 -1.5708"/><axis xyz="0 0 1"/>
    <limit lower="-1.66" upper="1.66" effort="3" velocity="4"/>
    <dynamics damping="0.05" friction="0.05"/>
  </joint>
  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/><child link="gripper"/>
    <origin xyz="0 -0.06 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.74" upper="2.84" effort="3" velocity="4"/>
    <dynamics damping="0.05" friction="0.05"/>
  </joint>
</robot>
