<!-- The arena: a floor in the x-y plane, light, cameras. Robots, obstacles and the target are
     attached to it by mjswarm.model.build_model. Lengths in metres. -->
<mujoco model="mjswarm">
  <compiler angle="degree"/>
  <option timestep="0.001" integrator="Euler"/>

  <visual>
    <global offwidth="1920" offheight="1088"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.4 0.4 0.4" specular="0 0 0"/>
  </visual>

  <default>
    <default class="marker">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.93 0.93 0.93" rgb2="0.86 0.86 0.86"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 60" dir="0 0 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="100 100 0.1" material="grid" contype="1" conaffinity="1"/>
    <camera name="top" pos="10 0 75" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" pos="10 -55 40" xyaxes="1 0 0 0 0.6 0.8" fovy="45"/>
  </worldbody>
</mujoco>
