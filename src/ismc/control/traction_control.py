"""Traction control on the controller's side: a soft start whose torque limit is learned, slip
detected from the encoders against the robot's own rolling response, the torque cut back below
the level a slip began at, and odometry bridged over the samples a wheel slipped.

Everything here uses only what the robot's computer has: the measurement (x, y, theta, v,
omega) that its encoder odometry reports, its own past commands, and its nominal model. It
knows nothing of the floor. docs/traction.md has the measurements behind each choice.

**The learned limit.** The torques keep within a limit (both wheels scaled by one factor, the
command stage's own scaling, so the direction of the acceleration is kept; the command then
counts as saturated, so every law holds or feeds its integral terms exactly as under
saturation). It starts at `start` times the driver's limit and rises toward the driver's limit
with time constant `recovery` [s] (exactly the driver's limit once within 0.1 %). At a
detection it drops to `cut` times the torque the slip began at (the larger of the last two
commands on the slipping wheel), never below `floor` times the driver's limit. A saturated
start on a floor of little grip is where wheels spin; rising from a low limit, the demand
meets the grip gradually, and by then the robot has shown how it rolls.

**Detection.** The measured (v, omega) of sample k are encoder increments over the last
sample, so the rims' speeds are w = v +- (D/2) omega and their mean accelerations
a = (w_k - w_k-1) / Ts. In the nominal rolling model, with the drive train's inertia J at each
wheel,

    (m + 2 J / R^2) v' = (tau_r + tau_l) / R,    (I + 2 J (D/2)^2 / R^2) omega' = (D/2) (tau_r - tau_l) / R,

the rim's rolling acceleration is a_roll = v' +- (D/2) omega' under the mean of the last two
commands (the command latency and the motor's lag smear them). The robot's own response is
identified online, per wheel, from the samples that rolled while the rim turned: a least-squares
fit a = g a_roll + c in the direction of motion (g: how much faster or slower than the model
this robot is, c: its friction), with exponential forgetting over `id_memory` [s]. Once
`id_samples` samples are in the fit, a wheel pushing at the limit slips when its rim outruns its
own rolling response,

    s a > pred + id_margin |pred| + a_q + 3 sigma,     pred = g s a_roll + c,   s = sign of the rim speed,

sigma being the fit's residual spread (the measurement's own noise, whatever the sensors).

Before that (the first samples), the nominal model's bound is the test, also only while the
wheel pushes at the limit: a rim faster than
(1 + margin) times the larger a_roll of the two commands, in the direction it drives; margin 1.0
admits robots down to half the nominal mass. A fit outside any plausible robot (g outside
[0.25, 4]) tests nothing. a_q = 2 (2 pi R / ppr) / Ts^2 is two encoder counts of rim speed
change in a sample. A braking wheel is not tested: friction decelerates a rolling robot too.
Nothing of the floor enters a threshold.

**Bridged odometry.** While a wheel slips its encoder counts rim travel the body did not make.
Over flagged samples the controller dead-reckons its pose from the gripping wheel's encoder
and, for the slipping one, its rolling response (identified, else nominal) under the torque it
applied, at most the learned limit. After the slip the encoder odometry goes on from the wrong
pose by a rigid motion of the plane (an odometry integrates the same increments from any
start), so the controller keeps that motion, (delta, t), and reports the measured pose moved by
it: theta + delta, R(delta) (x, y) + t. While nothing has slipped the motion is the identity and
the measurement passes unchanged.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal, get_args

from ismc._jit import jitable
from ismc.models.layers.sensors import odometry_step
from ismc.schema import Allowed, Field, NonNegative, Positive, params

__all__ = ["TractionControl", "MODES", "N_TRACTION", "TRACTION_LIMIT", "traction_init", "traction_observe",
           "traction_commit", "rate_limit", "rolling_accel", "rigid_apply"]

Cut = Annotated[float, Field(gt=0, le=1), Allowed("in (0, 1]")]
Mode = Literal["auto", "on", "off"]
#: The modes, for the doors that offer them (CLI choices, `paper_controller`).
MODES = get_args(Mode)

#: Width of the traction state carried in the controller's command state, in this order:
#: previous rim speeds (2), the last two commands (4), the learned limit, the rigid motion
#: (delta, tx, ty), the estimated pose (x, y, theta) and rim speeds (2) of the last sample,
#: whether the motion is not the identity, and the rolling identification's sums (2 x 6).
N_TRACTION = 28
_T_RIM, _T_CMD1, _T_CMD2, _T_LIMIT, _T_MOTION, _T_POSE, _T_EST_RIM, _T_MOVED = 0, 2, 4, 6, 7, 10, 13, 15
#: the identification's sums per wheel (n, sum x, sum y, sum xx, sum xy, sum yy), right then left
_T_ID = 16
#: Where the learned limit [N m] is in the traction state (inf for a controller without a torque limit).
TRACTION_LIMIT = _T_LIMIT


@params
class TractionControl:
    """The learned limit, slip detection and bridged odometry (module docstring for the method).

    mode: "auto" (default: on unless the controller is told the floor, Controller.traction_mu >
    0), "on", or "off" (the commands and measurements pass unchanged); wheel_inertia J [kg m^2]: one side's drive train seen at its wheel (rotor inertia
    times the gear ratio squared, plus the wheels; the Koala's is about 1e-3), part of the
    robot's nominal model, not of the floor; encoder_ppr [pulses per wheel turn]; margin [-]:
    how much faster than the nominal model a rolling robot may accelerate its rims; cut [-]: the
    learned limit as a fraction of the torque a slip began at; recovery [s]: the time constant
    with which the limit rises to the driver's limit; start, floor [-]: the limit at t = 0 and
    the least it is cut to, as fractions of the driver's limit; id_margin [-]: how much faster
    than its identified rolling response a rim may accelerate; id_samples [-]: the rolling
    samples the identification needs before it is used; id_memory [s]: its forgetting time."""

    mode: Mode = "auto"
    wheel_inertia: NonNegative = 1e-3      # J [kg m^2]
    encoder_ppr: Positive = 5850.0          # [pulses / turn]
    margin: NonNegative = 1.0               # [-]
    cut: Cut = 0.8                          # [-]
    recovery: Positive = 2.0                # [s]
    start: Cut = 0.15                       # [-] of the driver's limit, the learned limit at t = 0
    floor: Cut = 0.15                       # [-] of the driver's limit, the least the learned limit becomes
    id_margin: NonNegative = 0.2            # [-]
    id_samples: Positive = 5.0              # [-]
    id_memory: Positive = 2.0               # [s]

    def active(self, told: bool, torque_limit: float) -> bool:
        """Does it act? Never without a torque limit (there is no limit to learn within: the
        ideal plant's controller). Then "on": yes; "off": no; "auto": unless the controller is
        told the floor (`told`: its traction_mu > 0, whose traction limit keeps the torques within
        the grip already)."""
        if not math.isfinite(torque_limit):
            return False
        return self.mode == "on" or (self.mode == "auto" and not told)

    def record_fields(self, ts: float, wheel_radius: float, active: bool) -> dict[str, float]:
        """The controller record's tc_* fields for sample period ts [s] and nominal radius [m];
        `active`: whether it acts (`active`, as `Controller.traction_control_active` asks it)."""
        quantum = 2.0 * (2.0 * math.pi * wheel_radius / self.encoder_ppr) / (ts * ts)
        return {"tc_on": 1.0 if active else 0.0, "tc_inertia": self.wheel_inertia,
                "tc_margin": self.margin, "tc_quantum": quantum, "tc_cut": self.cut,
                "tc_rise": min(1.0, ts / self.recovery), "tc_start": self.start, "tc_floor": self.floor,
                "tc_id_margin": self.id_margin, "tc_id_samples": self.id_samples,
                "tc_forget": math.exp(-ts / self.id_memory)}


@jitable
def rolling_accel(cp, tau_r, tau_l):
    """Rim accelerations (right, left) [m/s^2] of the nominal robot rolling under the wheel
    torques tau [N m], the drive trains' inertia included."""
    r = 0.5 * (cp.wheel_radius_right + cp.wheel_radius_left)
    half = 0.5 * cp.axle_length
    jr = cp.tc_inertia / (r * r)
    dv = (tau_r + tau_l) / r / (cp.mass + 2.0 * jr)
    dw = half * (tau_r - tau_l) / r / (cp.inertia + 2.0 * jr * half * half)
    return dv + half * dw, dv - half * dw


@jitable
def rate_limit(cp, tc, u1, u2):
    """A speed robot's side of the learned limit: the set-points' rate. Its on-board loop sets
    the torques, so the limit tc's torque [N m] is turned into the rim acceleration it gives the
    nominal rolling robot on both wheels, R tau / (m R^2 / 2 + J), and the pseudo-acceleration
    u = (v', omega') [m/s^2, rad/s^2] is scaled (both rims alike) to keep the rims within it.

    -> (u1, u2 scaled, new traction state with the limit risen one sample, scale in (0, 1])."""
    if cp.tc_on == 0.0:
        return u1, u2, tc, 1.0
    limit = _risen(cp, tc[_T_LIMIT])
    a_max = rolling_accel(cp, limit, limit)[0]  # both wheels at the limit: straight ahead
    half = 0.5 * cp.axle_length
    peak = max(abs(u1 + half * u2), abs(u1 - half * u2))
    scale = a_max / peak if peak > a_max else 1.0
    return u1 * scale, u2 * scale, tc[:6] + (limit,) + tc[7:], scale


@jitable
def _risen(cp, limit):
    """The learned limit one sample later without a slip: toward the driver's limit with time
    constant `recovery`, exactly the driver's once within 0.1 % of it."""
    if limit < cp.torque_limit:
        limit = limit + cp.tc_rise * (cp.torque_limit - limit)
        if limit >= cp.torque_limit * (1.0 - 1e-3):
            limit = cp.torque_limit
    return limit


@jitable
def _slipping(a, w, a1, a2, margin, quantum):
    """Does a rim of mean acceleration a [m/s^2] and speed w [m/s] outrun the rolling bound
    of the two torques that may have acted (rolling accelerations a1, a2)?"""
    hi = max(a1, a2)
    lo = min(a1, a2)
    if hi > 0.0 and w >= 0.0 and a > (1.0 + margin) * hi + quantum:
        return True
    if lo < 0.0 and w <= 0.0 and a < (1.0 + margin) * lo - quantum:
        return True
    return False


@jitable
def rigid_apply(delta, tx, ty, x, y, theta):
    """The pose (x, y, theta) moved by the rigid motion (rotation delta [rad], then translation t [m])."""
    c = math.cos(delta)
    s = math.sin(delta)
    return c * x - s * y + tx, s * x + c * y + ty, theta + delta


@jitable
def rigid_between(x, y, theta, mx, my, mtheta):
    """The rigid motion (delta [rad], tx, ty [m]) that takes the pose (mx, my, mtheta) to
    (x, y, theta): the inverse of `rigid_apply`."""
    delta = theta - mtheta
    c = math.cos(delta)
    s = math.sin(delta)
    return delta, x - (c * mx - s * my), y - (s * mx + c * my)


@jitable
def traction_init(cp, m):
    """The traction state at the first sample: rims at the measured velocity, no command yet,
    the learned limit at `start` times the driver's (the driver's when off), the identity motion."""
    half = 0.5 * cp.axle_length
    wr = m[3] + half * m[4]
    wl = m[3] - half * m[4]
    limit = cp.torque_limit * cp.tc_start if cp.tc_on != 0.0 else cp.torque_limit
    return (wr, wl, 0.0, 0.0, 0.0, 0.0, limit, 0.0, 0.0, 0.0, m[0], m[1], m[2], wr, wl, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@jitable
def _fit(n, sx, sy, sxx, sxy, syy):
    """Least squares y = g x + c from the (forgetting) sums -> (g, c, residual std, usable)."""
    det = n * sxx - sx * sx
    if n < 2.0 or det <= 1e-9 * n * sxx:
        return 1.0, 0.0, 0.0, False
    g = (n * sxy - sx * sy) / det
    c = (sy - g * sx) / n
    residual = max(syy - g * sxy - c * sy, 0.0) / n
    return g, c, math.sqrt(residual), 0.25 <= g <= 4.0


@jitable
def _wheel(cp, tc, i, a, w, a1, a2, limit):
    """(slipping, direction s, identified (g, c, usable)) of wheel i (0 right, 1 left): its rim
    acceleration a [m/s^2] and speed w [m/s] against the rolling accelerations a1, a2 of the
    last two commands. With the robot's own rolling response identified (a = g a_roll + c, in
    the direction of motion), a pushing wheel slips when it outruns that by id_margin; before,
    the nominal model's bound with `margin`."""
    k = _T_ID + 6 * i
    g, c, spread, usable = _fit(tc[k], tc[k + 1], tc[k + 2], tc[k + 3], tc[k + 4], tc[k + 5])
    learning = tc[k] < cp.tc_id_samples
    usable = usable and not learning
    s = 1.0 if w >= 0.0 else -1.0
    x = s * 0.5 * (a1 + a2)
    pushing = max(abs(tc[_T_CMD1 + i]), abs(tc[_T_CMD2 + i])) >= 0.95 * limit  # at the limit
    if usable:
        pred = g * x + c
        slipping = pushing and x > 0.0 and s * a > pred + cp.tc_id_margin * abs(pred) + cp.tc_quantum + 3.0 * spread
    elif learning:  # too few rolling samples yet: the nominal model's bound
        slipping = pushing and _slipping(a, w, a1, a2, cp.tc_margin, cp.tc_quantum)
    else:  # a fit outside any plausible robot: no test rather than a wrong one
        slipping = False
    return slipping, s, g, c, usable


@jitable
def traction_observe(cp, tc, m):
    """One sample's detection and bridged measurement.

    -> (measurement the law sees (5-tuple), slip right, slip left (0/1), bridged (0/1), new
    traction state). Off (cp.tc_on == 0): m unchanged. At the first sample the state's rims
    are the measured ones (`traction_init`), so nothing is flagged."""
    if cp.tc_on == 0.0:
        return m, 0.0, 0.0, 0.0, tc
    ts = cp.ts
    half = 0.5 * cp.axle_length
    wr = m[3] + half * m[4]
    wl = m[3] - half * m[4]
    ar = (wr - tc[_T_RIM]) / ts
    al = (wl - tc[_T_RIM + 1]) / ts
    a1r, a1l = rolling_accel(cp, tc[_T_CMD1], tc[_T_CMD1 + 1])
    a2r, a2l = rolling_accel(cp, tc[_T_CMD2], tc[_T_CMD2 + 1])
    limit = tc[_T_LIMIT]
    sr, s_r, g_r, c_r, ok_r = _wheel(cp, tc, 0, ar, wr, a1r, a2r, limit)
    sl, s_l, g_l, c_l, ok_l = _wheel(cp, tc, 1, al, wl, a1l, a2l, limit)
    if sr or sl:
        onset = 0.0
        if sr:
            onset = max(abs(tc[_T_CMD1]), abs(tc[_T_CMD2]))
        if sl:
            onset = max(onset, abs(tc[_T_CMD1 + 1]), abs(tc[_T_CMD2 + 1]))
        # never below `floor`: the least the robot is assumed to push on any floor it drives on
        limit = max(min(limit, cp.tc_cut * onset), cp.tc_floor * cp.torque_limit)
    else:
        limit = _risen(cp, limit)
    # the identification learns from the samples that rolled, while the rims turn
    ids = tc[16:28]  # _T_ID: numba slices a tuple with literal bounds only
    moving = 5.0 * cp.tc_quantum * ts  # [m/s], ten encoder counts of rim speed per sample
    f = cp.tc_forget
    if not (sr or sl):
        xr = s_r * 0.5 * (a1r + a2r)
        xl = s_l * 0.5 * (a1l + a2l)
        yr = s_r * ar
        yl = s_l * al
        if abs(wr) > moving and abs(xr) > 0.05:
            ids = (f * ids[0] + 1.0, f * ids[1] + xr, f * ids[2] + yr, f * ids[3] + xr * xr,
                   f * ids[4] + xr * yr, f * ids[5] + yr * yr) + ids[6:]
        if abs(wl) > moving and abs(xl) > 0.05:
            ids = ids[:6] + (f * ids[6] + 1.0, f * ids[7] + xl, f * ids[8] + yl, f * ids[9] + xl * xl,
                             f * ids[10] + xl * yl, f * ids[11] + yl * yl)
    delta = tc[_T_MOTION]
    tx = tc[_T_MOTION + 1]
    ty = tc[_T_MOTION + 2]
    moved = tc[_T_MOVED]
    if sr or sl:
        # dead-reckon from the gripping wheel's encoder and the slipping one's rolling response
        # (identified, else nominal) under the torque it applied, at most the learned limit
        tr = max(-limit, min(limit, tc[_T_CMD1]))
        tl = max(-limit, min(limit, tc[_T_CMD1 + 1]))
        pr, pl = rolling_accel(cp, tr, tl)
        if ok_r:
            pr = g_r * pr + s_r * c_r
        if ok_l:
            pl = g_l * pl + s_l * c_l
        er = tc[_T_EST_RIM] + ts * pr if sr else wr
        el = tc[_T_EST_RIM + 1] + ts * pl if sl else wl
        x, y, th, _, _ = odometry_step(tc[_T_POSE], tc[_T_POSE + 1], tc[_T_POSE + 2], er * ts, el * ts,
                                       cp.axle_length)
        # the motion that takes the encoder odometry's pose to this one
        delta, tx, ty = rigid_between(x, y, th, m[0], m[1], m[2])
        moved = 1.0
        seen = (x, y, th, 0.5 * (er + el), (er - el) / cp.axle_length)
        bridged = 1.0
        est_r = er
        est_l = el
    else:
        if moved != 0.0:
            x, y, th = rigid_apply(delta, tx, ty, m[0], m[1], m[2])
            seen = (x, y, th, m[3], m[4])
        else:
            seen = m
        bridged = 0.0
        est_r = wr
        est_l = wl
    tc = (wr, wl, tc[_T_CMD1], tc[_T_CMD1 + 1], tc[_T_CMD2], tc[_T_CMD2 + 1], limit, delta, tx, ty,
          seen[0], seen[1], seen[2], est_r, est_l, moved) + ids
    return seen, 1.0 if sr else 0.0, 1.0 if sl else 0.0, bridged, tc


@jitable
def traction_commit(tc, cmd_r, cmd_l):
    """The traction state after this sample's command (right, left) [N m] was sent."""
    return (tc[0], tc[1], cmd_r, cmd_l, tc[_T_CMD1], tc[_T_CMD1 + 1]) + tc[6:]
