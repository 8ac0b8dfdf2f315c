<!-- written by planner.hands.demo.demo_hand_mjcf: do not edit -->
<mujoco model="demo_hand">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.012 0.045 0.05" pos="0 0 0.05"/>
      <body name="ff_base" pos="0 -0.03 0.1" quat="1 0 0 0">
        <joint name="ff_0" type="hinge" axis="1 0 0" range="-0.47 0.47" limited="true" actuatorfrcrange="-0.7 0.7"/>
        <geom type="capsule" size="0.01 0.008" pos="0 0 0.008"/>
        <body name="ff_proximal" pos="0 0 0.016" quat="1 0 0 0">
          <joint name="ff_1" type="hinge" axis="0 1 0" range="-0.2 1.6" limited="true" actuatorfrcrange="-0.7 0.7"/>
          <geom type="capsule" size="0.01 0.027" pos="0 0 0.027"/>
          <body name="ff_middle" pos="0 0 0.054" quat="1 0 0 0">
            <joint name="ff_2" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
            <geom type="capsule" size="0.01 0.02" pos="0 0 0.02"/>
            <body name="ff_distal" pos="0 0 0.04" quat="1 0 0 0">
              <joint name="ff_3" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
              <geom type="capsule" size="0.01 0.009" pos="0 0 0.009"/>
              <geom type="sphere" size="0.012" pos="0 0 0.03"/>
            </body>
          </body>
        </body>
      </body>
      <body name="mf_base" pos="0 0 0.1" quat="1 0 0 0">
        <joint name="mf_0" type="hinge" axis="1 0 0" range="-0.47 0.47" limited="true" actuatorfrcrange="-0.7 0.7"/>
        <geom type="capsule" size="0.01 0.008" pos="0 0 0.008"/>
        <body name="mf_proximal" pos="0 0 0.016" quat="1 0 0 0">
          <joint name="mf_1" type="hinge" axis="0 1 0" range="-0.2 1.6" limited="true" actuatorfrcrange="-0.7 0.7"/>
          <geom type="capsule" size="0.01 0.027" pos="0 0 0.027"/>
          <body name="mf_middle" pos="0 0 0.054" quat="1 0 0 0">
            <joint name="mf_2" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
            <geom type="capsule" size="0.01 0.02" pos="0 0 0.02"/>
            <body name="mf_distal" pos="0 0 0.04" quat="1 0 0 0">
              <joint name="mf_3" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
              <geom type="capsule" size="0.01 0.009" pos="0 0 0.009"/>
              <geom type="sphere" size="0.012" pos="0 0 0.03"/>
            </body>
          </body>
        </body>
      </body>
      <body name="rf_base" pos="0 0.03 0.1" quat="1 0 0 0">
        <joint name="rf_0" type="hinge" axis="1 0 0" range="-0.47 0.47" limited="true" actuatorfrcrange="-0.7 0.7"/>
        <geom type="capsule" size="0.01 0.008" pos="0 0 0.008"/>
        <body name="rf_proximal" pos="0 0 0.016" quat="1 0 0 0">
          <joint name="rf_1" type="hinge" axis="0 1 0" range="-0.2 1.6" limited="true" actuatorfrcrange="-0.7 0.7"/>
          <geom type="capsule" size="0.01 0.027" pos="0 0 0.027"/>
          <body name="rf_middle" pos="0 0 0.054" quat="1 0 0 0">
            <joint name="rf_2" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
            <geom type="capsule" size="0.01 0.02" pos="0 0 0.02"/>
            <body name="rf_distal" pos="0 0 0.04" quat="1 0 0 0">
              <joint name="rf_3" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
              <geom type="capsule" size="0.01 0.009" pos="0 0 0.009"/>
              <geom type="sphere" size="0.012" pos="0 0 0.03"/>
            </body>
          </body>
        </body>
      </body>
      <body name="th_base" pos="0.012 -0.035 0.03" quat="0.923879532511287 0.38268343236509 0 0">
        <joint name="th_0" type="hinge" axis="0 0 1" range="-0.5 1.8" limited="true" actuatorfrcrange="-0.7 0.7"/>
        <geom type="capsule" size="0.01 0.008" pos="0 0 0.008"/>
        <body name="th_proximal" pos="0 0 0.016" quat="1 0 0 0">
          <joint name="th_1" type="hinge" axis="0 1 0" range="-0.3 1.6" limited="true" actuatorfrcrange="-0.7 0.7"/>
          <geom type="capsule" size="0.01 0.025" pos="0 0 0.025"/>
          <body name="th_middle" pos="0 0 0.05" quat="1 0 0 0">
            <joint name="th_2" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
            <geom type="capsule" size="0.01 0.02" pos="0 0 0.02"/>
            <body name="th_distal" pos="0 0 0.04" quat="1 0 0 0">
              <joint name="th_3" type="hinge" axis="0 1 0" range="0 1.7" limited="true" actuatorfrcrange="-0.7 0.7"/>
              <geom type="capsule" size="0.01 0.009" pos="0 0 0.009"/>
              <geom type="sphere" size="0.012" pos="0 0 0.03"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
