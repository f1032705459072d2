<!-- A wall or a box: a solid block that robots can touch (a contact is a collision), 1 m tall.
     The builder sets its half sizes (x, y), turns the body about z and places it; walls are
     named wall{k}/, boxes box{k}/. Robots sense it at its nearest point (docs/walls.md). -->
<mujoco model="box">
  <worldbody>
    <body name="body" pos="0 0 0">
      <geom name="block" type="box" size="0.5 0.1 0.5" pos="0 0 0.5" contype="2" conaffinity="2"
            rgba="0.25 0.25 0.25 1"/>
    </body>
  </worldbody>
</mujoco>
