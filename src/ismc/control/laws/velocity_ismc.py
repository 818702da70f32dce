"""Integral sliding mode at the velocity level, on top of the velocity PI (for speed robots).

The design of eq. (26)-(29) one level down (issue 13, item 2): the plant seen by the host is the
kinematic linearization y' = D(q) eta (eq. 11, 14) with the robot's on-board speed loop as the
actuator, eta = (v, omega). What the on-board loop does not deliver - its lag behind the
set-point, the set-point's rounding to 4.5 mm/s, the nominal axle and wheel radii - is a
velocity error delta = eta - eta_c, which reaches the output as D(q) delta: a matched
disturbance d [m/s] at the velocity level. Per output channel, with e = y - y_d and the nominal
correction nu0 = -kp e - ki sigma of `ismc.control.laws.velocity_pi`:

    nu = y_d'(t + h) + nu0 + w,        eta_c = D^-1(q) nu                 (sent as set-points)

(with the PI's sampled forms: the arc's chord inverted, the mid-sample feedforward, the
per-sample gain; `velocity_pi`)
    s  = e + mu,    mu' = -nu0 = kp e + ki sigma,    mu(0) = -e(0)         (so s(0) = 0)
    w  = -M sat(s / phi)    (or -M sign(s))

Then e' = nu0 + w + d + (y_d'(t + h) - y_d'(t)) and s' = e' - nu0 = w + d': s stays at 0 and e
obeys the nominal loop e' = nu0 from t = 0 when M > |d'| (d' = d plus the feedforward's
residual). With ki = 0 that is e' = -kp e: e(t) = e(0) exp(-kp t).

Sampled design (Ts = 0.05 s, the on-board loop as the actuator). Over one sample s moves by
Ts (w + d); inside the layer w = -M s / phi, so s_k+1 = s_k - g s_k-d + Ts d_k with
g = M Ts / phi and d the samples between a set-point and its effect on the measured position:
the 11-ms link, the on-board loop's ~0.11-s ramp lag and the hold make d = 2-3 on koala-speed.
That loop is stable for g < 2 sin(pi / (2 (2 d + 1))) (0.62 at d = 2, 0.45 at d = 3) and has
real roots for g <= d^d / (d + 1)^(d + 1) (0.148, 0.105). We take g = 0.1: M = 0.05 m/s
(the matched disturbance on koala-speed's figure eight after the start is ~0.01-0.02 m/s: the
reference's 0.1 m/s^2 times the ~0.1 s of lag the lead does not remove, the 2 mm/s of rounding
and the axle's 6 %), phi = M Ts / g = 0.025 m. Unlike the acceleration-level laws this one uses
no velocity measurement: s, e and D(q) need only the odometry's position and heading, so the
late, quantized encoder-differenced speed is not in its loop at all.

Anti-windup: on a sample whose set-point is scaled to the speed limit, mu integrates the nominal
correction that was realized, the chord velocity of eta_realized minus y_d'(t + h) and w, so s keeps measuring the
disturbance alone; sigma is held (`velocity_pi`). mu and sigma by forward Euler over Ts.
Reported: s [m], z = nu [m/s] (the output velocity command), gain M [m/s].
"""
from __future__ import annotations

from dataclasses import field
from typing import ClassVar, Literal, NamedTuple

from numba import njit

from ismc.control.laws import velocity_pi as _vpi
from ismc.control.laws.ismc import SAT, SIGN, switching
from ismc.control.laws.pid import integrate_sigma
from ismc.control.linearization import sampled_output_velocity, sampled_velocity_setpoint
from ismc.schema import NonNegative, Positive, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold

OUTPUT = "velocity"
COMMANDS = ("speed",)

#: the sampled sliding loop's gain g = M Ts / phi at the paper's Ts (see the module docstring)
SLIDING_STEP = 0.1
TS = 0.05


@params
class VelocityISMC:
    """Integral sliding mode on the output velocity, on top of a nominal `VelocityPI`.

    gain M [m/s]: the switching term's bound, above the matched velocity disturbance seen at
    the output; switching: "sat" (boundary layer phi [m] on s) or "sign"."""

    CODES: ClassVar[dict] = {"switching": {"sign": SIGN, "sat": SAT}}

    pi: _vpi.VelocityPI = field(default_factory=_vpi.VelocityPI)   # the nominal velocity PI loop
    gain: NonNegative = 0.05                              # M [m/s]
    switching: Literal["sign", "sat"] = "sat"
    boundary_layer: Positive = 0.05 * TS / SLIDING_STEP   # phi [m] = M Ts / g


Params = VelocityISMC
NAMES = {"velocity-ismc": VelocityISMC}


class State(NamedTuple):
    """sigma: the PI's integrals of e [m s]; mu: the integral terms of s [m]."""

    sigma1: float
    sigma2: float
    mu1: float
    mu2: float


@njit(**_JIT)
def init(cp, t, m, r):
    """mu(0) = -e(0), so that s(0) = 0."""
    e1, e2 = _vpi.output_error(cp, m, r)
    return State(0.0, 0.0, -e1, -e2)


@njit(**_JIT)
def _terms(cp, st, m, r):
    nu01, nu02, e1, e2 = _vpi.nominal_nu(cp, st.sigma1, st.sigma2, m, r)
    s1 = e1 + st.mu1
    s2 = e2 + st.mu2
    w1 = -cp.gain * switching(s1, cp.switching, cp.boundary_layer)
    w2 = -cp.gain * switching(s2, cp.switching, cp.boundary_layer)
    return nu01, nu02, w1, w2, s1, s2, e1, e2


@njit(**_JIT)
def update(cp, st, t, m, r):
    """The sample's (v, omega) set-point [m/s, rad/s] and reports (s, the output-velocity
    command, gain) per the protocol of `ismc.control.laws.base` (OUTPUT "velocity")."""
    nu01, nu02, w1, w2, s1, s2, _, _ = _terms(cp, st, m, r)
    f1, f2 = _vpi.feedforward(cp, r)
    nu1 = f1 + nu01 + w1
    nu2 = f2 + nu02 + w2
    v, w = sampled_velocity_setpoint(m[2], nu1, nu2, cp.lookahead, cp.ts)
    return v, w, s1, s2, nu1, nu2, cp.gain


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, vr, wr):
    """The state after the sample (integrals held or fed the realized command when the command
    stage saturated: anti-windup), per the protocol of `ismc.control.laws.base`."""
    nu01, nu02, w1, w2, _, _, e1, e2 = _terms(cp, st, m, r)
    if saturated and cp.anti_windup != 0.0:  # feed mu the nominal correction that was realized
        f1, f2 = _vpi.feedforward(cp, r)
        nr1, nr2 = sampled_output_velocity(m[2], vr, wr, cp.lookahead, cp.ts)
        nu01 = nr1 - f1 - w1
        nu02 = nr2 - f2 - w2
    sig1, sig2 = integrate_sigma(cp, st.sigma1, st.sigma2, e1, e2, saturated)
    return State(sig1, sig2, st.mu1 - cp.ts * nu01, st.mu2 - cp.ts * nu02)
