"""The Koala as a MuJoCo model: a second, independent plant for the same closed-loop experiments.

Two robots are packaged (`ROBOTS`): the Koala (``koala.xml``, six wheels, skid-steer) and a small
two-wheel differential drive with a ball caster ahead and one behind (``diffdrive.xml``, built so
that its traction limit, 0.21 N m per driven wheel, is below the driver's 0.3 N m). Either runs on
a floor of a chosen tyre friction (``mu=``: every contact geom's sliding friction is set in the
loaded model, and `ModelFacts.mu` reports it); the controller is told of it only through
`prepare(..., torque_limit="traction")`.

The body, the six wheels and the contacts are MuJoCo's (``koala.xml`` beside this file; every
value's reason is in its comments and in docs/mujoco.md): traction comes from contact friction,
so the driven wheels can spin, the robot can skid, and the four outer wheels (geared to the
middle ones, on springs) scrub sideways in a turn, which the analytic plant
(`ismc.simulation.kernel.plant_rhs`) has only as its traction layer's lumped model. Around the
body the layers of the config's `Plant` are applied in Python, per MuJoCo step (h = 1 ms):

    driver clip  u = clip(command, +-actuator.torque_limit)                      [N m]
    torque lag   tau' = (u - tau) / actuator.lag, integrated exactly over each step
    envelope     tau_wheel = clamp(tau, DC-motor envelope at the joint's speed)  -> data.ctrl
    friction     friction.coulomb_* -> the driven joints' frictionloss [N m],
                 friction.viscous_* -> their damping [N m s/rad]

and the sampled-data loop is the analytic simulator's: the controller (`StepController`, the
same compiled law) runs every Ts on encoder odometry (the compiled sensors of
`ismc.simulation.openloop.OpenLoop`, 5850 pulses per turn of the *MuJoCo wheel joints*, so
odometry drifts exactly when a wheel slips), its torque command is held over the sample and
acts `link.command_latency` after the sampling
instant (rounded to whole MuJoCo steps). The result is a `SimulationResult` with the analytic
simulator's record layout, so metrics, figures and the report work unchanged; its config is the
one run, with `plant.robot` replaced by the MJCF's own mass, yaw inertia, rolling radius and axle
(`model_facts`), the values the odometry ("true" geometry) and the metrics use.

The plant's `traction` layer is the analytic plant's model of the contact; here the contact is
MuJoCo's own (the MJCF's), so that layer's values are not used (and a traction layer on another
floor than the MJCF's, a different mu such as koala-lab-slippery's, is refused rather than
ignored; build the model on that floor instead, ``mu=``). Not supported on this plant (a
one-line ParameterError says so): the speed interface, torque disturbances, sensor noise and
whole-sample measurement delay.
"""
from __future__ import annotations

import dataclasses
import math
import multiprocessing
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from ismc.control.controller import Controller
from ismc.control.linearization import output
from ismc.errors import ParameterError, check_choice, check_int_range, check_positive
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams
from ismc.plants import check_mu
from ismc.references.trajectories import evaluate_reference
from ismc.simulation import layout as L
from ismc.simulation.config import SimulationConfig
from ismc.simulation.metrics import N_METRICS, fold_record
from ismc.simulation.openloop import OpenLoop
from ismc.simulation.result import SimulationResult, metrics_dict
from ismc.simulation.step import StepController, record_info

GRAVITY = 9.81          # [m/s^2], the MJCF's
SETTLE_S = 0.3          # [s] the robot settles on its wheels before t = 0 (contacts reach rest)
DRIVEN = ("wheel_r", "wheel_l")  # joint names of the driven middle pair (right, left)


