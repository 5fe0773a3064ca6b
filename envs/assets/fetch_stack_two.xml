<!-- fetch_stack_two (gcil-jax).  Two cubes, the second stacked on the first at a goal.
     Geometry of the standard Fetch tasks (table top at z = 0.4, 5 cm cubes, gripper start
     (1.3419, 0.7491, 0.5347)); the arm is replaced by its end effector: a two-finger
     gripper on three slide joints tracked by stiff position servos (in the standard task
     a mocap weld drives the same end effector and the arm joints only follow it).
     Written for gcil-jax; runs unchanged on MJX and on C MuJoCo. -->
<mujoco model="fetch_stack_two">
  <option timestep="0.002" integrator="implicitfast"/>
  <worldbody>
    <geom name="table" type="box" size="0.25 0.35 0.2" pos="1.3 0.75 0.2"/>
    <body name="gripper" pos="1.3419 0.7491 0.5347" gravcomp="1">
      <joint name="grip_x" type="slide" axis="1 0 0" damping="1"/>
      <joint name="grip_y" type="slide" axis="0 1 0" damping="1"/>
      <joint name="grip_z" type="slide" axis="0 0 1" damping="1"/>
      <geom name="palm" type="box" size="0.02 0.065 0.01" pos="0 0 0.045" mass="1" contype="1" conaffinity="1"/>
      <body name="finger_l" gravcomp="1">
        <joint name="finger_l" type="slide" axis="0 1 0" range="0 0.05" damping="1"/>
        <geom name="finger_l" type="box" size="0.01 0.006 0.035" pos="0 0.006 0.005" mass="0.1" friction="1.5 0.01 0.001"/>
      </body>
      <body name="finger_r" gravcomp="1">
        <joint name="finger_r" type="slide" axis="0 -1 0" range="0 0.05" damping="1"/>
        <geom name="finger_r" type="box" size="0.01 0.006 0.035" pos="0 -0.006 0.005" mass="0.1" friction="1.5 0.01 0.001"/>
      </body>
    </body>
    <body name="object0" pos="1.25 0.75 0.425">
      <freejoint name="object0"/>
      <geom name="object0" type="box" size="0.025 0.025 0.025" mass="0.2" friction="1.5 0.01 0.001"/>
    </body>
    <body name="object1" pos="1.35 0.75 0.425">
      <freejoint name="object1"/>
      <geom name="object1" type="box" size="0.025 0.025 0.025" mass="0.2" friction="1.5 0.01 0.001"/>
    </body>
  </worldbody>
  <actuator>
    <position name="servo_x" joint="grip_x" kp="3000" kv="110" ctrllimited="false"/>
    <position name="servo_y" joint="grip_y" kp="3000" kv="110" ctrllimited="false"/>
    <position name="servo_z" joint="grip_z" kp="3000" kv="110" ctrllimited="false"/>
    <position name="servo_l" joint="finger_l" kp="400" kv="8" ctrllimited="false"/>
    <position name="servo_r" joint="finger_r" kp="400" kv="8" ctrllimited="false"/>
  </actuator>
</mujoco>
