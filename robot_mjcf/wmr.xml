<!--
  wmr-sim: two-wheeled differential-drive mobile robot of
  Huynh, Verlinden, Vande Wouwer (2017), "Comparative Application of Model
  Predictive Control Strategies to a Wheeled Mobile Robot", J. Intell. Robot. Syst.

  Eight bodies (paper section 3.1): frame, two motors, two driven wheels, two
  spring-loaded odometer wheels, a steel-ball caster. Masses and inertias are
  the paper's Table 1, given as explicit inertials. SI units, radians.
  Body frames are oriented so that each inertial can be typed exactly as in
  Table 1: Table 1's x axis of a wheel is its spin axis, z of a motor and of
  an odometer is its spin axis.

  Conventions: world x forward, y left, z up. The wheel hinge joints are named
  left_wheel / right_wheel (same names as their bodies: MuJoCo keeps separate
  namespaces per element type), the actuators left_wheel_motor /
  right_wheel_motor. Motor, friction and sensor constants live in
  wmr_sim/params.py, not here; see robot_mjcf/README.md for every value and
  its source.
-->
<mujoco model="wmr">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="wmr">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <!-- Robot collision geoms (contype 2) touch only the floor (conaffinity 2), never each other;
             priority 1 makes their solref, solimp and friction the contact's, not a mix with the floor's. -->
        <geom contype="2" conaffinity="1" group="3" density="0" priority="1"/>
        <default class="tyre">
          <!-- Table 2: vertical stiffness k = 1e5 N/m, mapped per unit of the nominal vertical
               load (10 N, m_n = 10/9.81 kg) to MuJoCo's direct solref format: solref[0] = -k/m_n.
               Damping: critical, solref[1] = -2 sqrt(k/m_n) (Table 2's "vertical damping 30",
               printed without a unit, read as 30 N s/m gives a damping ratio of 0.047, which
               leaves a sustained hop limit cycle and soft, creeping friction; see README).
               Coulomb coefficient: one value only, the dynamic 0.8 of Table 2 (see README).
               A sphere of the tyre's outer radius gives the single contact point of the torus. -->
          <geom type="sphere" size="0.05" friction="0.8 0.005 0.0001" solref="-98100 -626"
                solimp="0.95 0.95 0.001 0.5 2" condim="3"/>
        </default>
        <default class="odometer">
          <!-- ISC3004 odometer wheel, radius 18.8 mm (1440 pulses of 0.082 mm per rev). -->
          <geom type="sphere" size="0.0188" friction="1.0 0.005 0.0001" solref="0.004 1" solimp="0.995 0.995 0.001 0.5 2" condim="3"/>
        </default>
        <default class="caster">
          <geom type="sphere" size="0.01" friction="0.5 0.005 0.0001" solref="0.004 1" solimp="0.995 0.995 0.001 0.5 2" condim="3"/>
        </default>
      </default>
      <default class="wheel_joint">
        <!-- armature: EMG30 rotor (+ first gear stage) inertia reflected through the 30:1
             gearbox, derived from the identified tau of Eq. (5); see README, "Armature". -->
        <joint type="hinge" axis="1 0 0" armature="1.77e-3" damping="0" frictionloss="0" solreffriction="0.002 1"/>
      </default>
      <default class="odometer_slide">
        <!-- Spring bracket: stiffness 500 N/m, preload 2 N (springref = -F/k). -->
        <joint type="slide" axis="0 0 1" stiffness="500" springref="-0.004" damping="0.5"
               range="-0.012 0.012" limited="true"/>
      </default>
      <default class="odometer_hinge">
        <joint type="hinge" axis="0 0 1" damping="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- Frame: aluminium chassis with battery. Origin at the wheel axle, 0.05 m above ground. -->
    <body name="frame" pos="0 0 0.05" childclass="wmr">
      <freejoint name="root"/>
      <!-- Table 1, frame: 2.3 kg; Ixx 4.835e-3, Iyy 5.45e-3, Izz 9.226e-3 kg m^2.
           CoM 20 mm ahead of the axle (estimated) so the caster carries a small load. -->
      <inertial pos="0.02 0 0.01" mass="2.3" diaginertia="4.835e-3 5.45e-3 9.226e-3"/>
      <geom class="visual" type="box" size="0.13 0.085 0.004" pos="0.03 0 0.03" rgba="0.75 0.75 0.78 1"/>
      <geom class="visual" type="box" size="0.045 0.035 0.03" pos="0.03 0 0.0" rgba="0.15 0.15 0.15 1"/>
      <site name="frame_center" pos="0 0 -0.05" size="0.005"/>

      <!-- Motors (EMG30), rigidly fixed to the frame; body z = shaft axis. -->
      <body name="left_motor" pos="0 0.055 0" zaxis="0 1 0">
        <!-- Table 1, motor: 0.37 kg; Ixx 1.92e-4, Iyy 1.92e-4, Izz 4e-5 kg m^2. -->
        <inertial pos="0 0 0" mass="0.37" diaginertia="1.92e-4 1.92e-4 4e-5"/>
        <geom class="visual" type="cylinder" size="0.0185 0.04" rgba="0.6 0.5 0.2 1"/>
      </body>
      <body name="right_motor" pos="0 -0.055 0" zaxis="0 -1 0">
        <!-- Table 1, motor. -->
        <inertial pos="0 0 0" mass="0.37" diaginertia="1.92e-4 1.92e-4 4e-5"/>
        <geom class="visual" type="cylinder" size="0.0185 0.04" rgba="0.6 0.5 0.2 1"/>
      </body>

      <!-- Driven wheels; body x = spin axis = world +y. Track width 0.22 m (estimated). -->
      <body name="left_wheel" pos="0 0.11 0" xyaxes="0 1 0 -1 0 0">
        <joint name="left_wheel" class="wheel_joint"/>
        <!-- Table 1, wheel: 0.136 kg; Ixx 2.1e-4 (spin), Iyy 1.1e-4, Izz 1.1e-4 kg m^2. -->
        <inertial pos="0 0 0" mass="0.136" diaginertia="2.1e-4 1.1e-4 1.1e-4"/>
        <geom name="left_tyre" class="tyre"/>
        <geom class="visual" type="cylinder" size="0.05 0.0125" zaxis="1 0 0" rgba="0.1 0.1 0.1 1"/>
        <geom class="visual" type="box" size="0.013 0.035 0.004" rgba="0.8 0.2 0.2 1"/>
      </body>
      <body name="right_wheel" pos="0 -0.11 0" xyaxes="0 1 0 -1 0 0">
        <joint name="right_wheel" class="wheel_joint"/>
        <!-- Table 1, wheel. -->
        <inertial pos="0 0 0" mass="0.136" diaginertia="2.1e-4 1.1e-4 1.1e-4"/>
        <geom name="right_tyre" class="tyre"/>
        <geom class="visual" type="cylinder" size="0.05 0.0125" zaxis="1 0 0" rgba="0.1 0.1 0.1 1"/>
        <geom class="visual" type="box" size="0.013 0.035 0.004" rgba="0.8 0.2 0.2 1"/>
      </body>

      <!-- Odometer wheels (ISC3004) on spring brackets, in line with their driven wheel
           (same lateral position) 70 mm behind the axle; body z = spin axis = world +y.
           Slide q = 0 puts the wheel centre at its radius above the ground. -->
      <body name="left_odometer" pos="-0.07 0.11 -0.0312" zaxis="0 1 0">
        <joint name="left_odometer_slide" class="odometer_slide" axis="0 -1 0"/>
        <joint name="left_odometer" class="odometer_hinge"/>
        <!-- Table 1, odometer: 0.0042 kg; Ixx 3.66e-7, Iyy 3.66e-7, Izz 7.21e-7 (spin) kg m^2. -->
        <inertial pos="0 0 0" mass="0.0042" diaginertia="3.66e-7 3.66e-7 7.21e-7"/>
        <geom name="left_odometer_wheel" class="odometer"/>
        <geom class="visual" type="cylinder" size="0.0188 0.003" rgba="0.2 0.4 0.8 1"/>
      </body>
      <body name="right_odometer" pos="-0.07 -0.11 -0.0312" zaxis="0 1 0">
        <joint name="right_odometer_slide" class="odometer_slide" axis="0 -1 0"/>
        <joint name="right_odometer" class="odometer_hinge"/>
        <!-- Table 1, odometer. -->
        <inertial pos="0 0 0" mass="0.0042" diaginertia="3.66e-7 3.66e-7 7.21e-7"/>
        <geom name="right_odometer_wheel" class="odometer"/>
        <geom class="visual" type="cylinder" size="0.0188 0.003" rgba="0.2 0.4 0.8 1"/>
      </body>

      <!-- Steel-ball caster, free to rotate in its socket, 130 mm ahead of the axle. -->
      <body name="caster_ball" pos="0.13 0 -0.04">
        <joint name="caster_ball" type="ball" damping="1e-6"/>
        <!-- Table 1, steel ball: 0.00419 kg; I = 1.67e-7 kg m^2 about every axis. -->
        <inertial pos="0 0 0" mass="0.00419" diaginertia="1.67e-7 1.67e-7 1.67e-7"/>
        <geom name="caster_ball" class="caster"/>
        <geom class="visual" type="sphere" size="0.01" rgba="0.8 0.8 0.85 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Torque actuators on the wheel hinges. The torque (N m) is written each physics
         step by the Python DC-motor callback (wmr_sim/actuation.py, Eqs. 1-3). -->
    <motor name="left_wheel_motor" joint="left_wheel" gear="1"/>
    <motor name="right_wheel_motor" joint="right_wheel" gear="1"/>
  </actuator>

  <sensor>
    <jointpos name="left_odometer_angle" joint="left_odometer"/>
    <jointpos name="right_odometer_angle" joint="right_odometer"/>
    <jointpos name="left_wheel_angle" joint="left_wheel"/>
    <jointpos name="right_wheel_angle" joint="right_wheel"/>
  </sensor>
</mujoco>