@dataclass(frozen=True)
class MujocoRobot:
    """A packaged MuJoCo robot: its MJCF (a file of ``ismc.plants``) and what differs between robots.

    name: the robot's key in `ROBOTS`; file: the MJCF; nominal: the controller's model of the
    robot (its data sheet: `prepare` gives it to the controller; the Koala's is the paper's);
    driven: the driven wheels' joint names (right, left), which are also their bodies' and tyre
    geoms' names; motors: the actuators on them (right, left); chassis: the body with the free
    joint (the first joint of the model). Every other hinge is a wheel that rolls with its side
    (reset gives it its rolling speed); casters (ball joints, slide joints) start at rest."""

    name: str
    file: str
    nominal: RobotParams
    driven: tuple = DRIVEN
    motors: tuple = ("motor_r", "motor_l")
    chassis: str = "chassis"

    def path(self) -> str:
        """Path of the packaged MJCF."""
        return str(resources.files("ismc.plants") / self.file)


#: The packaged robots. The differential drive's data sheet: 3.6 kg, 45 mm wheels, 0.25 m track, and
#: the yaw inertia its MJCF has (0.033 kg m^2, `model_facts`), the figures a builder would give.
ROBOTS = {
    "koala": MujocoRobot("koala", "koala.xml", RobotParams()),
    "diffdrive": MujocoRobot("diffdrive", "diffdrive.xml",
                             RobotParams(mass=3.6, inertia=0.033, wheel_radius_right=0.045,
                                         wheel_radius_left=0.045, axle_length=0.25)),
}


def robot_spec(robot) -> MujocoRobot:
    """`robot` as a `MujocoRobot`: a key of `ROBOTS` or a MujocoRobot itself."""
    if isinstance(robot, MujocoRobot):
        return robot
    return ROBOTS[check_choice("robot", robot, tuple(ROBOTS))]


def _load(mj, path: str | None, robot: MujocoRobot, mu: float | None):
    """The MjModel of `path` (default: the robot's packaged MJCF), on a floor of `mu` if given:
    every geom that can touch the floor (any collidable geom but the floor plane) gets sliding
    friction mu. They all have priority over the floor, so their friction is the contact's."""
    m = mj.MjModel.from_xml_path(path or robot.path())
    if mu is not None:
        mu = check_mu(mu)
        floor = m.geom("floor").id
        for g in range(m.ngeom):
            if g != floor and (m.geom_contype[g] or m.geom_conaffinity[g]):
                m.geom_friction[g, 0] = mu
    return m


def _mujoco():
    try:
        import mujoco
    except ImportError:  # pragma: no cover - the [mujoco] extra is part of `make test`
        raise ParameterError("the MuJoCo plant needs the mujoco package: pip install 'ismc[mujoco]'") from None
    return mujoco


def model_path(robot="koala") -> str:
    """Path of the packaged MJCF model of `robot` (default: koala.xml)."""
    return robot_spec(robot).path()


def traction_torque_limit(mu: float, mass: float, driven_share: float, wheel_radius: float, *,
                          gravity: float = GRAVITY) -> float:
    """Largest wheel torque a driven wheel can pass to the floor before it spins [N m].

        tau_max = mu * N * R,   N = driven_share * mass * g

    mu: sliding friction coefficient of tyre on floor [-]; mass: the robot's [kg]; driven_share:
    the fraction of the weight a driven wheel carries at rest [-] (1/6 for six equal wheels; the
    MJCF's is measured by `model_facts`); wheel_radius: rolling radius [m]. A bound, and a
    conservative one: part of the torque also goes to the gearbox friction and the wheel's own
    inertia, and pitch moves load onto the outer wheels, not off the middle pair."""
    for name, value in (("mu", mu), ("mass", mass), ("wheel_radius", wheel_radius), ("gravity", gravity)):
        check_positive(name, value)
    share = check_positive("driven_share", driven_share)
    if share > 0.5:
        raise ParameterError(f"driven_share must be in (0, 0.5] (one of two driven wheels), got {share:g}")
    return mu * share * mass * gravity * wheel_radius


