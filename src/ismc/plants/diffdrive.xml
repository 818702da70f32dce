<!-- A small two-wheel differential-drive robot with a ball caster ahead and one behind, for
ismc.plants.mujoco_koala (`--plant mujoco-diffdrive`): the other common wheel arrangement beside
the Koala's six-wheel skid-steer, with the Koala's gearmotors, 5850-pulse encoders and command
interface (torque per driven wheel; the Python plant applies the driver limit, the DC-motor
envelope, the 20 ms torque lag and the latency, as for koala.xml).

Built so that traction matters: at the default floor, rubber on a hard floor, mu = 0.8, the two
driven wheels carry a third of the weight (1/6 each, measured by model_facts), so a driven wheel
can pass

    mu x share x m g x R = 0.8 x 1/6 x 3.6 kg x 9.81 m/s^2 x 0.045 m = 0.212 N m

to the floor, less than the driver's 0.3 N m: a controller that asks for the driver's limit
spins the wheels. Mass 3.6 kg, rolling radius 45.0 mm, track 0.25 m, casters 0.12 m ahead and
behind (docs/mujoco.md, "The second robot").

Frame: the chassis body's origin is the midpoint P of the driven axle, at wheel-centre height;
x forward, y to the left, z up. Right wheel at y = -0.125, left at y = +0.125. A positive angle
of a wheel hinge (axis +y) rolls the robot forward. Joint, body and tyre-geom names of the driven
wheels (wheel_r, wheel_l) and the motors (motor_r, motor_l) are the Koala's. -->
<mujoco model="diffdrive">
  <compiler angle="radian" autolimits="true"/>
  <!-- the Koala's solver settings (koala.xml and docs/mujoco.md give their reasons) -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10" noslip_iterations="10" gravity="0 0 -9.81"/>

  <default>
    <geom solref="0.01 1" solimp="0.9 0.95 0.001"/>
    <default class="wheel">
      <!-- the Koala's tyre: a thin ellipsoid (one contact point at the tread's centre), condim 3,
           priority 1 (the tyre's friction is used, not the floor's), 60 g. Geom radius 45.023 mm:
           the 45.0 mm rolling radius plus half the wheel's 0.045 mm contact sink under its 5.9 N (MuJoCo's
           contact point is halfway into the penetration; model_facts measures the rolling radius). -->
      <geom type="ellipsoid" size="0.045023 0.01 0.045023" condim="3" priority="1" mass="0.06"
            friction="0.8 0 0" rgba="0.1 0.1 0.1 1"/>
    </default>
    <default class="caster">
      <!-- a caster's vertical spring: 5000 N/m, 60 N s/m (the chassis' pitch on the two springs,
           2 k a^2 = 144 N m/rad, at about 11 Hz), preloaded by springref (-2.91 mm, tuned with model_facts:
           0.119 of driven share per mm) so that each caster carries a third of the weight at rest
           and the driven pair the other third (measured: 0.1667 per driven wheel; a ball sinks
           0.6 mm into the floor under its 11.8 N, a tyre 0.045 mm under 5.9 N) (a spring-loaded caster
           keeps the four-point stance statically determinate: the load split does not rest on the
           contacts' 0.1 mm of compliance, docs/mujoco.md). 5 mm of travel each way. -->
      <joint type="slide" axis="0 0 1" stiffness="5000" springref="-0.00291" damping="60" range="-0.005 0.005"/>
    </default>
    <default class="ball">
      <!-- a ball caster: a 15 mm steel-cored ball on a ball joint in its socket, rolling on the floor
           with the tyres' mu (it rolls, so its grip is not a drag). Its drag is the socket's:
           frictionloss 0.001 N m and damping 1e-5 N m s/rad per axis, a rolling resistance of about
           0.07 N per caster (0.6 % of its load), against the (0.030 + 0.035) N m / 0.045 m = 1.4 N
           the driven pair's gearbox friction costs at the rims. armature 2e-6 kg m^2 keeps the light ball's three dofs well conditioned
           at 1 ms. -->
      <joint type="ball" damping="1e-5" frictionloss="0.001" armature="2e-6"/>
      <geom type="sphere" size="0.015" condim="3" priority="1" mass="0.03" friction="0.8 0 0"
            rgba="0.6 0.6 0.6 1"/>
    </default>
  </default>

  <worldbody>
    <!-- floor: its friction is not used (the robot's geoms have priority). -->
    <geom name="floor" type="plane" size="20 20 0.1" friction="0.8 0.005 0.0001" rgba="0.8 0.8 0.8 1"/>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="chassis" pos="0 0 0.045">
      <freejoint name="root"/>
      <!-- 3.40 kg chassis + 2 x 0.06 kg wheels + 2 x (0.03 kg ball + 0.01 kg mount) = 3.6 kg, the
           Koala's mass (so the paper's torque-to-acceleration scale holds). A 30 cm disc with the
           motors and batteries near the axle: Izz 0.030 kg m^2 (a uniform disc would have 0.038);
           with the wheels and casters the whole robot has about 0.033 kg m^2 about P (model_facts).
           Centre of mass over the axle (the casters share the rest of the weight equally), 4 cm
           above it. -->
      <inertial pos="0 0 0.04" mass="3.40" diaginertia="0.022 0.022 0.030"/>
      <geom name="body" type="cylinder" size="0.15 0.04" pos="0 0 0.05" contype="0" conaffinity="0"
            mass="0" rgba="0.8 0.4 0.2 0.4"/>

      <!-- driven wheels, 0.25 m apart: the Koala's gearmotors (armature 8.7e-4 kg m^2, the rotor
           through its gearbox; frictionloss and damping are overwritten with the config's friction
           layer, as on the Koala), one 90 mm rubber wheel each. -->
      <body name="wheel_r" pos="0 -0.125 0">
        <joint name="wheel_r" type="hinge" axis="0 1 0" damping="0.002" frictionloss="0.030" armature="8.7e-4"/>
        <geom name="wheel_r" class="wheel"/>
      </body>
      <body name="wheel_l" pos="0 0.125 0">
        <joint name="wheel_l" type="hinge" axis="0 1 0" damping="0.002" frictionloss="0.035" armature="8.7e-4"/>
        <geom name="wheel_l" class="wheel"/>
      </body>

      <!-- ball casters 0.12 m ahead and behind P on the centre line, their balls' lowest points level
           with the tyres' (ball centre 0.015 m above the floor). Each rides on a 10 g mount on its
           spring (slide joint caster_*), the ball turning freely in the mount. -->
      <body name="caster_f" pos="0.12 0 -0.030">
        <joint name="caster_f" class="caster"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <body name="ball_f">
          <joint name="ball_f" class="ball"/>
          <geom name="ball_f" class="ball"/>
        </body>
      </body>
      <body name="caster_b" pos="-0.12 0 -0.030">
        <joint name="caster_b" class="caster"/>
        <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
        <body name="ball_b">
          <joint name="ball_b" class="ball"/>
          <geom name="ball_b" class="ball"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- torque motors on the driven joints, as koala.xml's (the Python plant writes ctrl) -->
    <motor name="motor_r" joint="wheel_r" gear="1" ctrlrange="-2.4 2.4"/>
    <motor name="motor_l" joint="wheel_l" gear="1" ctrlrange="-2.4 2.4"/>
  </actuator>
</mujoco>
