<!-- Pointmass Block Pusher (gcil-jax).  Planar, no gravity: a point agent (sphere, radius
     0.1) on two slide joints tracked by stiff position servos, and a square block
     (half-size 0.3) on two slide joints with strong damping, so it only moves while
     pushed and stops soon after.  Written for gcil-jax from the geometry in REFERENCE.md. -->
<mujoco model="block_pusher">
  <option timestep="0.01" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <!-- rendering only (gcil-jax render): a top view and a light; no part in the physics -->
    <light name="top_light" directional="true" pos="0 0 6" dir="0 0 -1" diffuse="0.6 0.6 0.6"/>
    <camera name="gcil_view" pos="0 0 5.5" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="agent" pos="0 0 0">
      <joint name="agent_x" type="slide" axis="1 0 0"/>
      <joint name="agent_y" type="slide" axis="0 1 0"/>
      <geom name="agent" type="sphere" size="0.1" mass="1" friction="0.1 0.005 0.0001"/>
    </body>
    <body name="block" pos="0 0 0">
      <joint name="block_x" type="slide" axis="1 0 0" damping="20"/>
      <joint name="block_y" type="slide" axis="0 1 0" damping="20"/>
      <geom name="block" type="box" size="0.3 0.3 0.3" mass="1" friction="0.1 0.005 0.0001"/>
    </body>
  </worldbody>
  <actuator>
    <position name="servo_x" joint="agent_x" kp="400" kv="40" ctrllimited="false"/>
    <position name="servo_y" joint="agent_y" kp="400" kv="40" ctrllimited="false"/>
  </actuator>
</mujoco>