@dataclass(frozen=True)
class ModelFacts:
    """What the MJCF amounts to, measured from it: total mass [kg], yaw inertia about P [kg m^2],
    driven wheel rolling radius under the robot's weight at rest [m] (the geom's radius minus half
    its contact penetration: the radius a wheel's encoder counts distance on), distance between
    the driven wheels [m], sliding friction
    of the driven tyres [-], share of the weight on one driven wheel at rest [-]
    (contact normal forces after settling), and the MuJoCo time step [s]."""

    mass: float             # [kg] total mass
    yaw_inertia: float      # [kg m^2] yaw inertia about P
    wheel_radius: float     # [m] driven wheel's rolling radius under the robot's weight at rest
    axle_length: float      # [m] distance between the driven wheels
    mu: float               # [-] sliding friction of the driven tyres
    driven_share: float     # [-] share of the weight on one driven wheel at rest
    timestep: float         # [s] the MuJoCo time step

    @property
    def traction_limit(self) -> float:
        """`traction_torque_limit` of the driven wheels [N m]."""
        return traction_torque_limit(self.mu, self.mass, self.driven_share, self.wheel_radius)

    def robot(self) -> RobotParams:
        """The MJCF's rigid-body values as `RobotParams` (the odometry's "true" geometry)."""
        return RobotParams(mass=self.mass, inertia=self.yaw_inertia, wheel_radius_right=self.wheel_radius,
                           wheel_radius_left=self.wheel_radius, axle_length=self.axle_length)


def model_facts(path: str | None = None, *, robot="koala", mu: float | None = None) -> ModelFacts:
    """Measure `ModelFacts` of the MJCF at `path` (default: the packaged MJCF of `robot`, "koala"
    or "diffdrive"), on a floor of tyre friction `mu` (default: the MJCF's own)."""
    spec = robot_spec(robot)
    return _model_facts(path, spec, None if mu is None else check_mu(mu))


@lru_cache(maxsize=16)
def _model_facts(path, spec: MujocoRobot, mu) -> ModelFacts:
    mj = _mujoco()
    m = _load(mj, path, spec, mu)
    d = mj.MjData(m)
    for _ in range(int(round(SETTLE_S / m.opt.timestep))):
        mj.mj_step(m, d)
    chassis = m.body(spec.chassis).id
    mass = float(m.body_subtreemass[chassis])
    full = np.zeros((m.nv, m.nv))
    mj.mj_fullM(m, d, full)
    yaw = float(full[5, 5])  # free joint's z rotation: about the body origin P, the whole robot
    driven = spec.driven
    geoms = [m.geom(name).id for name in driven]
    axle = float(abs(m.body(driven[0]).pos[1] - m.body(driven[1]).pos[1]))
    mu = float(m.geom_friction[geoms[0], 0])
    normal, rolling = 0.0, []
    force = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if c.geom1 in geoms or c.geom2 in geoms:
            mj.mj_contactForce(m, d, i, force)
            normal += force[0]
            # MuJoCo's contact point is halfway into the penetration (dist < 0): that point of the
            # wheel is the one at rest on the floor, so the wheel rolls on its radius minus dist / 2
            rolling.append(float(m.geom_size[c.geom2 if c.geom2 in geoms else c.geom1, 0]) + 0.5 * float(c.dist))
    if len(rolling) != 2:
        raise ParameterError(f"the MJCF's driven wheels must touch the floor in one point each after settling, "
                             f"found {len(rolling)} contacts")
    share = normal / 2.0 / (mass * -m.opt.gravity[2])
    return ModelFacts(mass=mass, yaw_inertia=yaw, wheel_radius=float(np.mean(rolling)), axle_length=axle, mu=mu,
                      driven_share=float(share), timestep=float(m.opt.timestep))


