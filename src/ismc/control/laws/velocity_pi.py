"""PI at the velocity level: the nominal law for a robot that takes speed set-points.

The output y = h(q) (eq. 14) obeys, kinematically, y' = D(q) eta with eta = (v, omega) and D the
decoupling matrix of eq. (11) (det D = L). A robot whose on-board loop tracks (v, omega)
set-points is, seen from the host, this first-order system with the on-board loop as its
actuator. Per output channel, with e = y - y_d:

    nu0 = -kp e - ki sigma,     sigma' = e,
    nu  = y_d'(t + h) + nu0,    h = Ts/2 + T_lead  (feedforward: see below),
    eta_c = D^-1(q) nu                                                       (sent as set-points)

so that with eta = eta_c the error obeys e' = -kp e - ki sigma: e'' + kp e' + ki e = 0 (in
continuous time; the sampled form the law computes is below).

Plug-in (the choice this module and `velocity_ismc` make; `ismc.control.command`): ``update``
returns the velocity set-point eta_c itself, not a pseudo-acceleration, and the module says so
(``OUTPUT = "velocity"``). The controller then uses the kernel's third command stage
(`Controller.command_mode` 2, `CMD_VELOCITY` in `simulation/kernel/flags.py`): eta_c becomes
rim speeds scaled to the speed limit, and ``commit`` receives the realized (v, omega). The other
way, returning u = (eta_c - w*) / (Ts + T) so that the existing speed stage lands on eta_c, keeps
the protocol but makes the law invert the stage's integrator exactly: it would need the stage's
anchor, its lead and its previous set-point (command state the law does not see), land on eta_c
only up to rounding, and read its anti-windup signal back through the same inversion. A law
whose output is a velocity is clearer as one. The mode is derived from the law, not chosen in
the Controller, so a velocity law cannot be paired with the wrong stage; ``COMMANDS =
("speed",)``: on a torque robot the Controller refuses it with a one-line ParameterError (a
torque plant has no velocity actuator to give the set-point to).

Gains: kp = 9.17 / 10.59 = 0.866 1/s, ki = 0.72 / 10.59 = 0.068 1/s^2, the paper's PID (section 6)
with its derivative gain divided out (kd e' = -kp e - ki sigma, the PID's loop once its fast
velocity loop, here the on-board loop's job, has settled). The PID's characteristic polynomial
s^3 + 10.59 s^2 + 9.17 s + 0.72 has roots -0.0872, -0.856 and -9.65 1/s; s^2 + kp s + ki has
-0.0873 and -0.779: the same slow root (to 0.1 %), so the same tail after 40 s, and a middle
root 9 % slower. This is the paper's nominal loop one level down.

Sampling (Ts = 0.05 s), designed so that an ideal speed actuator gives the continuous loop's
closed form at the samples. The set-point is held over [t_k, t_k+1):

- the output point then runs an arc whose chord is Ts sinc(omega Ts/2) D(theta + omega Ts/2)
  eta, not Ts D(theta) eta (a bias of ~omega Ts/2 of the speed, 1e-4 m per sample on the eight);
  the law inverts the chord (`linearization.sampled_velocity_setpoint`), so the output moves
  by exactly Ts nu over the sample;
- the feedforward is the reference's mean velocity over the coming sample, y_d'(t_k + Ts/2) ~
  y_d' + (Ts/2) y_d'' (the reference's own derivatives, exact to O(Ts^2) in its third one);
- the proportional gain applied per sample is kp_s = (1 - exp(-kp Ts)) / Ts, so that with
  ki = 0 the sampled loop e_k+1 = (1 - kp_s Ts) e_k = exp(-kp Ts) e_k is the closed form
  e(t) = e(0) exp(-kp t) of e' = -kp e at every sample (kp_s = 0.848 for kp = 0.866 1/s). On a speed robot the on-board loop
follows a ramp set-point T = ``speed_lead`` [s] late (`SpeedInterface.ramp_lag`, set by
`ismc.experiments.scenarios.speed_path`); leading the feedforward by T too (``lead``) removes
that known part of its lag. kp Ts = 0.043: far inside the sampled loop's stability range even
with the ~3 samples of delay of the on-board loop, latency and hold (e_k+1 = e_k - kp Ts e_k-d
is stable for kp Ts < 2 sin(pi / (2 (2 d + 1))) = 0.45 at d = 3).

Anti-windup by conditional integration: sigma is held on a sample whose set-point is scaled.
sigma is integrated by forward Euler, sigma_k+1 = sigma_k + Ts e_k. Reported: z = nu, the output
velocity command [m/s] (the acceleration-level laws report y'' there).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ismc.control.laws.base import NAN
from ismc.control.laws.pid import integrate_sigma
from ismc.control.linearization import output, sampled_velocity_setpoint
from ismc.schema import NonNegative, Positive, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold

#: the paper's PID gains (section 6), from which the velocity-level gains are derived
PAPER_KP, PAPER_KI, PAPER_KD = 9.17, 0.72, 10.59

OUTPUT = "velocity"
COMMANDS = ("speed",)


@params
class VelocityPI:
    """PI on each output channel at the velocity level: kp [1/s], ki [1/s^2]; anti_windup holds
    the integral while the set-point is scaled; lead feeds the reference velocity forward at
    t + Ts/2 + speed_lead (else at t)."""

    kp: Positive = PAPER_KP / PAPER_KD
    ki: NonNegative = PAPER_KI / PAPER_KD
    anti_windup: bool = True
    lead: bool = True


Params = VelocityPI
NAMES = {"velocity-pi": VelocityPI}


class State(NamedTuple):
    """sigma: the integrals of e per channel [m s]."""

    sigma1: float
    sigma2: float


@njit(**_JIT)
def output_error(cp, m, r):
    """(e1, e2) [m]: the output point's position error (no velocity is needed at this level)."""
    y1, y2 = output(m[0], m[1], m[2], cp.lookahead)
    return y1 - r[0], y2 - r[1]


