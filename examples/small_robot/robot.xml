<!-- wmr-sim example robot: a TurtleBot3-Burger-like differential drive (see README.md for every value and its source). -->
<mujoco model="small_robot">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="small_robot">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom contype="2" conaffinity="1" group="3" density="0" priority="1"/>
        <default class="tyre">
          <geom type="cylinder" size="0.033 0.009" friction="0.8 0.005 0.0001" solref="-149600 -774"
                solimp="0.95 0.95 0.001 0.5 2" condim="3"/>
        </default>
        <default class="chassis">
          <geom type="box" friction="0.3 0.005 0.0001" solref="0.004 1" solimp="0.995 0.995 0.001 0.5 2" condim="3"/>
        </default>
        <default class="caster">
          <geom type="sphere" size="0.006" friction="0.5 0.005 0.0001" solref="0.004 1"
                solimp="0.995 0.995 0.001 0.5 2" condim="3"/>
        </default>
      </default>
      <default class="wheel_joint">
        <joint type="hinge" axis="0 0 1" armature="1.0e-4" damping="0" frictionloss="0" solreffriction="0.002 1"/>
      </default>
      <default class="caster_joint">
        <joint type="ball" damping="1e-6"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="frame" pos="0 0 0.033" childclass="small_robot">
      <freejoint name="root"/>
      <inertial pos="-0.032 0 0.027" mass="0.8215" diaginertia="2.2124e-3 2.1194e-3 2.0064e-3"/>
      <geom name="bottom_plate" class="chassis" size="0.069 0.069 0.0015" pos="-0.032 0 -0.020"/>
      <geom class="visual" type="box" size="0.069 0.069 0.0015" pos="-0.032 0 -0.020" rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.069 0.069 0.0015" pos="-0.032 0 0.020" rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.069 0.069 0.0015" pos="-0.032 0 0.060" rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.069 0.069 0.0015" pos="-0.032 0 0.100" rgba="0.2 0.2 0.22 1"/>
      <geom class="visual" type="box" size="0.044 0.017 0.009" pos="-0.045 0 -0.0095" rgba="0.1 0.3 0.6 1"/>
      <geom class="visual" type="box" size="0.05 0.05 0.002" pos="-0.032 0 0.024" rgba="0.1 0.5 0.2 1"/>
      <geom class="visual" type="box" size="0.043 0.028 0.002" pos="-0.032 0 0.064" rgba="0.1 0.5 0.2 1"/>
      <geom class="visual" type="cylinder" size="0.035 0.008" pos="-0.032 0 0.112" rgba="0.15 0.15 0.15 1"/>
      <geom class="visual" type="cylinder" size="0.030 0.010" pos="-0.032 0 0.130" rgba="0.1 0.1 0.1 1"/>
      <site name="frame_center" pos="0 0 -0.033" size="0.003"/>

      <body name="left_motor" pos="0 0.052 0" zaxis="0 1 0">
        <inertial pos="0 0 0" mass="0.0572" diaginertia="1.582e-5 9.382e-6 1.418e-5"/>
        <geom class="visual" type="box" size="0.01425 0.02325 0.017" rgba="0.25 0.25 0.3 1"/>
      </body>
      <body name="right_motor" pos="0 -0.052 0" zaxis="0 -1 0">
        <inertial pos="0 0 0" mass="0.0572" diaginertia="1.582e-5 9.382e-6 1.418e-5"/>
        <geom class="visual" type="box" size="0.01425 0.02325 0.017" rgba="0.25 0.25 0.3 1"/>
      </body>

      <body name="left_wheel" pos="0 0.080 0" zaxis="0 1 0">
        <joint name="left_wheel" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="0.0285" diaginertia="1.1176e-5 1.1192e-5 2.0713e-5"/>
        <geom name="left_tyre" class="tyre"/>
        <geom class="visual" type="cylinder" size="0.033 0.009" rgba="0.1 0.1 0.1 1"/>
        <geom class="visual" type="box" size="0.024 0.004 0.0095" rgba="0.8 0.8 0.8 1"/>
      </body>
      <body name="right_wheel" pos="0 -0.080 0" zaxis="0 1 0">
        <joint name="right_wheel" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="0.0285" diaginertia="1.1176e-5 1.1192e-5 2.0713e-5"/>
        <geom name="right_tyre" class="tyre"/>
        <geom class="visual" type="cylinder" size="0.033 0.009" rgba="0.1 0.1 0.1 1"/>
        <geom class="visual" type="box" size="0.024 0.004 0.0095" rgba="0.8 0.8 0.8 1"/>
      </body>

      <body name="caster_ball" pos="-0.081 0 -0.027">
        <joint name="caster_ball" class="caster_joint"/>
        <inertial pos="0 0 0" mass="0.0071" diaginertia="1.02e-7 1.02e-7 1.02e-7"/>
        <geom name="caster_ball" class="caster"/>
        <geom class="visual" type="sphere" size="0.006" rgba="0.8 0.8 0.85 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left_wheel_motor" joint="left_wheel" gear="1"/>
    <motor name="right_wheel_motor" joint="right_wheel" gear="1"/>
  </actuator>

  <sensor>
    <jointpos name="left_wheel_angle" joint="left_wheel"/>
    <jointpos name="right_wheel_angle" joint="right_wheel"/>
  </sensor>
</mujoco>
