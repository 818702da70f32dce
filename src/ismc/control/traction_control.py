"""Traction control on the controller's side: slip detected from the encoders, the torque cut
back below the level the slip began at (a limit learned online), and odometry bridged over the
samples a wheel slipped.

Everything here uses only what the robot's computer has: the measurement (x, y, theta, v,
omega) that its encoder odometry reports, its own past commands, and its nominal model. It
knows nothing of the floor.

**Detection.** The measured (v, omega) of sample k are encoder increments over the last
sample, so the rims' speeds are w = v +- (D/2) omega and their mean accelerations
a = (w_k - w_k-1) / Ts. A wheel that rolls cannot accelerate its rim faster than the torque
drives the body: in the nominal rolling model with the drive train's inertia J at each wheel,

    (m + 2 J / R^2) v' = (tau_r + tau_l) / R,    (I + 2 J (D/2)^2 / R^2) omega' = (D/2) (tau_r - tau_l) / R,

and the rim's rolling acceleration is a_roll = v' +- (D/2) omega'. The torque that acted over
the last sample is one of the last two commands (the command latency and the motor's lag smear
them), so the bound is the larger a_roll of the two, in the direction it drives. Wheel i is
flagged slipping when its rim outruns that bound,

    s a_i > (1 + margin) s a_roll_i + a_q,      s = sign of the driving bound,

while the rim turns the way the torque drives (a braking wheel is not tested: friction the
nominal model does not know decelerates a rolling robot too). a_q = 2 (2 pi R / ppr) / Ts^2 is
two encoder counts of rim speed change in a sample (the measured speeds are count
differences); `margin` is the nominal model's own uncertainty: a rolling robot lighter than the
model, or with smaller wheels, accelerates faster than it predicts (1.0: up to twice; the
robots ismc's campaigns draw are 0.7 to 1.4 times the nominal mass). Nothing of the floor
enters the threshold.

**Traction control.** At a detection the learned limit is set to `cut` times the torque the
slip began at (the larger of the last two commands on the slipping wheel); both wheels are then
scaled by one factor to keep within it (the command stage's own scaling, so the direction of
the acceleration is kept), and the command counts as saturated, so the law holds or feeds its
integral terms exactly as under saturation. Each sample without slip the limit rises back
toward the driver's limit with time constant `recovery` [s]; within 0.1 % it returns to that limit exactly, so a
run in which nothing slips gives the commands it gave without traction control, bit for bit.

**Bridged odometry.** While a wheel slips its encoder counts rim travel the body did not make.
Over those samples the controller dead-reckons its pose from the wheel that grips (its encoder)
and, for the slipping one, the nominal rolling model under the torque it applied (at most the
learned limit): the rim speed of the last sample plus Ts times its rolling acceleration. After
the slip, the encoder odometry goes on from the wrong pose by a rigid motion of the plane (an
odometry integrates the same increments from any start), so the controller keeps that motion,
(delta, t), and reports the measured pose moved by it: theta + delta, R(delta) (x, y) + t. While
nothing has slipped the motion is the identity and the measurement passes unchanged.
"""
from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np

from ismc._jit import jitable
from ismc.schema import Allowed, Field, NonNegative, Positive, params

__all__ = ["TractionControl", "N_TRACTION", "TRACTION_LIMIT", "traction_init", "traction_observe", "traction_commit",
           "rolling_accel", "rigid_apply"]

Cut = Annotated[float, Field(gt=0, le=1), Allowed("in (0, 1]")]

#: Width of the traction state carried in the controller's command state, in this order:
#: previous rim speeds (2), the last two commands (4), the learned limit, the rigid motion
#: (delta, tx, ty), the estimated pose (x, y, theta) and rim speeds (2) of the last sample, and
#: whether the motion is not the identity.
N_TRACTION = 16
_T_RIM, _T_CMD1, _T_CMD2, _T_LIMIT, _T_MOTION, _T_POSE, _T_EST_RIM, _T_MOVED = 0, 2, 4, 6, 7, 10, 13, 15
#: Where the learned limit [N m] is in the traction state (inf for a controller without a torque limit).
TRACTION_LIMIT = _T_LIMIT


