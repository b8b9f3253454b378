<!-- The chapter's two-link arm (Table 1, Appendix 2) for MuJoCo: the same arm as
     two_link.urdf. It moves in the world x-z plane, the hinges point along -y (so
     q1 is measured from the horizontal x axis and positive angles turn x towards z),
     gravity is along -z. Uniform rods of length 2 lc: I = m (2 lc)^2 / 12 across.
     Joint damping D = 1 N m s/rad is MuJoCo's passive force. -->
<mujoco model="two_link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1" pos="0 0 0">
      <joint name="joint1" type="hinge" axis="0 -1 0" damping="1"/>
      <inertial pos="0.1 0 0" mass="5" diaginertia="1e-12 0.0166666666666666667 0.0166666666666666667"/>
      <body name="link2" pos="0.2 0 0">
        <joint name="joint2" type="hinge" axis="0 -1 0" damping="1"/>
        <inertial pos="0.1 0 0" mass="5" diaginertia="1e-12 0.0166666666666666667 0.0166666666666666667"/>
        <site name="tip" pos="0.2 0 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
