<!-- One robot: a 1 kg point mass on two slide joints (x, y) driven by two motors [N].
     The body sits at the origin; its world position is (qpos_x, qpos_y), set by the keyframe.
     Friction (-c |v| v) is not modelled here: mjswarm applies it through mjcb_passive. -->
<mujoco model="robot">
  <worldbody>
    <body name="base" pos="0 0 0.2">
      <inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="shell" type="sphere" size="0.2" mass="0" contype="2" conaffinity="2"
            rgba="0.2 0.4 0.8 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="fx" joint="x" gear="1" ctrllimited="true" ctrlrange="-15 15"/>
    <motor name="fy" joint="y" gear="1" ctrllimited="true" ctrlrange="-15 15"/>
  </actuator>
</mujoco>
