"""Named plant scenarios and the paper's experiment (section 6) as complete configurations.

"ideal": the nominal Koala with every imperfection off; feedback linearization is exact.
"koala-lab": the Koala as a lab would meet it; every value is justified in docs/koala-lab.md.
"koala-speed": koala-lab's physics behind the real robot's command path: wheel-speed set-points
(4.5 mm/s units, -127..127) tracked by the firmware's 100 Hz speed PID driving the motors by PWM
(docs/koala-lab.md, "The speed path").
"koala-lab-slippery": koala-lab on a floor of little grip (mu = 0.35): the saturated start spins
the wheels unless the controller keeps its torques within the traction limit.
"""
from __future__ import annotations

import dataclasses
import math

from ismc.control import registry
from ismc.control.controller import Controller
from ismc.control.laws.ismc import ISMC
from ismc.control.laws.pid import PID
from ismc.control.traction_control import MODES, TractionControl
from ismc.errors import ParameterError, check_choice
from ismc.models.layers import Actuator, Friction, Link, Sensors, SpeedInterface, Traction
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams
from ismc.references.trajectories import FigureEight
from ismc.simulation.config import SimulationConfig

NOMINAL = RobotParams()  # the paper's Koala, the controller's model in every scenario
LAB_MU = 0.8          # rubber on a lab floor (docs/koala-lab.md)
SLIPPERY_MU = 0.35    # a floor of little grip
MIDDLE_SHARE = 0.475  # weight on each middle wheel (docs/koala-lab.md: the lowered middle axle)


def ideal() -> Plant:
    return Plant()


def koala_lab() -> Plant:
    """The Koala as a lab meets it. Each value's source or reason is in docs/koala-lab.md:
    effective wheel radius 41.9 mm (5850 pulses of 0.045 mm per turn) against the nominal 45 mm,
    an effective axle of 0.32 m (K-Team's odometry figure), yaw inertia +11 % over the box
    estimate, gearbox/rolling Coulomb friction of 0.030/0.035 N m (right/left) with light viscous
    friction, a 20 ms torque lag, 0.3 N m driver limit inside a DC-motor envelope (stall 0.6 N m,
    no-load 12 rad/s = 0.5 m/s at the rim), 5850-ppr encoders with odometry, and an 11 ms command
    latency (one `H` read and one `D` command at 38400 baud). The wheels roll without slipping
    here; `koala_lab_traction` is the same Koala with the traction layer."""
    return Plant(
        robot=RobotParams(mass=3.6, inertia=0.06, wheel_radius_right=0.0419, wheel_radius_left=0.0419,
                          axle_length=0.32),
        friction=Friction(coulomb_right=0.030, coulomb_left=0.035, viscous_right=0.002,
                          viscous_left=0.002),
        actuator=Actuator(lag=0.02, torque_limit=0.3, stall_torque=0.6, no_load_speed=12.0),
        sensors=Sensors(encoder_ppr=5850),
        link=Link(delay_samples=0, command_latency=0.011),
    )


def koala_lab_traction() -> Plant:
    """koala-lab with traction (docs/koala-lab.md, "Traction"): rubber on a lab floor (mu = 0.8)
    under three wheels per side geared together, the middle pair carrying 47.5 % of the weight
    each, wheel-train inertia 1e-3 kg m^2, 1 mm tread breakaway, the outer wheels' turning
    resistance. A scenario of its own, not koala-lab itself: the tread's time constant needs RK4
    substeps of ~1 ms (53 per sample instead of 5), which makes a run about 14 times slower, and
    koala-lab is what the campaigns and benchmarks are measured on."""
    return dataclasses.replace(koala_lab(), traction=Traction(
        mu=LAB_MU, middle_share=MIDDLE_SHARE, arm=0.10, wheel_inertia=1e-3, breakaway_deflection=1e-3,
        tread_damping=100.0, slip_speed=0.005))