def traction_aware(controller: Controller, facts: ModelFacts | None = None) -> Controller:
    """`controller` with the MJCF's traction model: traction_mu = the tyres' mu, driven_share =
    a driven wheel's measured share of the weight (on the Koala the middle wheel's: what a side
    can count on in a turn, when its outer wheels slide sideways). The command stage then keeps
    each wheel's torque within mu share m g R of the controller's nominal model, both wheels
    scaled alike."""
    facts = facts or model_facts()
    return dataclasses.replace(controller, traction_mu=facts.mu, driven_share=facts.driven_share)


def prepare(config: SimulationConfig, torque_limit: str = "traction", *,
            facts: ModelFacts | None = None, robot="koala", mu: float | None = None) -> SimulationConfig:
    """`config` as ``--plant mujoco`` / ``mujoco-diffdrive`` runs it (`ismc simulate`, `ismc
    reproduce`): the controller's nominal model is the robot's data sheet (`MujocoRobot.nominal`;
    the Koala's is the paper's, which the config already has); with torque_limit "traction" the
    controller's traction model is the MJCF's on the floor `mu` (`traction_aware`), with "driver"
    the controller is told nothing of the floor (its traction_mu is set to 0: the driver's limit
    alone, whatever the config had)."""
    check_choice("torque_limit", torque_limit, ("traction", "driver"))
    spec = robot_spec(robot)
    ctrl = config.controller
    if spec.name != "koala" and ctrl.nominal != spec.nominal:  # the Koala's: the config's (the paper's)
        ctrl = dataclasses.replace(ctrl, nominal=spec.nominal)
    if torque_limit == "driver":
        ctrl = dataclasses.replace(ctrl, traction_mu=0.0) if ctrl.traction_mu else ctrl
    else:
        ctrl = traction_aware(ctrl, facts or model_facts(robot=spec, mu=mu))
    return config if ctrl is config.controller else config.replace(controller=ctrl)


# --------------------------------------------------------------------------- the physics

def _envelope(tau: float, phidot: float, stall: float, no_load: float) -> float:
    """Clamp tau [N m] to the DC-motor envelope at wheel speed phidot [rad/s] (as the kernel's)."""
    if stall == math.inf:
        return tau
    ratio = phidot / no_load
    return min(max(tau, -stall * (1.0 + ratio)), stall * (1.0 - ratio))


def _clip(x: float, limit: float) -> float:
    return min(max(x, -limit), limit)


def _check_plant(plant: Plant) -> None:
    s = plant.sensors
    if plant.speed_interface.enabled:
        raise ParameterError("speed_interface.enabled is not supported on the MuJoCo plant; use torque commands")
    if plant.disturbance.kind != "none":
        raise ParameterError(f"disturbance.kind = {plant.disturbance.kind!r} is not supported on the MuJoCo plant; use 'none'")
    if s.position_noise or s.heading_noise or s.speed_noise or s.yaw_rate_noise:
        raise ParameterError("sensor noise is not supported on the MuJoCo plant; set the *_noise fields to 0")
    if plant.link.delay_samples:
        raise ParameterError(f"delay_samples = {plant.link.delay_samples} is not supported on the MuJoCo plant; use 0")