@params
class TractionControl:
    """Slip detection, traction control and bridged odometry (module docstring for the method).

    mode: "off" (default: the commands and measurements pass unchanged) or "on" (docs/traction.md
    says why it is not on by default: on the Koala the start's slip is not observable this way); wheel_inertia J [kg m^2]: one side's drive train seen at its wheel (rotor inertia
    times the gear ratio squared, plus the wheels; the Koala's is about 1e-3), part of the
    robot's nominal model, not of the floor; encoder_ppr [pulses per wheel turn]; margin [-]:
    how much faster than the nominal model a rolling robot may accelerate its rims; cut [-]: the
    learned limit as a fraction of the torque a slip began at; recovery [s]: the time constant
    with which the limit rises back to the driver's limit."""

    mode: Literal["on", "off"] = "off"
    wheel_inertia: NonNegative = 1e-3      # J [kg m^2]
    encoder_ppr: Positive = 5850.0          # [pulses / turn]
    margin: NonNegative = 1.0               # [-]
    cut: Cut = 0.8                          # [-]
    recovery: Positive = 2.0                # [s]

    @property
    def enabled(self) -> bool:
        return self.mode == "on"

    def record_fields(self, ts: float, wheel_radius: float) -> dict[str, float]:
        """The controller record's tc_* fields for sample period ts [s] and nominal radius [m]."""
        quantum = 2.0 * (2.0 * math.pi * wheel_radius / self.encoder_ppr) / (ts * ts)
        return {"tc_on": 1.0 if self.enabled else 0.0, "tc_inertia": self.wheel_inertia,
                "tc_margin": self.margin, "tc_quantum": quantum, "tc_cut": self.cut,
                "tc_rise": min(1.0, ts / self.recovery)}


#: The controller record's traction-control fields, after the law's (`record_fields`).
TC_FIELDS = ("tc_on", "tc_inertia", "tc_margin", "tc_quantum", "tc_cut", "tc_rise")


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
def traction_init(cp, m):
    """The traction state at the first sample: rims at the measured velocity, no command yet,
    the learned limit at the driver's, the identity motion."""
    half = 0.5 * cp.axle_length
    wr = m[3] + half * m[4]
    wl = m[3] - half * m[4]
    return (wr, wl, 0.0, 0.0, 0.0, 0.0, cp.torque_limit, 0.0, 0.0, 0.0, m[0], m[1], m[2], wr, wl, 0.0)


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
    sr = _slipping(ar, wr, a1r, a2r, cp.tc_margin, cp.tc_quantum)
    sl = _slipping(al, wl, a1l, a2l, cp.tc_margin, cp.tc_quantum)
    limit = tc[_T_LIMIT]
    if sr or sl:
        onset = 0.0
        if sr:
            onset = max(abs(tc[_T_CMD1]), abs(tc[_T_CMD2]))
        if sl:
            onset = max(onset, abs(tc[_T_CMD1 + 1]), abs(tc[_T_CMD2 + 1]))
        limit = min(limit, cp.tc_cut * onset)
    elif limit < cp.torque_limit:  # rises back; exactly the driver's limit once within 0.1 % of it
        limit = limit + cp.tc_rise * (cp.torque_limit - limit) if np.isfinite(cp.torque_limit) else limit * (1.0 + cp.tc_rise)
        if limit >= cp.torque_limit * (1.0 - 1e-3):
            limit = cp.torque_limit
    delta = tc[_T_MOTION]
    tx = tc[_T_MOTION + 1]
    ty = tc[_T_MOTION + 2]
    moved = tc[_T_MOVED]
    if sr or sl:
        # dead-reckon from the gripping wheel's encoder and the slipping one's rolling model
        # under the torque it applied, at most the learned limit
        tr = max(-limit, min(limit, tc[_T_CMD1]))
        tl = max(-limit, min(limit, tc[_T_CMD1 + 1]))
        pr, pl = rolling_accel(cp, tr, tl)
        er = tc[_T_EST_RIM] + ts * pr if sr else wr
        el = tc[_T_EST_RIM + 1] + ts * pl if sl else wl
        v = 0.5 * (er + el)
        w = (er - el) / cp.axle_length
        th0 = tc[_T_POSE + 2]
        ds = v * ts
        dth = w * ts
        mid = th0 + 0.5 * dth
        x = tc[_T_POSE] + ds * math.cos(mid)
        y = tc[_T_POSE + 1] + ds * math.sin(mid)
        th = th0 + dth
        # the motion that takes the encoder odometry's pose to this one
        delta = th - m[2]
        c = math.cos(delta)
        s = math.sin(delta)
        tx = x - (c * m[0] - s * m[1])
        ty = y - (s * m[0] + c * m[1])
        moved = 1.0
        seen = (x, y, th, v, w)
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
          seen[0], seen[1], seen[2], est_r, est_l, moved)
    return seen, 1.0 if sr else 0.0, 1.0 if sl else 0.0, bridged, tc


@jitable
def traction_commit(tc, cmd_r, cmd_l):
    """The traction state after this sample's command (right, left) [N m] was sent."""
    return (tc[0], tc[1], cmd_r, cmd_l, tc[_T_CMD1], tc[_T_CMD1 + 1], tc[6], tc[7], tc[8], tc[9],
            tc[10], tc[11], tc[12], tc[13], tc[14], tc[15])
