<!-- Pointmass Block Pusher, "authors" dynamics (gcil-jax).  Same geometry as
     block_pusher.xml; the agent, servo and block damping are fitted so that one control step
     (10 x 0.01 s) moves the agent and the block as far as one step of the authors' simulation
     does (their 0.1 s RK4 steps repeated until the agent stops, up to 400; block on a floor),
     measured in MuJoCo 4 with the same action sequences: the agent reaches its target
     (0.2 * action) in free space, and a full push moves the block about 0.05.
     Fit and table: envs/block_pusher.py docstring and README "MuJoCo tasks". -->
<mujoco model="block_pusher_authors">
  <option timestep="0.01" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <!-- rendering only (gcil-jax render): a top view and a light; no part in the physics -->
    <light name="top_light" directional="true" pos="0 0 6" dir="0 0 -1" diffuse="0.6 0.6 0.6"/>
    <camera name="gcil_view" pos="0 0 5.5" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="agent" pos="0 0 0">
      <joint name="agent_x" type="slide" axis="1 0 0"/>
      <joint name="agent_y" type="slide" axis="0 1 0"/>
      <geom name="agent" type="sphere" size="0.1" mass="0.3" friction="0.1 0.005 0.0001"/>
    </body>
    <body name="block" pos="0 0 0">
      <joint name="block_x" type="slide" axis="1 0 0" damping="400"/>
      <joint name="block_y" type="slide" axis="0 1 0" damping="400"/>
      <geom name="block" type="box" size="0.3 0.3 0.3" mass="1" friction="0.1 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator>
    <!-- critically damped at 70 rad/s for the 0.3 agent: kp = 0.3 * 70^2, kv = 2 * 0.3 * 70 -->
    <position name="servo_x" joint="agent_x" kp="1470" kv="42" ctrllimited="false"/>
    <position name="servo_y" joint="agent_y" kp="1470" kv="42" ctrllimited="false"/>
  </actuator>
</mujoco>
