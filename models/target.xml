<!-- The target marker: a flat ring-like disc and a thin pole; it never collides. -->
<mujoco model="target">
  <default>
    <default class="marker">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <body name="body" pos="0 0 0">
      <geom name="pad" class="marker" type="cylinder" size="0.35 0.004" pos="0 0 0.004"
            rgba="0.1 0.7 0.2 0.9"/>
      <geom name="pole" class="marker" type="cylinder" size="0.04 0.6" pos="0 0 0.6"
            rgba="0.1 0.6 0.2 1"/>
    </body>
  </worldbody>
</mujoco>