class KoalaSim:
    """One MuJoCo robot with the Python actuator layers: the physics between two samples.

    plant: its friction, actuator and command latency are used (the body is the MJCF's).
    robot: "koala" (default) or "diffdrive" (`ROBOTS`), or a `MujocoRobot`; path: another MJCF
    with that robot's names; mu: the floor's tyre friction (default: the MJCF's; `ismc.plants.MU_RANGE`).
    State read by `state()`: (N_STATE,) = x, y [m], theta [rad, unwrapped], v [m/s] (forward
    speed of P), omega [rad/s], phi_r, phi_l [rad] (driven joint angles since t = 0), tau_r,
    tau_l [N m] (the lagged motor torques, before the envelope, as the analytic plant's),
    phidot_r, phidot_l [rad/s] (the driven joints' spin); tread_r, tread_l are 0 (MuJoCo's
    contact has no tread state)."""

    def __init__(self, plant: Plant, *, path: str | None = None, robot="koala", mu: float | None = None):
        mj = _mujoco()
        _check_plant(plant)
        spec = robot_spec(robot)
        self._mj = mj
        self.robot = spec
        self.model = m = _load(mj, path, spec, mu)
        self.data = mj.MjData(m)
        self.h = float(m.opt.timestep)
        f, a = plant.friction, plant.actuator
        driven = spec.driven
        self._jr = [m.joint(n).qposadr[0] for n in driven]
        self._dr = [m.joint(n).dofadr[0] for n in driven]
        self._act = [m.actuator(n).id for n in spec.motors]
        for dof, coul, visc in zip(self._dr, (f.coulomb_right, f.coulomb_left), (f.viscous_right, f.viscous_left)):
            m.dof_frictionloss[dof] = coul  # the config's friction, not the XML's defaults
            m.dof_damping[dof] = visc
        self._wheel_dofs = [m.joint(j).dofadr[0] for j in range(m.njnt) if m.jnt_type[j] == mj.mjtJoint.mjJNT_HINGE]
        self._tlim, self._stall, self._w0 = a.torque_limit, a.stall_torque, a.no_load_speed
        # exact discretization of the first-order lag for an input held over one step
        self._alpha = 1.0 if a.lag == 0.0 else -math.expm1(-self.h / a.lag)
        self.latency_steps = int(round(plant.link.command_latency / self.h))
        self.tau = [0.0, 0.0]
        self._phi0 = [0.0, 0.0]
        self._theta = 0.0
        self._geom_radius = float(m.geom_size[m.geom(driven[0]).id, 0])
        self.facts = model_facts(path, robot=spec, mu=mu)
        self._radius = self.facts.wheel_radius  # rolling radius, for the initial wheel speeds
        self._half_axle = 0.5 * abs(m.body(driven[0]).pos[1] - m.body(driven[1]).pos[1])
        self._chassis = m.body(spec.chassis).id

    def reset(self, pose, velocity=(0.0, 0.0)) -> None:
        """Place the robot at pose (x, y, theta), let it settle on its wheels (SETTLE_S, no torque),
        then give it velocity (v, omega) with the wheels rolling, and zero the wheel angles."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        x, y, th = (float(q) for q in pose)
        d.qpos[0:3] = (x, y, self._geom_radius)
        d.qpos[3:7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
        d.ctrl[:] = 0.0
        for _ in range(int(round(SETTLE_S / self.h))):
            mj.mj_step(m, d)
        v, w = (float(q) for q in velocity)
        d.qvel[:] = 0.0
        d.qvel[0:2] = (v * math.cos(th), v * math.sin(th))
        d.qvel[5] = w  # local z = world z on a level floor
        for dof in self._wheel_dofs:  # every wheel rolls with its side's rim speed
            side = 1.0 if m.body_pos[m.dof_bodyid[dof], 1] > 0 else -1.0
            d.qvel[dof] = (v + side * self._half_axle * w) / self._radius
        mj.mj_forward(m, d)
        self._phi0 = [float(d.qpos[j]) for j in self._jr]
        self._theta = th
        self.tau = [0.0, 0.0]

    def time(self) -> float:
        """The simulation's time [s]."""
        return float(self.data.time)

    def _yaw(self) -> float:
        qw, qx, qy, qz = self.data.qpos[3:7]
        raw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        # unwrap against the last reading: the analytic plant's theta is continuous
        self._theta += (raw - self._theta + math.pi) % (2.0 * math.pi) - math.pi
        return self._theta

    def state(self) -> np.ndarray:
        """(N_STATE,) plant state in the analytic plant's order (see the class docstring)."""
        d = self.data
        x = np.zeros(L.N_STATE)
        th = self._yaw()
        x[L.X_X], x[L.X_Y], x[L.X_TH] = d.qpos[0], d.qpos[1], th
        x[L.X_V] = d.qvel[0] * math.cos(th) + d.qvel[1] * math.sin(th)
        x[L.X_W] = d.xmat[self._chassis].reshape(3, 3)[2] @ d.qvel[3:6]
        x[L.X_PHI_R] = d.qpos[self._jr[0]] - self._phi0[0]
        x[L.X_PHI_L] = d.qpos[self._jr[1]] - self._phi0[1]
        x[L.X_TAU_R], x[L.X_TAU_L] = self.tau
        x[L.X_SPIN_R], x[L.X_SPIN_L] = d.qvel[self._dr[0]], d.qvel[self._dr[1]]
        return x

    def rim_speeds(self) -> tuple[float, float]:
        """Driven wheels' rim speeds R phi' (right, left) [m/s]."""
        return (self.data.qvel[self._dr[0]] * self._radius, self.data.qvel[self._dr[1]] * self._radius)

    def contact_speeds(self) -> tuple[float, float]:
        """Forward speed of the chassis at the driven wheels' floor points, below their axles
        (right, left) [m/s]: what each rim speed must match for the wheel to roll. It is P's
        v +- (D/2) omega plus what the chassis' pitch and roll add at the floor, which the springs
        of the outer wheels let it do under acceleration."""
        d = self.data
        rot = d.xmat[self._chassis].reshape(3, 3)
        w = rot @ d.qvel[3:6]  # the free joint's angular velocity is in the body frame
        out = []
        for y in (-self._half_axle, self._half_axle):
            arm = rot @ np.array([0.0, y, -self._geom_radius])
            out.append(float((d.qvel[0:3] + np.cross(w, arm)) @ rot[:, 0]))
        return out[0], out[1]

    def advance(self, old, new, n_steps: int, *, latency_steps: int | None = None) -> None:
        """n_steps MuJoCo steps with the command `old` (right, left) [N m] for the first
        latency_steps (default: the plant's latency) and `new` after: zero-order hold with latency."""
        mj, m, d = self._mj, self.model, self.data
        lat = self.latency_steps if latency_steps is None else latency_steps
        tlim, stall, w0, alpha = self._tlim, self._stall, self._w0, self._alpha
        old = (_clip(old[0], tlim), _clip(old[1], tlim))
        new = (_clip(new[0], tlim), _clip(new[1], tlim))
        tr, tl = self.tau
        dr, dl = self._dr
        ar, al = self._act
        ctrl, qvel = d.ctrl, d.qvel
        for i in range(n_steps):
            ur, ul = old if i < lat else new
            tr += alpha * (ur - tr)
            tl += alpha * (ul - tl)
            ctrl[ar] = _envelope(tr, qvel[dr], stall, w0)
            ctrl[al] = _envelope(tl, qvel[dl], stall, w0)
            mj.mj_step(m, d)
        self.tau = [tr, tl]