def koala_speed() -> Plant:
    """koala-lab behind the Koala's own command path: the host sends wheel speeds in units of
    1 pulse / 10 ms (4.5 mm/s), rounded and clamped to -127..127; every 10 ms the firmware's PID
    (K-Team's default gains Kp 1000, Ki 800, Kd 100) compares them with the encoder increment of
    the last 10 ms and sets the motors' PWM duty (sum / 2**12, 8-bit PWM, clipped at +-255); the
    duty drives koala-lab's gearmotors in voltage (stall 0.6 N m, no-load 12 rad/s) through
    their 20 ms electrical lag and the driver's 0.3 N m current limit. The constants that no
    document gives (the 2**12 divisor, the 8-bit PWM) and their reasons: docs/koala-lab.md."""
    return dataclasses.replace(koala_lab(), speed_interface=SpeedInterface(
        enabled=True, loop="pid", unit=0.0045, max_units=127, loop_period=0.01,
        fw_kp=1000.0, fw_ki=800.0, fw_kd=100.0, pid_shift=12, pwm_max=255))




def koala_lab_slippery() -> Plant:
    """koala-lab-traction on a floor of little grip, mu = 0.35 (a polished or dusty floor under hard
    rubber): a side's grip in a turn, mu N_m R = 0.24 N m, is below the driver's 0.3 N m."""
    lab = koala_lab_traction()
    return dataclasses.replace(lab, traction=dataclasses.replace(lab.traction, mu=SLIPPERY_MU))


SCENARIOS = {"ideal": ideal, "koala-lab": koala_lab, "koala-lab-traction": koala_lab_traction,
             "koala-lab-slippery": koala_lab_slippery, "koala-speed": koala_speed}
TORQUE_LIMIT = {"ideal": math.inf, "koala-lab": 0.3, "koala-lab-traction": 0.3, "koala-lab-slippery": 0.3,
                "koala-speed": 0.3}
#: What the controller assumes of the floor (its nominal traction model): mu, and the share of
#: the weight a side can count on in a turn (the middle wheel's). 0: no traction limit.
TRACTION_MU = {"ideal": 0.0, "koala-lab": 0.8, "koala-lab-traction": 0.8, "koala-lab-slippery": 0.35,
               "koala-speed": 0.8}
TORQUE_LIMITS = ("driver", "traction")


LOOKAHEAD = 0.1  # L [m]
TS = 0.05        # the paper's sampling period [s]


def paper_ismc(ts: float = TS) -> ISMC:
    """The ISMC we run on the paper's experiment: c1 = 1 1/s, c2 = 1, M = 1 m/s^2 (over twice the
    ~0.45 m/s^2 that koala-lab's friction exerts at the output), and a boundary layer
    phi = 6 c2 M Ts = 0.3 m/s: inside it the sampled loop on s has the pole 1 - c2 M Ts / phi = 0.83,
    slow enough that the command latency and the torque lag do not turn it into the limit cycle
    that sign() makes at Ts = 0.05 s (docs/koala-lab.md shows the sweep)."""
    c2, gain = 1.0, 1.0
    return ISMC(pid=PID(), c1=1.0, c2=c2, gain=gain, switching="sat", boundary_layer=6 * c2 * gain * ts)


def paper_law(name: str, ts: float = TS):
    """The law `name` as we run it on the paper's experiment: the paper's PID, our ISMC
    (`paper_ismc`), the paper's literal sign() ISMC, or any other registered law's defaults."""
    if name == "ismc":
        return paper_ismc(ts)
    if name == "ismc-sign":
        return dataclasses.replace(paper_ismc(ts), switching="sign")
    return registry.default_law(name)


