<!-- The K-Team Koala as a MuJoCo model, for ismc.plants.mujoco_koala.

Frame: the chassis body's origin is the midpoint P of the driven (middle) axle, at wheel-centre
height; x forward, y to the left, z up. Right wheel at y = -0.16, left at y = +0.16. A positive
angle of a wheel hinge (axis +y) rolls the robot forward. Every value's reason is beside it and
in docs/mujoco.md; the Python plant enforces the driver limit, the DC-motor envelope and the
20 ms torque lag (they are not here). -->
<mujoco model="koala">
  <compiler angle="radian" autolimits="true"/>
  <!-- 1 ms: half of it moves the 80-s ISMC run by 0.1 mm (0.89 -> 0.90 cm, docs/mujoco.md); 2 ms is
       still stable but the 11 ms latency and the 20 ms lag are then resolved in only 5 and 10 steps.
       implicitfast: joint and suspension damping integrated implicitly, cheap for a 16-dof model.
       elliptic cone + impratio 10: the friction limit is the true circle mu N, and friction
       constraints are 10x harder than normal ones, so a rolling wheel creeps far less (MuJoCo's
       friction is soft: a traction force needs a small slip velocity). noslip_iterations 10: the
       noslip pass removes the rest of that creep; without it the ISMC's odometry is 1.0 cm off at
       80 s (ISMC 1.79 cm instead of 0.89), with 30 iterations nothing changes (docs/mujoco.md). -->
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="10" noslip_iterations="10" gravity="0 0 -9.81"/>

  <default>
    <!-- solref 0.01 s, damping ratio 1: 0.126 mm sink under a middle wheel's load; stiffer would
         need a shorter time step (MuJoCo wants timeconst >= 2 timestep). -->
    <geom solref="0.01 1" solimp="0.9 0.95 0.001"/>
    <default class="wheel">
      <!-- a thin ellipsoid (radius 41.9 mm in the wheel plane, 10 mm half-width): one contact point
           at the tread's centre. A cylinder touches in two points 20 mm apart that scrub against
           each other in a turn: the driven wheels then creep and odometry over-reads the heading by
           3 % in a gentle turn (measured, docs/mujoco.md); the ellipsoid's 0.3 %.
           Rolling radius 41.9 mm = 5850 pulses x 0.045 mm / 2 pi (K-Team): the effective radius,
           so encoder counts map to distance as on the robot. MuJoCo puts the contact point halfway
           into the penetration, so a wheel sunk by d rolls on R - d/2: the geom's radius is
           41.963 mm, 41.9 mm plus half the middle wheels' 0.126 mm sink under their load (model_facts
           measures the rolling radius, 41.900 mm; with a 41.9 mm geom the wheels rolled on 41.84 mm and
           odometry over-read every distance and every turn by 0.15 %, docs/mujoco.md).
           condim 3 (sliding only, no torsional or rolling friction): rolling resistance is inside
           the driven joints' frictionloss (koala-lab lumps it with the gearbox), so contact rolling
           friction would count it twice; a single-point contact has no patch to spin, and the
           spin resistance of a 20 mm tread (about 0.01 N m) is below the gearbox friction.
           priority 1: the wheel's friction is used, not the max with the floor's. -->
      <geom type="ellipsoid" size="0.041963 0.01 0.041963" condim="3" priority="1" mass="0.06"
            rgba="0.1 0.1 0.1 1"/>
      <!-- 60 g per wheel: rubber tyre plus hub of a 84 x 20 mm wheel. -->
    </default>
    <default class="suspension">
      <!-- an outer wheel's vertical travel: spring 5000 N/m about springref 0.13 mm (the preload that
           gives the outer wheels their 5 % of the weight), damper 60 N s/m: the chassis' pitch mode on
           the four springs (4 k a^2 = 200 N m/rad) at about 11 Hz, damping ratio about 0.4; 5 mm of
           travel each way. 1000 N/m (30 N s/m) gave the same odometry (0.11 cm at 80 s, ISMC 0.84 cm)
           with five times the pitch under acceleration. Even at 5000 N/m a 1.2 N m step on both
           wheels (four times the driver's limit) pitches the chassis 31 mrad and lifts the middle
           wheels for about 0.1 s, a wheelie on the rear springs. -->
      <joint type="slide" axis="0 0 1" stiffness="5000" springref="0.00013" damping="60" range="-0.005 0.005"/>
    </default>
  </default>

  <worldbody>
    <!-- floor: its friction is not used (wheels have priority). -->
    <geom name="floor" type="plane" size="20 20 0.1" friction="0.8 0.005 0.0001" rgba="0.8 0.8 0.8 1"/>
    <light pos="0 0 3" dir="0 0 -1"/>
    <body name="chassis" pos="0 0 0.0419">
      <freejoint name="root"/>
      <!-- 3.24 kg chassis + 6 x 0.06 kg wheels = 3.6 kg (the paper). Inertia: a box of
           30 x 30 x 20 cm would give Izz = 3.24 (0.3^2 + 0.3^2)/12 = 0.0486 kg m^2; we set 0.0395 so
           that, with the six wheels at their places (0.0105 kg m^2), the whole robot has
           Izz = 0.060 kg m^2 about P, koala-lab's value (motors and batteries toward the sides).
           Centre of mass 6 cm above the axle: batteries and electronics in the lower half. -->
      <inertial pos="0 0 0.06" mass="3.24" diaginertia="0.0351 0.0351 0.0482"/>
      <!-- the body is visual only: it never touches the floor (only wheels carry the robot). -->
      <geom name="body" type="box" size="0.15 0.15 0.1" pos="0 0 0.07" contype="0" conaffinity="0"
            mass="0" rgba="0.2 0.4 0.8 0.4"/>

      <!-- motor-driven middle pair, 0.32 m apart (koala-lab's effective axle, K-Team's odometry figure).
           damping 0.002 N m s/rad and frictionloss 0.030 / 0.035 N m: koala-lab's gearbox and
           rolling friction (docs/koala-lab.md); the Python plant overwrites both with the config's.
           armature 8.7e-4 kg m^2: the gearmotor's rotor reflected through its gearbox (a 20 mm DC
           motor's ~3e-7 kg m^2 x a ratio of ~55, which 0.4 m/s at ~5000 rpm implies), so that with
           the three wheels' own 3 x 4.2e-5 the side's train has koala-lab's traction.wheel_inertia,
           1e-3 kg m^2. Rubber, mu = 0.8, on all six wheels (the issue's figure). -->
      <body name="wheel_r" pos="0 -0.16 0">
        <joint name="wheel_r" type="hinge" axis="0 1 0" damping="0.002" frictionloss="0.030" armature="8.7e-4"/>
        <geom name="wheel_r" class="wheel" friction="0.8 0 0"/>
      </body>
      <body name="wheel_l" pos="0 0.16 0">
        <joint name="wheel_l" type="hinge" axis="0 1 0" damping="0.002" frictionloss="0.035" armature="8.7e-4"/>
        <geom name="wheel_l" class="wheel" friction="0.8 0 0"/>
      </body>

      <!-- outer wheels, 0.10 m ahead and behind (three 84 mm wheels in a 30 cm body), geared to their
           side's middle wheel (the equality constraints below: the Koala drives its three wheels per
           side together), rubber like the middle pair. Each rides on a vertical spring-damper (slide
           joint susp_*): 5000 N/m, 60 N s/m, preloaded so that the outer four carry 5 % of the weight
           between them (model_facts measures 0.4756 per middle wheel, koala-lab's middle_share 0.475). This is
           the lowered middle axle that lets a six-wheel skid-steer turn (docs/koala-lab.md), with the
           compliance of the outer tyres and hubs lumped into one damped spring. With rigid hubs raised
           by 0.1 mm instead (the previous model), the load split rested on the contacts' 0.1 mm sink:
           the chassis rocked on the middle axle, the outer wheels tapped the floor at ~60 Hz with up to
           20 N, unloading the middle wheel of that side to nothing, and the middle wheels slid in every
           sharp turn (0.5 deg of odometry heading error per lobe of the eight, docs/mujoco.md). The
           springs keep each outer load within 0.3-1.7 N over the eight. With all six wheels level and rigid they carry
           2/3 of the weight, their sideways scrub in a turn (4 mu N a = 1.9 N m) is more than the 0.3 N m
           drivers can overcome with margin, and the robot cannot follow the eight. No damping of their
           own on the hinges: the gear train's is in the middle joint's. -->
      <body name="wheel_fr" pos="0.10 -0.16 0">
        <joint name="susp_fr" class="suspension"/>
        <joint name="wheel_fr" type="hinge" axis="0 1 0"/>
        <geom class="wheel" friction="0.8 0 0"/>
      </body>
      <body name="wheel_fl" pos="0.10 0.16 0">
        <joint name="susp_fl" class="suspension"/>
        <joint name="wheel_fl" type="hinge" axis="0 1 0"/>
        <geom class="wheel" friction="0.8 0 0"/>
      </body>
      <body name="wheel_rr" pos="-0.10 -0.16 0">
        <joint name="susp_rr" class="suspension"/>
        <joint name="wheel_rr" type="hinge" axis="0 1 0"/>
        <geom class="wheel" friction="0.8 0 0"/>
      </body>
      <body name="wheel_rl" pos="-0.10 0.16 0">
        <joint name="susp_rl" class="suspension"/>
        <joint name="wheel_rl" type="hinge" axis="0 1 0"/>
        <geom class="wheel" friction="0.8 0 0"/>
      </body>
    </body>
  </worldbody>

  <!-- the gear train: each outer wheel turns exactly with its side's middle wheel (q1 = q2; solref
       2 ms: a stiff train, still twice the time step). -->
  <equality>
    <joint joint1="wheel_fr" joint2="wheel_r" solref="0.002 1"/>
    <joint joint1="wheel_rr" joint2="wheel_r" solref="0.002 1"/>
    <joint joint1="wheel_fl" joint2="wheel_l" solref="0.002 1"/>
    <joint joint1="wheel_rl" joint2="wheel_l" solref="0.002 1"/>
  </equality>

  <actuator>
    <!-- torque motors on the driven joints. The Python plant clips to the driver's 0.3 N m, lags by
         20 ms and clamps to the DC-motor envelope before writing ctrl; ctrlrange +-2.4 N m is only
         MuJoCo's backstop, above any stall torque a config gives (koala-lab 0.6, the tests 2.4). -->
    <motor name="motor_r" joint="wheel_r" gear="1" ctrlrange="-2.4 2.4"/>
    <motor name="motor_l" joint="wheel_l" gear="1" ctrlrange="-2.4 2.4"/>
  </actuator>
</mujoco>
