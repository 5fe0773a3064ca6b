<!-- Fetch Pick & Place: gymnasium-robotics' scene (envs/assets/fetch/pick_and_place.xml there),
     including their shared.xml and robot.xml, with their meshes, loaded from the installed package.
     Added here: the solver's warm start is off (so a step is a function of (qpos, qvel, control)
     alone) and sensors that read the gripper and the cube, which the task observes. -->
<mujoco>
  <compiler angle="radian" coordinate="local"/>
  <option timestep="0.002">
    <flag warmstart="disable"/>
  </option>
  <include file="shared.xml"/>
  <worldbody>
    <geom name="floor0" pos="0.8 0.75 0" size="0.85 0.7 1" type="plane" condim="3" material="floor_mat"/>
    <body name="floor0" pos="0.8 0.75 0">
      <site name="target0" pos="0 0 0.5" size="0.02 0.02 0.02" rgba="1 0 0 1" type="sphere"/>
    </body>
    <include file="robot.xml"/>
    <body pos="1.3 0.75 0.2" name="table0">
      <geom size="0.25 0.35 0.2" type="box" mass="2000" material="table_mat"/>
    </body>
    <body name="object0" pos="0.025 0.025 0.025">
      <joint name="object0:joint" type="free" damping="0.01"/>
      <geom size="0.025 0.025 0.025" type="box" condim="3" name="object0" material="block_mat" mass="2"/>
      <site name="object0" pos="0 0 0" size="0.02 0.02 0.02" rgba="1 0 0 1" type="sphere"/>
    </body>
    <!-- rendering only (gcil-jax render): the table from the robot's front right -->
    <camera name="gcil_view" pos="2.27 -0.33 1.23" xyaxes="0.743 0.669 0 -0.283 0.314 0.906" fovy="45"/>
    <light directional="true" ambient="0.2 0.2 0.2" diffuse="0.8 0.8 0.8" specular="0.3 0.3 0.3" castshadow="false" pos="0 0 4" dir="0 0 -1" name="light0"/>
  </worldbody>
  <actuator>
    <position ctrllimited="true" ctrlrange="0 0.2" joint="robot0:l_gripper_finger_joint" kp="30000" name="robot0:l_gripper_finger_joint" user="1"/>
    <position ctrllimited="true" ctrlrange="0 0.2" joint="robot0:r_gripper_finger_joint" kp="30000" name="robot0:r_gripper_finger_joint" user="1"/>
  </actuator>
  <sensor>
    <framepos name="grip" objtype="site" objname="robot0:grip"/>
    <framepos name="gripper_link_pos" objtype="xbody" objname="robot0:gripper_link"/>
    <framequat name="gripper_link_quat" objtype="xbody" objname="robot0:gripper_link"/>
    <framepos name="object0" objtype="site" objname="object0"/>
  </sensor>
</mujoco>
