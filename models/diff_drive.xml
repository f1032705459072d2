<!-- One wheeled robot (plant kind "diff_drive"): a chassis on a free joint, two driven wheels on
     hinge joints (torque motors [N m]) and two frictionless casters. Lengths in metres; the
     builder (mjswarm.sim.wheeled_model) sets every size, mass and limit from the scenario's
     [plant]. The chassis's centre of mass lies below the axle's midpoint (the body's origin),
     so the rolling robot's forward and turning motions decouple; the casters touch the floor
     (they stop it swinging in pitch) but, softer than the tyres, carry little of its weight. Positive wheel speeds roll it
     forward (+x of the body). Drag (-c |v| v) is applied by mjcb_passive, not modelled here. -->
<mujoco model="diff_drive">
  <default>
    <default class="marker">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
    <!-- a tyre is a thin ellipsoid: one contact point, so turning in place does not scrub (a
         cylinder touches at both rim edges, which slip against each other); a stiff contact
         (solref 6 ms) so that it sinks 0.05 mm, not 0.2, and rolls on its nominal radius -->
    <!-- floor contacts only (contype 1 meets the floor's conaffinity 1, nothing else);
         priority 1: these geoms' condim and friction win over the floor's -->
    <default class="rolling">
      <geom contype="1" conaffinity="0" priority="1" mass="0"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.05">
      <freejoint name="root"/>
      <inertial pos="0 0 -0.04" mass="0.9" diaginertia="0.0096 0.0096 0.018"/>
      <geom name="shell" type="cylinder" size="0.2 0.05" pos="0 0 0.01" mass="0" contype="2"
            conaffinity="2" rgba="0.2 0.4 0.8 1"/>
      <geom name="nose" class="marker" type="box" size="0.09 0.02 0.051" pos="0.1 0 0.01"
            rgba="1 1 1 1"/>
      <geom name="caster_front" class="rolling" type="sphere" size="0.025" pos="0.12 0 -0.025"
            condim="1" friction="0 0 0"/>
      <geom name="caster_back" class="rolling" type="sphere" size="0.025" pos="-0.12 0 -0.025"
            condim="1" friction="0 0 0"/>
      <body name="wheel_left" pos="0 0.15 0">
        <joint name="left" type="hinge" axis="0 1 0" damping="0" armature="0"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.29e-5 6.25e-5 3.29e-5"/>
        <geom name="tyre_left" class="rolling" type="ellipsoid" size="0.05 0.05 0.01" zaxis="0 1 0"
              condim="3" friction="1 0.005 0.0001" solref="0.006 1"
              rgba="0.15 0.15 0.15 1"/>
      </body>
      <body name="wheel_right" pos="0 -0.15 0">
        <joint name="right" type="hinge" axis="0 1 0" damping="0" armature="0"/>
        <inertial pos="0 0 0" mass="0.05" diaginertia="3.29e-5 6.25e-5 3.29e-5"/>
        <geom name="tyre_right" class="rolling" type="ellipsoid" size="0.05 0.05 0.01" zaxis="0 1 0"
              condim="3" friction="1 0.005 0.0001" solref="0.006 1"
              rgba="0.15 0.15 0.15 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor_left" joint="left" gear="1" ctrllimited="true" ctrlrange="-0.2 0.2"/>
    <motor name="motor_right" joint="right" gear="1" ctrllimited="true" ctrlrange="-0.2 0.2"/>
  </actuator>
</mujoco>