# --------------------------------------------------------------------------- the loop

def _steps_per_sample(ts: float, h: float) -> int:
    n = round(ts / h)
    if n < 1 or abs(n * h - ts) > 1e-9 * ts:
        raise ParameterError(f"ts = {ts:g} must be a whole number of MuJoCo steps of {h:g} s")
    return int(n)


def mujoco_config(config: SimulationConfig, facts: ModelFacts | None = None) -> SimulationConfig:
    """config with plant.robot set to the MJCF's values (what the MuJoCo run really is)."""
    facts = facts or model_facts()
    return config.replace(plant=dataclasses.replace(config.plant, robot=facts.robot()))


def check_mujoco_run(config: SimulationConfig, *, path: str | None = None, robot="koala", mu: float | None = None):
    """Every refusal `simulate_mujoco` makes before its run (``ismc simulate --plant mujoco
    --check``): the memory of the record, the robot, the MJCF and its floor against the plant's
    traction model. Returns (robot spec, the MJCF's facts, the config on the MJCF's robot)."""
    if not isinstance(config, SimulationConfig):
        raise ParameterError(f"config must be a SimulationConfig, got {type(config).__name__}")
    from ismc.resources import check_memory
    check_memory(f"a MuJoCo record of {config.n_samples} samples", (config.n_samples + 1) * L.N_REC * 8,
                 "use a shorter t_end")
    spec = robot_spec(robot)
    facts = model_facts(path, robot=spec, mu=mu)
    tr = config.plant.traction
    if tr.enabled and abs(tr.mu - facts.mu) > 1e-9:
        raise ParameterError(f"plant.traction.mu = {tr.mu:g} is not the MJCF's tyre friction ({facts.mu:g}): the "
                             f"MuJoCo plant's contact is its own; build it on that floor (mu=..., --mu)")
    return spec, facts, mujoco_config(config, facts)