@njit(**_JIT)
def feedforward(cp, r):
    """The reference velocity at the middle of the coming sample, led by the on-board loop's
    ramp lag [m/s]: y_d' + (Ts/2 + T) y_d'' (y_d' alone when lead is off)."""
    if cp.lead == 0.0:
        return r[2], r[3]
    h = 0.5 * cp.ts + cp.speed_lead
    return r[2] + h * r[4], r[3] + h * r[5]


@njit(**_JIT)
def sampled_gain(cp):
    """kp_s = (1 - exp(-kp Ts)) / Ts [1/s]: the per-sample gain whose decay is exp(-kp Ts)."""
    return -np.expm1(-cp.kp * cp.ts) / cp.ts


@njit(**_JIT)
def nominal_nu(cp, sigma1, sigma2, m, r):
    """(nu01, nu02, e1, e2): the PI's output-velocity correction [m/s] and the errors [m]."""
    e1, e2 = output_error(cp, m, r)
    k = sampled_gain(cp)
    return -k * e1 - cp.ki * sigma1, -k * e2 - cp.ki * sigma2, e1, e2


@njit(**_JIT)
def init(cp, t, m, r):
    """Both integrals of the output error at 0."""
    return State(0.0, 0.0)


@njit(**_JIT)
def update(cp, st, t, m, r):
    """The sample's (v, omega) set-point [m/s, rad/s] and reports (NaN s, the output-velocity
    command nu, NaN gain) per the protocol of `ismc.control.laws.base` (OUTPUT "velocity")."""
    nu01, nu02, _, _ = nominal_nu(cp, st.sigma1, st.sigma2, m, r)
    f1, f2 = feedforward(cp, r)
    nu1 = f1 + nu01
    nu2 = f2 + nu02
    v, w = sampled_velocity_setpoint(m[2], nu1, nu2, cp.lookahead, cp.ts)
    return v, w, NAN, NAN, nu1, nu2, NAN


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, vr, wr):
    """The state after the sample (integrals held or fed the realized command when the command
    stage saturated: anti-windup), per the protocol of `ismc.control.laws.base`."""
    e1, e2 = output_error(cp, m, r)
    s1, s2 = integrate_sigma(cp, st.sigma1, st.sigma2, e1, e2, saturated)
    return State(s1, s2)
