<!-- A point obstacle: a thin post that robots can touch (a contact is a collision), and its
     repulsive region drawn as a flat, non-colliding disc (radius set by the builder). -->
<mujoco model="obstacle">
  <default>
    <default class="marker">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <body name="body" pos="0 0 0">
      <geom name="post" type="cylinder" size="0.1 0.5" pos="0 0 0.5" contype="2" conaffinity="2"
            rgba="0.25 0.25 0.25 1"/>
      <geom name="region" class="marker" type="cylinder" size="1 0.002" pos="0 0 0.003"
            rgba="0.9 0.3 0.2 0.15"/>
    </body>
  </worldbody>
</mujoco>
