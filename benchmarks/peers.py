"""Independent implementations of one ismc run, the peers that benchmarks/bench_simulation.py times.

Nothing here calls ismc's models, control laws, kernel or layout: the only thing taken from ismc
is the `SimulationConfig` itself, whose frozen dataclasses are read field by field (`spec_from_config`)
so that every number (true and nominal parameters, friction, actuator, encoder, delay, gains,
limits, reference, Ts, horizon, RK4 substeps from `config.timing`) follows the scenario as it is
tuned. The formulas are written again from the paper and NOTES.md, in the same arithmetic order as
ismc's kernel so that fixed-step variants can agree to rounding.

One sample k (t_k = k Ts), as in ismc's sampled-data loop:

1. sensors: wheel angles quantized to floor(phi ppr / 2 pi) pulses; odometry from the pulse
   increments (midpoint rule); velocities by finite difference over Ts (the true velocity at k = 0);
   the controller sees the measurement of sample max(k - delay, 0);
2. controller: feedback linearization with the nominal model, the paper's PID (conditional
   integration as anti-windup) under the ISMC (sign or sat switching), the torque command scaled
   to the controller's torque_limit (both wheels alike);
3. plant: the command clipped to the actuator's torque limit and held (zero-order hold; with a
   command latency the previous command acts until t_k + latency, and the RK4 substep that
   straddles that instant is split there) while the true robot (first-order torque lag, DC-motor
   envelope, tanh Coulomb + viscous friction per wheel, true mass, inertia, wheel radii and axle)
   is integrated by classical RK4 in `substeps` steps.

Variants (all return a `Trajectory` on the sample grid t_k, k = 0..N):

- `run_python`          plain Python (math module), fixed-step RK4;
- `run_solve_ivp`       scipy.integrate.solve_ivp (RK45) once per sample, controller in Python;
- `run_control_discrete` python-control: plant and controller as discrete `nlsys` (dt = Ts), the
                         plant's update integrating RK4 over one sample, composed by `interconnect`,
                         one `input_output_response` over the horizon;
- `run_control_per_sample` python-control: continuous plant `nlsys`, one `input_output_response`
                         per sample, controller in Python between calls;
- `run_numba`           the same loop as `run_python`, hand-written for numba (@njit).

Layers the peers do not implement (sensor noise, the speed interface, disturbances, non-eight
references, wheel-speed commands) raise `UnsupportedScenario`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
N_STATE = 9  # x, y, theta, v, omega, phi_r, phi_l, tau_r, tau_l
SOLVE_IVP_RTOL = 1e-6
SOLVE_IVP_ATOL = 1e-9


class UnsupportedScenario(ValueError):
    """The scenario enables a layer the peer implementations do not have."""


@dataclass(frozen=True)
class Spec:
    """Every number one run needs, read from a SimulationConfig (SI units)."""

    ts: float
    n_samples: int
    substeps: int
    transient_s: float
    x0: tuple
    # true robot
    mass: float
    inertia: float
    rr: float
    rl: float
    axle: float
    # friction
    coul_r: float
    coul_l: float
    visc_r: float
    visc_l: float
    coul_w: float
    # actuator
    lag: float
    tlim: float
    stall: float
    no_load: float
    # sensors
    ppr: float
    odo_rr: float
    odo_rl: float
    odo_axle: float
    delay: int
    latency: float
    # controller
    ismc: bool
    kp: float
    ki: float
    kd: float
    anti_windup: bool
    c1: float
    c2: float
    gain: float
    sat: bool
    phi: float
    lk: float
    n_mass: float
    n_inertia: float
    n_rr: float
    n_rl: float
    n_axle: float
    c_tlim: float
    # figure-eight reference
    a1: float
    a2: float
    period: float
    cx: float
    cy: float

    @property
    def h(self) -> float:
        return self.ts / self.substeps


def spec_from_config(cfg) -> Spec:
    """Read `cfg` (an ismc SimulationConfig) into a Spec, or raise UnsupportedScenario."""
    pl, ctrl, ref = cfg.plant, cfg.controller, cfg.reference
    s, si, d = pl.sensors, pl.speed_interface, pl.disturbance
    problems = []
    if s.position_noise or s.heading_noise or s.speed_noise or s.yaw_rate_noise:
        problems.append("sensor noise (plant.sensors.*_noise > 0)")
    if si.enabled:
        problems.append("the wheel-speed interface (plant.speed_interface.enabled)")
    if d.kind != "none":
        problems.append(f"a {d.kind!r} disturbance (plant.disturbance.kind)")
    if ctrl.command != "torque":
        problems.append(f"command = {ctrl.command!r} (only 'torque')")
    if getattr(ref, "name", None) != "eight":
        problems.append(f"the {getattr(ref, 'name', type(ref).__name__)!r} reference (only 'eight')")
    if problems:
        raise UnsupportedScenario("the benchmark peers do not implement " + "; ".join(problems)
                                  + ": extend benchmarks/peers.py (all five variants) or benchmark "
                                    "a scenario without it")
    law = ctrl.law
    is_ismc = ctrl.name in ("ismc", "ismc-sign")
    if ctrl.name not in ("pid", "ismc", "ismc-sign"):
        raise UnsupportedScenario(f"the {ctrl.name!r} law (the peers implement pid and ismc)")
    pid = law.pid if is_ismc else law
    r, nom = pl.robot, ctrl.nominal
    odo = r if s.odometry == "true" else nom
    substeps, ticks = cfg.timing
    if ticks != 1:
        raise UnsupportedScenario(f"an on-board loop with {ticks} ticks per sample")
    return Spec(
        ts=float(cfg.ts), n_samples=int(cfg.n_samples), substeps=int(substeps),
        transient_s=float(cfg.transient_s),
        x0=tuple(float(v) for v in tuple(cfg.initial_pose) + tuple(cfg.initial_velocity)),
        mass=r.mass, inertia=r.inertia, rr=r.wheel_radius_right, rl=r.wheel_radius_left,
        axle=r.axle_length,
        coul_r=pl.friction.coulomb_right, coul_l=pl.friction.coulomb_left,
        visc_r=pl.friction.viscous_right, visc_l=pl.friction.viscous_left,
        coul_w=pl.friction.smoothing_speed,
        lag=pl.actuator.lag, tlim=pl.actuator.torque_limit, stall=pl.actuator.stall_torque,
        no_load=pl.actuator.no_load_speed,
        ppr=float(s.encoder_ppr), odo_rr=odo.wheel_radius_right, odo_rl=odo.wheel_radius_left,
        odo_axle=odo.axle_length, delay=int(pl.link.delay_samples),
        latency=float(pl.link.command_latency),
        ismc=is_ismc, kp=pid.kp, ki=pid.ki, kd=pid.kd, anti_windup=bool(pid.anti_windup),
        c1=law.c1 if is_ismc else 0.0, c2=law.c2 if is_ismc else 1.0,
        gain=law.gain if is_ismc else 0.0, sat=is_ismc and law.switching == "sat",
        phi=law.boundary_layer if is_ismc else 1.0,
        lk=ctrl.lookahead, n_mass=nom.mass, n_inertia=nom.inertia, n_rr=nom.wheel_radius_right,
        n_rl=nom.wheel_radius_left, n_axle=nom.axle_length, c_tlim=ctrl.torque_limit,
        a1=ref.amplitude_x, a2=ref.amplitude_y, period=ref.period, cx=ref.center_x, cy=ref.center_y,
    )


@dataclass(frozen=True)
class Trajectory:
    """t (N+1,) [s] and the true plant state x (N+1, 9) at the sample instants."""

    t: np.ndarray
    x: np.ndarray


# ============================================================================ plain Python

def reference(sp: Spec, t: float):
    """Eq. (30): (y_d1, y_d2, y_d1', y_d2', y_d1'', y_d2'')."""
    w1 = TWO_PI / sp.period
    w2 = 0.5 * w1
    s1 = math.sin(w1 * t)
    s2 = math.sin(w2 * t)
    return (sp.a1 * s1 + sp.cx, sp.a2 * s2 + sp.cy, sp.a1 * w1 * math.cos(w1 * t),
            sp.a2 * w2 * math.cos(w2 * t), -sp.a1 * w1 * w1 * s1, -sp.a2 * w2 * w2 * s2)


def _clip(x, lim):
    return lim if x > lim else (-lim if x < -lim else x)


def _envelope(tau, pd, stall, no_load):
    if stall == math.inf:
        return tau
    ratio = pd / no_load
    hi = stall * (1.0 - ratio)
    lo = -stall * (1.0 + ratio)
    return hi if tau > hi else (lo if tau < lo else tau)


def plant_rhs(sp: Spec, x, u_r: float, u_l: float) -> list:
    """x' of the true robot with actuator and friction under held (clipped) torque commands."""
    th, v, w = x[2], x[3], x[4]
    pd_r = (v + 0.5 * sp.axle * w) / sp.rr
    pd_l = (v - 0.5 * sp.axle * w) / sp.rl
    if sp.lag > 0.0:
        tr, tl = x[7], x[8]
        dtr = (u_r - tr) / sp.lag
        dtl = (u_l - tl) / sp.lag
    else:
        tr, tl, dtr, dtl = u_r, u_l, 0.0, 0.0
    tr = _envelope(tr, pd_r, sp.stall, sp.no_load)
    tl = _envelope(tl, pd_l, sp.stall, sp.no_load)
    tr -= sp.coul_r * math.tanh(pd_r / sp.coul_w) + sp.visc_r * pd_r
    tl -= sp.coul_l * math.tanh(pd_l / sp.coul_w) + sp.visc_l * pd_l
    fr = tr / sp.rr
    fl = tl / sp.rl
    return [v * math.cos(th), v * math.sin(th), w, (fr + fl) / sp.mass,
            0.5 * sp.axle * (fr - fl) / sp.inertia, pd_r, pd_l, dtr, dtl]