def simulate_mujoco(config: SimulationConfig, *, path: str | None = None, robot="koala",
                    mu: float | None = None) -> SimulationResult:
    """Run `config` (controller, reference, ts, t_end, initial pose and velocity, plant layers)
    on the MuJoCo `robot` ("koala" or "diffdrive", `ROBOTS`; or the MJCF at `path` with the
    robot's names), on a floor of tyre friction `mu` (default: the MJCF's). The controller is run
    as given (`prepare` makes it the robot's, and tells it the floor or not). Returns a
    `SimulationResult` with the analytic simulator's record layout (N_REC columns, rows k = 0..N
    at t_k = k ts) and kernel_metrics from the same fold."""
    spec, facts, cfg = check_mujoco_run(config, path=path, robot=robot, mu=mu)
    sim = KoalaSim(cfg.plant, path=path, robot=spec, mu=mu)
    ts, n = cfg.ts, cfg.n_samples
    steps = _steps_per_sample(ts, sim.h)
    sensors = OpenLoop(cfg.plant, cfg.controller.nominal)  # the simulator's compiled encoders and odometry
    stepper = StepController(cfg.controller, cfg.reference, ts=ts)
    kind, rp, lk = cfg.reference.kind, cfg.reference.vector(), cfg.controller.lookahead
    x0 = cfg.initial_state()
    sim.reset(x0[:3], x0[3:])
    rec = np.full((n + 1, L.N_REC), np.nan)
    odo = sensors.odometry_init(sim.state())
    status, done, old = L.STATUS_OK, 0, None
    for k in range(n + 1):
        t = k * ts
        x = sim.state()
        meas, odo = sensors.measure(x, ts, odo, k == 0)
        if k == 0:
            cstate = stepper.init(t, meas)
        cmd, cstate, info = stepper.update(t, meas, cstate)
        old = cmd if old is None else old  # before the first command there is none older to hold
        y1, y2 = output(x[L.X_X], x[L.X_Y], x[L.X_TH], lk)
        yd1, yd2, *_ = evaluate_reference(kind, rp, t)
        row = rec[k]
        row[L.R_T] = t
        row[L.R_STATE:L.R_STATE + L.N_STATE] = x
        row[L.R_CMD:L.R_CMD + 2] = cmd
        row[L.R_Y:L.R_Y + 2] = (y1, y2)
        row[L.R_YD:L.R_YD + 2] = (yd1, yd2)
        row[L.R_E:L.R_E + 2] = (y1 - yd1, y2 - yd2)
        record_info(row, meas, info)
        if k == n:
            break
        sim.advance(old, cmd, steps)
        old = cmd
        done = k + 1
        if not np.all(np.isfinite(sim.data.qpos)):
            status = L.STATUS_NONFINITE
            break
        if abs(y1 - yd1) > cfg.max_error or abs(y2 - yd2) > cfg.max_error:
            status = L.STATUS_DIVERGED
            break
    if status != L.STATUS_OK:
        rec[done + 1:] = np.nan
    out = np.zeros(N_METRICS)
    fold_record(rec, done, ts, cfg.transient_s, facts.wheel_radius, facts.wheel_radius,
                facts.axle_length, out)
    return SimulationResult(record=rec, config=cfg, status=L.STATUS_NAMES[status], samples_done=done,
                            kernel_metrics=metrics_dict(out))