def paper_controller(name: str, scenario: str = "koala-lab", torque_limit: str = "traction",
                     traction_control: str = "auto", *, speed_lead=None) -> Controller:
    """The law `name` (see `paper_law`) on the nominal model, L = 0.1 m, the scenario's driver
    limit; with torque_limit = "traction" (default) also the traction limit of the scenario's
    floor (`TRACTION_MU`, the middle wheel's share), with "driver" the driver's limit alone.
    traction_control "auto" (default: on when the controller is told nothing of the floor,
    torque_limit "driver"), "on" or "off": the controller's own traction control
    (`ismc.control.traction_control`, docs/traction.md). speed_lead: on a speed
    scenario, the lead of `speed_path` (None: the firmware's)."""
    commands = registry.commands(name)
    check_choice("scenario", scenario, tuple(SCENARIOS))
    check_choice("torque_limit", torque_limit, TORQUE_LIMITS)
    check_choice("traction_control", traction_control, MODES)
    plant = SCENARIOS[scenario]()
    speed = plant.speed_interface.enabled
    if not speed and "torque" not in commands:
        raise ParameterError(f"law {name!r} sets velocity set-points and needs a plant with a speed interface "
                             f"(scenario koala-speed); scenario {scenario!r} takes torques")
    law = paper_law(name)
    mu = TRACTION_MU[scenario] if torque_limit == "traction" else 0.0
    ctrl = Controller(law=law, nominal=NOMINAL, lookahead=LOOKAHEAD, torque_limit=TORQUE_LIMIT[scenario],
                      command="speed" if speed else "torque", traction_mu=mu, driven_share=MIDDLE_SHARE,
                      traction_control=TractionControl(mode=traction_control))
    if speed:
        ctrl = speed_path(ctrl, plant, lead=speed_lead)
    elif speed_lead is not None:
        raise ParameterError(f"speed_lead is the lead of a speed robot's set-points; scenario {scenario!r} "
                             "takes torques (give a speed scenario: koala-speed)")
    return ctrl


def speed_path(ctrl: Controller, plant: Plant, *, lead=None) -> Controller:
    """`ctrl` made into the host side of a speed robot (docs/koala-lab.md, "The speed path"):
    set-points bounded by what the interface can express, integrated from the measured
    velocity (anchor 1) and led by the on-board loop's ramp lag.

    lead: the ramp lag [s] identified on the robot (`ismc.control.identify`: a number of
    seconds, an `Identification`, or the path of its file); None (default): computed from the
    firmware's gains and the motor constants (`SpeedInterface.ramp_lag`, 0.112 s on
    koala-speed) - the host set those gains itself (command A) and the motor's stall torque and
    no-load speed are data-sheet values - or 0 for an on-board loop of another kind."""
    si = plant.speed_interface
    if lead is not None:
        from ismc.control.identify import lead_seconds
        return dataclasses.replace(ctrl, command="speed", speed_limit=si.speed_limit, speed_lead=lead_seconds(lead),
                                   speed_anchor=1.0)
    lead = 0.0
    if si.loop == "pid":
        pulse_rate = 2 * math.pi * plant.robot.wheel_radius_right / plant.sensors.encoder_ppr / si.loop_period
        lead = si.ramp_lag(stall_torque=plant.actuator.stall_torque, no_load_speed=plant.actuator.no_load_speed,
                           wheel_radius=plant.robot.wheel_radius_right, pulse_rate=pulse_rate)
    return dataclasses.replace(ctrl, command="speed", speed_limit=si.speed_limit, speed_lead=lead,
                               speed_anchor=1.0)


def paper_experiment(name: str, scenario: str = "koala-lab", torque_limit: str = "traction",
                     traction_control: str = "auto", *, speed_lead=None, **changes) -> SimulationConfig:
    """Eq. (30) eight, q(0) = (0, 0, 0), Ts = 0.05 s, 80 s, on `scenario`, controller `name`
    (torque_limit, traction_control, speed_lead: see `paper_controller`). A tabulated reference
    (`ismc.references.tabulated`) without a t_end runs for its own length (its last sample)."""
    check_choice("scenario", scenario, tuple(SCENARIOS))
    if getattr(changes.get("reference"), "name", None) == "table" and "t_end" not in changes:
        changes["t_end"] = None
    ctrl = paper_controller(name, scenario, torque_limit, traction_control, speed_lead=speed_lead)
    cfg = SimulationConfig(plant=SCENARIOS[scenario](), controller=ctrl,
                           reference=FigureEight(), ts=TS, t_end=80.0, initial_pose=(0.0, 0.0, 0.0))
    return cfg.replace(**changes) if changes else cfg