def rk4_step(sp: Spec, x: list, h: float, u_r: float, u_l: float) -> list:
    """One classical RK4 step of size h [s] under held commands."""
    k1 = plant_rhs(sp, x, u_r, u_l)
    k2 = plant_rhs(sp, [xi + 0.5 * h * ki for xi, ki in zip(x, k1)], u_r, u_l)
    k3 = plant_rhs(sp, [xi + 0.5 * h * ki for xi, ki in zip(x, k2)], u_r, u_l)
    k4 = plant_rhs(sp, [xi + h * ki for xi, ki in zip(x, k3)], u_r, u_l)
    return [xi + (h / 6.0) * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def rk4_sample(sp: Spec, t: float, x: list, old: tuple, new: tuple) -> list:
    """The plant over the sample starting at t: `substeps` RK4 steps of h = Ts / substeps, the
    previous (clipped) command `old` acting until t + latency, then `new`; a substep that
    straddles t + latency is split there."""
    h = sp.h
    t_switch = t + sp.latency
    for m in range(sp.substeps):
        t0 = t + m * h
        if t0 >= t_switch:
            x = rk4_step(sp, x, h, *new)
        elif t0 + h <= t_switch:
            x = rk4_step(sp, x, h, *old)
        else:
            h1 = t_switch - t0
            x = rk4_step(sp, rk4_step(sp, x, h1, *old), h - h1, *new)
    return x


def initial_odometry(sp: Spec) -> tuple:
    """(x, y, theta, last right count, last left count): the known start pose, counts at 0."""
    return (sp.x0[0], sp.x0[1], sp.x0[2], 0.0, 0.0)


def measure(sp: Spec, x, odo: tuple, first: bool):
    """-> (measurement (x, y, theta, v, omega), new odometry state). Pure."""
    if sp.ppr == 0.0:
        return tuple(x[0:5]), odo
    cr = float(math.floor(x[5] * sp.ppr / TWO_PI))
    cl = float(math.floor(x[6] * sp.ppr / TWO_PI))
    dr = (cr - odo[3]) * TWO_PI * sp.odo_rr / sp.ppr
    dl = (cl - odo[4]) * TWO_PI * sp.odo_rl / sp.ppr
    ds = 0.5 * (dr + dl)
    dth = (dr - dl) / sp.odo_axle
    mid = odo[2] + 0.5 * dth
    ox = odo[0] + ds * math.cos(mid)
    oy = odo[1] + ds * math.sin(mid)
    oth = odo[2] + dth
    if first:
        meas = (ox, oy, oth, x[3], x[4])
    else:
        meas = (ox, oy, oth, ds / sp.ts, dth / sp.ts)
    return meas, (ox, oy, oth, cr, cl)


def _errors(sp: Spec, t, meas):
    yd1, yd2, vd1, vd2, ad1, ad2 = reference(sp, t)
    th, v, w = meas[2], meas[3], meas[4]
    c, s = math.cos(th), math.sin(th)
    y1 = meas[0] + sp.lk * c
    y2 = meas[1] + sp.lk * s
    dy1 = c * v - sp.lk * s * w
    dy2 = s * v + sp.lk * c * w
    return y1 - yd1, y2 - yd2, dy1 - vd1, dy2 - vd2, ad1, ad2


def controller_init(sp: Spec, t, meas) -> tuple:
    """(sigma1, sigma2, mu1, mu2) at the first sample: sigma = 0, mu = -(c1 e + c2 e') so s = 0."""
    e1, e2, de1, de2, _, _ = _errors(sp, t, meas)
    if sp.ismc:
        return (0.0, 0.0, -(sp.c1 * e1 + sp.c2 * de1), -(sp.c1 * e2 + sp.c2 * de2))
    return (0.0, 0.0, 0.0, 0.0)


def _switch(s, sp: Spec):
    if sp.sat:
        r = s / sp.phi
        return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


def controller_update(sp: Spec, t, meas, cs):
    """-> ((tau_r, tau_l) command [N m], new controller state). Pure."""
    sig1, sig2, mu1, mu2 = cs
    lk, ts = sp.lk, sp.ts
    th, v, w = meas[2], meas[3], meas[4]
    e1, e2, de1, de2, ad1, ad2 = _errors(sp, t, meas)
    z01 = ad1 - sp.kp * e1 - sp.kd * de1 - sp.ki * sig1
    z02 = ad2 - sp.kp * e2 - sp.kd * de2 - sp.ki * sig2
    if sp.ismc:
        s1 = sp.c1 * e1 + sp.c2 * de1 + mu1
        s2 = sp.c1 * e2 + sp.c2 * de2 + mu2
        z11 = -sp.gain * _switch(s1, sp)
        z12 = -sp.gain * _switch(s2, sp)
    else:
        z11 = z12 = 0.0
    zc1 = z01 + z11
    zc2 = z02 + z12
    # u = D^-1 (z - F), eq. (12)
    c, s = math.cos(th), math.sin(th)
    f1 = -v * w * s - lk * w * w * c
    f2 = v * w * c - lk * w * w * s
    a1 = zc1 - f1
    a2 = zc2 - f2
    u1 = c * a1 + s * a2
    u2 = (c * a2 - s * a1) / lk
    # tau = (G^T B)^-1 J u, eq. (4), nominal model
    half = 0.5 * (sp.n_mass * u1)
    turn = (sp.n_inertia * u2) / sp.n_axle
    cmd_r = sp.n_rr * (half + turn)
    cmd_l = sp.n_rl * (half - turn)
    scale = 1.0
    peak = max(abs(cmd_r), abs(cmd_l))
    if peak > sp.c_tlim:
        scale = sp.c_tlim / peak
        cmd_r *= scale
        cmd_l *= scale
    saturated = scale < 1.0
    if saturated and sp.anti_windup:
        ur, wr = u1 * scale, u2 * scale
        z0r1 = f1 + c * ur - lk * s * wr - z11
        z0r2 = f2 + s * ur + lk * c * wr - z12
    else:
        z0r1, z0r2 = z01, z02
        sig1 += ts * e1
        sig2 += ts * e2
    if sp.ismc:
        mu1 -= ts * (sp.c1 * de1 + sp.c2 * (z0r1 - ad1))
        mu2 -= ts * (sp.c1 * de2 + sp.c2 * (z0r2 - ad2))
    return (cmd_r, cmd_l), (sig1, sig2, mu1, mu2)


def _initial_state(sp: Spec) -> list:
    return list(sp.x0) + [0.0] * (N_STATE - 5)


def _sampled_loop(sp: Spec, advance) -> Trajectory:
    """The sampled-data loop shared by the Python-side variants; `advance(k, t, x, old, new)`
    returns the plant state at t_{k+1} from x at t_k, the clipped previous command `old` acting
    until t_k + latency and the clipped new one `new` after it."""
    n = sp.n_samples
    x = _initial_state(sp)
    odo = initial_odometry(sp)
    seen_hist = deque(maxlen=sp.delay + 1)
    cs = None
    rows = np.empty((n + 1, N_STATE))
    for k in range(n + 1):
        t = k * sp.ts
        meas, odo = measure(sp, x, odo, k == 0)
        seen_hist.append(meas)
        seen = seen_hist[0]  # the measurement of sample max(k - delay, 0)
        if k == 0:
            cs = controller_init(sp, t, seen)
        cmd, cs = controller_update(sp, t, seen, cs)
        if k == 0:  # no older command to hold before the first one
            old = cmd
        new = (_clip(cmd[0], sp.tlim), _clip(cmd[1], sp.tlim))
        held = (_clip(old[0], sp.tlim), _clip(old[1], sp.tlim))
        if sp.lag == 0.0:  # the torque states record what acts at t_k
            x[7], x[8] = held if sp.latency > 0.0 else new
        rows[k] = x
        if k == n:
            break
        x = advance(k, t, x, held, new)
        old = cmd
    return Trajectory(t=np.arange(n + 1) * sp.ts, x=rows)


def run_python(sp: Spec) -> Trajectory:
    """(c) Plain Python loop, fixed-step RK4."""
    return _sampled_loop(sp, lambda k, t, x, old, new: rk4_sample(sp, t, x, old, new))


def run_solve_ivp(sp: Spec, *, rtol: float = SOLVE_IVP_RTOL, atol: float = SOLVE_IVP_ATOL,
                  stats: dict | None = None) -> Trajectory:
    """(b) scipy.integrate.solve_ivp (RK45) over each sample, the controller in Python between.
    stats, if given, accumulates "nfev" (right-hand-side evaluations) and "calls"."""
    from scipy.integrate import solve_ivp

    def rhs(t, x, u_r, u_l):
        return plant_rhs(sp, x, u_r, u_l)

    def piece(k, t0, t1, x, u):
        sol = solve_ivp(rhs, (t0, t1), x, method="RK45", rtol=rtol, atol=atol, args=u)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at sample {k}: {sol.message}")
        if stats is not None:
            stats["nfev"] = stats.get("nfev", 0) + sol.nfev
            stats["calls"] = stats.get("calls", 0) + 1
        return sol.y[:, -1]

    def advance(k, t, x, old, new):
        if sp.latency > 0.0:  # the previous command until t + latency
            x = piece(k, t, t + sp.latency, x, old)
            t = t + sp.latency
        return list(piece(k, t, (k + 1) * sp.ts, x, new))

    return _sampled_loop(sp, advance)


# ============================================================================ python-control

def control_plant_continuous(sp: Spec):
    """The true robot as a continuous python-control nlsys: states = the 9 plant states,
    inputs = the held, clipped torque commands, outputs = the states."""
    import control as ct

    return ct.nlsys(lambda t, x, u, params: plant_rhs(sp, x, u[0], u[1]), None,
                    inputs=["tau_r_cmd", "tau_l_cmd"], states=N_STATE, name="koala", dt=0)


def run_control_per_sample(sp: Spec, *, rtol: float = SOLVE_IVP_RTOL,
                           atol: float = SOLVE_IVP_ATOL) -> Trajectory:
    """(a2) python-control: one `input_output_response` of a continuous plant per sample (RK45,
    the same tolerances as (b)), the sensors and the controller in Python between calls."""
    import control as ct

    plant = control_plant_continuous(sp)
    kw = dict(rtol=rtol, atol=atol)

    def piece(t0, t1, x, u):
        resp = ct.input_output_response(plant, [t0, t1], [[u[0], u[0]], [u[1], u[1]]], x,
                                        solve_ivp_method="RK45", solve_ivp_kwargs=kw)
        return resp.states[:, -1]

    def advance(k, t, x, old, new):
        if sp.latency > 0.0:  # the previous command until t + latency (U is interpolated
            x = piece(t, t + sp.latency, x, old)  # linearly, so a step needs its own call)
            t = t + sp.latency
        return list(piece(t, (k + 1) * sp.ts, x, new))

    return _sampled_loop(sp, advance)


MEAS = ["m_x", "m_y", "m_theta", "m_v", "m_omega"]
CMD = ["tau_r_cmd", "tau_l_cmd"]


def control_closed_loop_discrete(sp: Spec):
    """(a1) The closed loop as an `interconnect` of two discrete nlsys with dt = Ts.

    Plant (with its sensors): state = 9 plant states, odometry (5), the last `delay` measurements
    (5 each), a started flag, the previous command (2, for the command latency); output = the
    measurement the controller sees (no feedthrough); update = RK4 over one sample under the
    clipped commands, odometry and delay line advanced.
    Controller: state = (sigma1, sigma2, mu1, mu2, started); output = the torque command
    (feedthrough from the measurement); update = the new integrals. On the first sample the
    controller initializes mu from the measurement (s(0) = 0). Without an actuator lag the torque
    states only record the applied command; here they hold the previous sample's (the plant's
    input is not part of its state), which no metric uses."""
    import control as ct

    d = sp.delay
    n_p = N_STATE + 5 + 5 * d + 3
    i_odo = N_STATE
    i_buf = N_STATE + 5
    i_flag = i_buf + 5 * d
    i_old = i_flag + 1

    def sense(x):
        meas, odo = measure(sp, x[:N_STATE], tuple(x[i_odo:i_buf]), x[i_flag] == 0.0)
        seen = meas if d == 0 else tuple(x[i_buf:i_buf + 5])
        return meas, odo, seen

    def plant_out(t, x, u, params):
        return np.array(sense(x)[2])

    def plant_upd(t, x, u, params):
        meas, odo, _ = sense(x)
        old = (u[0], u[1]) if x[i_flag] == 0.0 else (x[i_old], x[i_old + 1])
        new = (_clip(u[0], sp.tlim), _clip(u[1], sp.tlim))
        held = (_clip(old[0], sp.tlim), _clip(old[1], sp.tlim))
        xs = list(x[:N_STATE])
        if sp.lag == 0.0:
            xs[7], xs[8] = held if sp.latency > 0.0 else new
        nxt = np.empty(n_p)
        nxt[:N_STATE] = rk4_sample(sp, t, xs, held, new)
        nxt[i_odo:i_buf] = odo
        if d:
            nxt[i_buf:i_buf + 5 * (d - 1)] = x[i_buf + 5:i_buf + 5 * d]
            nxt[i_buf + 5 * (d - 1):i_buf + 5 * d] = meas
        nxt[i_flag] = 1.0
        nxt[i_old:i_old + 2] = u
        return nxt

    def ctrl_state(t, xc, meas):
        return controller_init(sp, t, meas) if xc[4] == 0.0 else tuple(xc[:4])

    def ctrl_out(t, xc, u, params):
        cmd, _ = controller_update(sp, t, tuple(u), ctrl_state(t, xc, u))
        return np.array(cmd)

    def ctrl_upd(t, xc, u, params):
        _, cs = controller_update(sp, t, tuple(u), ctrl_state(t, xc, u))
        return np.array(cs + (1.0,))

    plant = ct.nlsys(plant_upd, plant_out, inputs=CMD, outputs=MEAS, states=n_p, name="koala",
                     dt=sp.ts)
    ctrl = ct.nlsys(ctrl_upd, ctrl_out, inputs=MEAS, outputs=CMD, states=5, name="ismc", dt=sp.ts)
    loop = ct.interconnect([plant, ctrl], inplist=[], outlist=MEAS + CMD, name="closed_loop")
    return loop, n_p


def control_initial_state(sp: Spec, n_p: int) -> np.ndarray:
    """X0 of the discrete closed loop: the plant at rest at x0, the delay line filled with the
    first measurement (so the controller sees sample max(k - delay, 0)), both flags down."""
    x = np.zeros(n_p + 5)
    x[:N_STATE] = _initial_state(sp)
    odo = initial_odometry(sp)
    x[N_STATE:N_STATE + 5] = odo
    if sp.delay:
        meas0, _ = measure(sp, x[:N_STATE], odo, True)
        x[N_STATE + 5:N_STATE + 5 + 5 * sp.delay] = np.tile(meas0, sp.delay)
    return x


def run_control_discrete(sp: Spec, loop=None) -> Trajectory:
    """(a1) One `input_output_response` of the discrete closed loop over the whole horizon."""
    import control as ct

    if loop is None:
        loop = control_closed_loop_discrete(sp)
    sys, n_p = loop
    t = np.arange(sp.n_samples + 1) * sp.ts
    resp = ct.input_output_response(sys, t, 0.0, control_initial_state(sp, n_p))
    return Trajectory(t=t, x=np.ascontiguousarray(resp.states[:N_STATE].T))


def mixed_timebase_error(sp: Spec) -> str:
    """What python-control says when asked to interconnect the continuous plant with a discrete
    controller (dt = Ts). Returns the exception's text, or '' if it is accepted."""
    import control as ct

    ctrl = ct.nlsys(lambda t, x, u, p: x, lambda t, x, u, p: np.zeros(2), inputs=MEAS[:5],
                    outputs=CMD, states=1, name="ismc", dt=sp.ts)
    plant = ct.nlsys(lambda t, x, u, p: plant_rhs(sp, x, u[0], u[1]),
                     lambda t, x, u, p: np.asarray(x)[:5], inputs=CMD, outputs=MEAS,
                     states=N_STATE, name="koala", dt=0)
    try:
        ct.interconnect([plant, ctrl], inplist=[], outlist=MEAS)
    except Exception as exc:  # noqa: BLE001 - we report whatever python-control raises
        return f"{type(exc).__name__}: {exc}"
    return ""


# ============================================================================ numba

# indices of the flat parameter vector of the numba peer (its own layout)
(Q_TS, Q_H, Q_MASS, Q_INERTIA, Q_RR, Q_RL, Q_AXLE, Q_COUL_R, Q_COUL_L, Q_VISC_R, Q_VISC_L, Q_COUL_W,
 Q_LAG, Q_TLIM, Q_STALL, Q_NOLOAD, Q_PPR, Q_ODO_RR, Q_ODO_RL, Q_ODO_AXLE, Q_ISMC, Q_KP, Q_KI, Q_KD,
 Q_AW, Q_C1, Q_C2, Q_GAIN, Q_SAT, Q_PHI, Q_L, Q_NMASS, Q_NINERTIA, Q_NRR, Q_NRL, Q_NAXLE, Q_CTLIM,
 Q_A1, Q_A2, Q_PERIOD, Q_CX, Q_CY, Q_LATENCY) = range(43)
N_Q = 43


def numba_params(sp: Spec) -> np.ndarray:
    q = np.empty(N_Q)
    q[:] = (sp.ts, sp.h, sp.mass, sp.inertia, sp.rr, sp.rl, sp.axle, sp.coul_r, sp.coul_l,
            sp.visc_r, sp.visc_l, sp.coul_w, sp.lag, sp.tlim, sp.stall, sp.no_load, sp.ppr,
            sp.odo_rr, sp.odo_rl, sp.odo_axle, float(sp.ismc), sp.kp, sp.ki, sp.kd,
            float(sp.anti_windup), sp.c1, sp.c2, sp.gain, float(sp.sat), sp.phi, sp.lk, sp.n_mass,
            sp.n_inertia, sp.n_rr, sp.n_rl, sp.n_axle, sp.c_tlim, sp.a1, sp.a2, sp.period, sp.cx,
            sp.cy, sp.latency)
    return q


@njit(cache=True)
def _nb_rhs(q, x, u_r, u_l, out):
    th = x[2]
    v = x[3]
    w = x[4]
    pd_r = (v + 0.5 * q[Q_AXLE] * w) / q[Q_RR]
    pd_l = (v - 0.5 * q[Q_AXLE] * w) / q[Q_RL]
    if q[Q_LAG] > 0.0:
        tr = x[7]
        tl = x[8]
        out[7] = (u_r - tr) / q[Q_LAG]
        out[8] = (u_l - tl) / q[Q_LAG]
    else:
        tr = u_r
        tl = u_l
        out[7] = 0.0
        out[8] = 0.0
    stall = q[Q_STALL]
    if stall != np.inf:
        hi = stall * (1.0 - pd_r / q[Q_NOLOAD])
        lo = -stall * (1.0 + pd_r / q[Q_NOLOAD])
        tr = min(max(tr, lo), hi)
        hi = stall * (1.0 - pd_l / q[Q_NOLOAD])
        lo = -stall * (1.0 + pd_l / q[Q_NOLOAD])
        tl = min(max(tl, lo), hi)
    tr -= q[Q_COUL_R] * np.tanh(pd_r / q[Q_COUL_W]) + q[Q_VISC_R] * pd_r
    tl -= q[Q_COUL_L] * np.tanh(pd_l / q[Q_COUL_W]) + q[Q_VISC_L] * pd_l
    fr = tr / q[Q_RR]
    fl = tl / q[Q_RL]
    out[0] = v * np.cos(th)
    out[1] = v * np.sin(th)
    out[2] = w
    out[3] = (fr + fl) / q[Q_MASS]
    out[4] = 0.5 * q[Q_AXLE] * (fr - fl) / q[Q_INERTIA]
    out[5] = pd_r
    out[6] = pd_l


@njit(cache=True)
def _nb_rk4(q, x, h, u_r, u_l, k1, k2, k3, k4, tmp):
    _nb_rhs(q, x, u_r, u_l, k1)
    for i in range(9):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    _nb_rhs(q, tmp, u_r, u_l, k2)
    for i in range(9):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    _nb_rhs(q, tmp, u_r, u_l, k3)
    for i in range(9):
        tmp[i] = x[i] + h * k3[i]
    _nb_rhs(q, tmp, u_r, u_l, k4)
    for i in range(9):
        x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def _nb_errors(q, t, m):
    w1 = 2.0 * np.pi / q[Q_PERIOD]
    w2 = 0.5 * w1
    s1 = np.sin(w1 * t)
    s2 = np.sin(w2 * t)
    a1 = q[Q_A1]
    a2 = q[Q_A2]
    lk = q[Q_L]
    c = np.cos(m[2])
    s = np.sin(m[2])
    e1 = m[0] + lk * c - (a1 * s1 + q[Q_CX])
    e2 = m[1] + lk * s - (a2 * s2 + q[Q_CY])
    de1 = c * m[3] - lk * s * m[4] - a1 * w1 * np.cos(w1 * t)
    de2 = s * m[3] + lk * c * m[4] - a2 * w2 * np.cos(w2 * t)
    return e1, e2, de1, de2, -a1 * w1 * w1 * s1, -a2 * w2 * w2 * s2


@njit(cache=True)
def _nb_switch(s, q):
    if q[Q_SAT] != 0.0:
        return min(max(s / q[Q_PHI], -1.0), 1.0)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@njit(cache=True)
def numba_loop(q, x0, n, substeps, delay):
    """(d) The whole run, compiled: returns the state at the sample instants, (n + 1, 9)."""
    ts = q[Q_TS]
    h = q[Q_H]
    lk = q[Q_L]
    ppr = q[Q_PPR]
    x = np.zeros(9)
    x[:5] = x0
    k1 = np.empty(9)
    k2 = np.empty(9)
    k3 = np.empty(9)
    k4 = np.empty(9)
    tmp = np.empty(9)
    ox, oy, oth, lr, ll = x0[0], x0[1], x0[2], 0.0, 0.0
    hist = np.empty((delay + 1, 5))
    m = np.empty(5)
    sig1 = sig2 = mu1 = mu2 = 0.0
    old_r = old_l = 0.0
    latency = q[Q_LATENCY]
    rows = np.empty((n + 1, 9))
    for k in range(n + 1):
        t = k * ts
        if ppr == 0.0:
            m[:] = x[:5]
        else:
            cr = np.floor(x[5] * ppr / (2.0 * np.pi))
            cl = np.floor(x[6] * ppr / (2.0 * np.pi))
            dr = (cr - lr) * (2.0 * np.pi) * q[Q_ODO_RR] / ppr
            dl = (cl - ll) * (2.0 * np.pi) * q[Q_ODO_RL] / ppr
            lr = cr
            ll = cl
            ds = 0.5 * (dr + dl)
            dth = (dr - dl) / q[Q_ODO_AXLE]
            mid = oth + 0.5 * dth
            ox += ds * np.cos(mid)
            oy += ds * np.sin(mid)
            oth += dth
            m[0] = ox
            m[1] = oy
            m[2] = oth
            m[3] = x[3] if k == 0 else ds / ts
            m[4] = x[4] if k == 0 else dth / ts
        hist[k % (delay + 1)] = m
        seen = hist[(k - delay) % (delay + 1)] if k >= delay else hist[0]
        e1, e2, de1, de2, ad1, ad2 = _nb_errors(q, t, seen)
        ismc = q[Q_ISMC] != 0.0
        if k == 0 and ismc:
            mu1 = -(q[Q_C1] * e1 + q[Q_C2] * de1)
            mu2 = -(q[Q_C1] * e2 + q[Q_C2] * de2)
        z01 = ad1 - q[Q_KP] * e1 - q[Q_KD] * de1 - q[Q_KI] * sig1
        z02 = ad2 - q[Q_KP] * e2 - q[Q_KD] * de2 - q[Q_KI] * sig2
        z11 = 0.0
        z12 = 0.0
        if ismc:
            z11 = -q[Q_GAIN] * _nb_switch(q[Q_C1] * e1 + q[Q_C2] * de1 + mu1, q)
            z12 = -q[Q_GAIN] * _nb_switch(q[Q_C1] * e2 + q[Q_C2] * de2 + mu2, q)
        th = seen[2]
        v = seen[3]
        w = seen[4]
        c = np.cos(th)
        s = np.sin(th)
        f1 = -v * w * s - lk * w * w * c
        f2 = v * w * c - lk * w * w * s
        a1 = z01 + z11 - f1
        a2 = z02 + z12 - f2
        u1 = c * a1 + s * a2
        u2 = (c * a2 - s * a1) / lk
        half = 0.5 * (q[Q_NMASS] * u1)
        turn = (q[Q_NINERTIA] * u2) / q[Q_NAXLE]
        cmd_r = q[Q_NRR] * (half + turn)
        cmd_l = q[Q_NRL] * (half - turn)
        scale = 1.0
        peak = max(abs(cmd_r), abs(cmd_l))
        if peak > q[Q_CTLIM]:
            scale = q[Q_CTLIM] / peak
            cmd_r *= scale
            cmd_l *= scale
        if scale < 1.0 and q[Q_AW] != 0.0:
            ur = u1 * scale
            wr = u2 * scale
            z0r1 = f1 + c * ur - lk * s * wr - z11
            z0r2 = f2 + s * ur + lk * c * wr - z12
        else:
            z0r1 = z01
            z0r2 = z02
            sig1 += ts * e1
            sig2 += ts * e2
        if ismc:
            mu1 -= ts * (q[Q_C1] * de1 + q[Q_C2] * (z0r1 - ad1))
            mu2 -= ts * (q[Q_C1] * de2 + q[Q_C2] * (z0r2 - ad2))
        if k == 0:  # no older command to hold before the first one
            old_r = cmd_r
            old_l = cmd_l
        tl_ = q[Q_TLIM]
        u_r = min(max(cmd_r, -tl_), tl_)
        u_l = min(max(cmd_l, -tl_), tl_)
        o_r = min(max(old_r, -tl_), tl_)
        o_l = min(max(old_l, -tl_), tl_)
        if q[Q_LAG] == 0.0:
            x[7] = o_r if latency > 0.0 else u_r
            x[8] = o_l if latency > 0.0 else u_l
        rows[k] = x
        if k == n:
            break
        t_switch = t + latency
        for j in range(substeps):
            t0 = t + j * h
            if t0 >= t_switch:
                _nb_rk4(q, x, h, u_r, u_l, k1, k2, k3, k4, tmp)
            elif t0 + h <= t_switch:
                _nb_rk4(q, x, h, o_r, o_l, k1, k2, k3, k4, tmp)
            else:
                h1 = t_switch - t0
                _nb_rk4(q, x, h1, o_r, o_l, k1, k2, k3, k4, tmp)
                _nb_rk4(q, x, h - h1, u_r, u_l, k1, k2, k3, k4, tmp)
        old_r = cmd_r
        old_l = cmd_l
    return rows


def run_numba(sp: Spec, q: np.ndarray | None = None) -> Trajectory:
    """(d) The hand-written numba kernel."""
    q = numba_params(sp) if q is None else q
    rows = numba_loop(q, np.array(sp.x0), sp.n_samples, sp.substeps, sp.delay)
    return Trajectory(t=np.arange(sp.n_samples + 1) * sp.ts, x=rows)


# ============================================================================ metrics

METRICS = ("max_error_m", "max_error_after_transient_m", "rms_error_after_transient_m")


def tracking_metrics(sp: Spec, traj: Trajectory) -> dict:
    """The definitions of ismc.simulation.metrics, from the true state on the sample grid:
    |e_k| = |h(q_k) - y_d(t_k)|; max over k = 0..N; max and RMS over t_k >= transient_s."""
    t, x = traj.t, traj.x
    w1 = TWO_PI / sp.period
    yd1 = sp.a1 * np.sin(w1 * t) + sp.cx
    yd2 = sp.a2 * np.sin(0.5 * w1 * t) + sp.cy
    e1 = x[:, 0] + sp.lk * np.cos(x[:, 2]) - yd1
    e2 = x[:, 1] + sp.lk * np.sin(x[:, 2]) - yd2
    en = np.sqrt(e1 * e1 + e2 * e2)
    win = t >= sp.transient_s
    out = {"max_error_m": float(np.max(en))}
    if win.any():
        out["max_error_after_transient_m"] = float(np.max(en[win]))
        out["rms_error_after_transient_m"] = float(np.sqrt(np.mean(en[win] ** 2)))
    else:
        out["max_error_after_transient_m"] = out["rms_error_after_transient_m"] = float("nan")
    return out


def ismc_trajectory(result) -> Trajectory:
    """t and the 9 plant states of an ismc SimulationResult (its documented accessors)."""
    return Trajectory(t=np.asarray(result.t), x=np.asarray(result.state))


def compare(reference: dict, candidate: dict, rtol: float, atol=0.0):
    """(all metrics within atol + rtol |ref|, largest relative difference, largest absolute [m]).
    atol: one value [m] or {metric: value}."""
    ok, worst, worst_abs = True, 0.0, 0.0
    for key in METRICS:
        a, b = reference[key], candidate[key]
        if math.isnan(a) and math.isnan(b):
            continue
        diff = abs(a - b)
        worst = max(worst, diff / abs(a) if a else diff)
        worst_abs = max(worst_abs, diff)
        tol = atol[key] if isinstance(atol, dict) else atol
        if not diff <= tol + rtol * abs(a):
            ok = False
    return ok, worst, worst_abs


FIXED_STEP_RTOL = 1e-6
ADAPTIVE_RTOL = 1e-4


def encoder_pulse(sp: Spec) -> float:
    """Rim travel of one encoder pulse, 2 pi R / ppr [m] (45 um for the Koala); 1 um without encoders."""
    return TWO_PI * max(sp.rr, sp.rl) / sp.ppr if sp.ppr > 0 else 1e-6


def step_sensitivity(reference: dict, half_step: dict) -> dict:
    """|metric(ismc at h) - metric(ismc at h / 2)| [m]: how far ismc's own RK4 step moves each
    metric, i.e. the integration error of the reference itself (NaN counts as 0)."""
    return {k: abs(half_step[k] - reference[k]) if reference[k] == reference[k] else 0.0
            for k in METRICS}


def tolerance(fixed_step: bool, sp: Spec, sensitivity: dict | None = None):
    """(rtol, atol) for the agreement of a variant's metrics with ismc's.

    Fixed-step RK4 variants integrate the same equations with the same steps: 1e-6 relative (in
    practice they agree to the last bit). Adaptive RK45 variants (rtol 1e-6) are nearer the exact
    solution than ismc's RK4, so they may differ from ismc by ismc's own integration error, which
    `sensitivity` measures (ismc at h against h / 2; RK4's error at h is 16/15 of that difference),
    and the encoder turns such differences into whole pulses now and then: per metric
    atol = 2 x sensitivity + 2 pulses of rim travel, plus 1e-4 relative."""
    if fixed_step:
        return FIXED_STEP_RTOL, 0.0
    pulse = encoder_pulse(sp)
    sens = sensitivity or {k: 0.0 for k in METRICS}
    return ADAPTIVE_RTOL, {k: 2.0 * sens[k] + 2.0 * pulse for k in METRICS}


@dataclass(frozen=True)
class Variant:
    key: str
    label: str           # short, for the table
    description: str     # one sentence, for the notes
    run: object          # Spec -> Trajectory
    fixed_step: bool


VARIANT_LIST = (
    Variant("(a1)", "python-control, discrete interconnect",
            "plant (+ sensors) and controller as discrete nlsys (dt = Ts; the plant's update runs the "
            "RK4 substeps of one sample), composed by interconnect, one input_output_response over "
            "the horizon", run_control_discrete, True),
    Variant("(a2)", "python-control, iores per sample",
            "continuous nlsys plant, one input_output_response (RK45) per sample, sensors and "
            "controller in Python between calls", run_control_per_sample, False),
    Variant("(b)", "scipy solve_ivp per sample",
            "solve_ivp (RK45) over each sample, sensors and controller in Python between calls",
            run_solve_ivp, False),
    Variant("(c)", "plain Python loop, RK4",
            "the sampled-data loop in plain Python (math module), the same fixed-step RK4",
            run_python, True),
    Variant("(d)", "hand-written numba, RK4",
            "the same loop as (c) in one @njit function (no ismc code; array state and a flat parameter "
            "vector read in the loop, so not the floor: see benchmarks/lean.py)",
            run_numba, True),
)
VARIANTS = {v.key: v for v in VARIANT_LIST}