def _worker(job):
    config, kw = job
    r = simulate_mujoco(config, **kw)
    return r.record, r.config, r.status, r.samples_done, r.kernel_metrics


def simulate_mujoco_batch(configs, *, workers: int = 2, path: str | None = None, robot="koala",
                          mu: float | None = None) -> list[SimulationResult]:
    """simulate_mujoco over `configs` (a sequence), in `workers` processes (spawned: each builds
    its own MuJoCo model; MuJoCo and numba state are never shared), all on the same robot and
    floor (path, robot, mu: see `simulate_mujoco`). Results in input order, each equal bit for
    bit to the same config run alone (a MuJoCo run is deterministic)."""
    configs = list(configs)
    workers = check_int_range("workers", workers, 1, 256)
    for i, c in enumerate(configs):
        if not isinstance(c, SimulationConfig):
            raise ParameterError(f"configs[{i}] must be a SimulationConfig, got {type(c).__name__}")
    kw = {"path": path, "robot": robot_spec(robot), "mu": None if mu is None else check_mu(mu)}
    if workers == 1 or len(configs) <= 1:
        return [simulate_mujoco(c, **kw) for c in configs]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(workers, len(configs))) as pool:
        parts = pool.map(_worker, [(c, kw) for c in configs], chunksize=1)
    return [SimulationResult(record=rec, config=cfg, status=st, samples_done=dn, kernel_metrics=met)
            for rec, cfg, st, dn, met in parts]


# --------------------------------------------------------------------------- open loop

def open_loop_mujoco(plant: Plant, commands, ts: float, *, pose=(0.0, 0.0, 0.0),
                     path: str | None = None, robot="koala", mu: float | None = None) -> np.ndarray:
    """MuJoCo plant driven open loop: commands (N, 2) wheel torques (right, left) [N m], each
    held over one sample of ts [s] (no latency), on the MJCF at `path` (default: the packaged
    MJCF of `robot`, koala.xml), on a floor of tyre friction `mu` (default: the MJCF's).
    Returns the state (N + 1, N_STATE) at t_k = k ts."""
    cmd = np.asarray(commands, dtype=float)
    check_positive("ts", ts)
    sim = KoalaSim(plant, path=path, robot=robot, mu=mu)
    steps = _steps_per_sample(ts, sim.h)
    sim.reset(pose)
    out = np.zeros((cmd.shape[0] + 1, L.N_STATE))
    out[0] = sim.state()
    for k, c in enumerate(cmd):
        sim.advance(c, c, steps, latency_steps=0)
        out[k + 1] = sim.state()
    return out


def open_loop_analytic(plant: Plant, commands, ts: float, *, pose=(0.0, 0.0, 0.0),
                       max_step: float = 0.001) -> np.ndarray:
    """The analytic plant (its compiled right-hand side and RK4, `OpenLoop`) driven like
    `open_loop_mujoco`: same commands, clipped to the driver's limit, held over each sample.
    Returns (N + 1, N_STATE)."""
    from ismc.models.layers import clip_symmetric
    from ismc.simulation.timing import plant_max_step, substep_plan

    cmd = np.asarray(commands, dtype=float)
    ol = OpenLoop(plant)
    sub, _ = substep_plan(ts, plant_max_step(plant, check_positive("max_step", max_step)))
    h = ts / sub
    x = ol.initial_state(pose)
    out = np.zeros((cmd.shape[0] + 1, L.N_STATE))
    out[0] = x
    tl = plant.actuator.torque_limit
    for k, c in enumerate(cmd):
        x = ol.integrate(x, (clip_symmetric(c[0], tl), clip_symmetric(c[1], tl)), h=h, n=sub, t0=k * ts)[-1]
        out[k + 1] = x
    return out
