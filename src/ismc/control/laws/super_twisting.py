"""Super-twisting (second-order sliding mode) on the ISMC's sliding variable.

Per output channel, with e = y - y_d, the nominal PID's z0 (`ismc.control.laws.pid`) and the
ISMC's integral sliding variable (`ismc.control.laws.ismc`, eq. 26-27 with docs/paper-notes.md, items 2-3):

    s  = c1 e + c2 e' + mu,       mu' = -(c1 e' + c2 (z0 - y_d'')),   mu(0) = -(c1 e(0) + c2 e'(0)),
    z  = z0 + z1,                 z1 = -k1 |s|^(1/2) sign(s) + w,     w' = -k2 sign(s),   w(0) = 0.

Levant's super-twisting algorithm (A. Levant, "Sliding order and sliding accuracy in sliding mode
control", Int. J. Control 58(6), 1993; gains as in Levant 1998, "Robust exact differentiation via
sliding mode technique", Automatica 34(3)). Since s' = c2 (z1 + d) for a matched disturbance d
with |d'| <= C, k2 > C and k1 large enough make s = s' = 0 in finite time: the integral w
converges to -d, so z1 cancels d with a *continuous* command (the discontinuity is integrated,
no boundary layer), and the error obeys the ideal loop e'' = z0 - y_d''. In sampled time the
accuracy is |s| = O(Ts^2), |s'| = O(Ts) (Levant 1993). Sampling: w_{k+1} = w_k - Ts k2 sign(s_k).

Anti-windup: while the command saturates, w is held (it would otherwise integrate the
acceleration the actuator cannot give) and mu is fed the realized z0 as in the ISMC, so s keeps
measuring the disturbance alone. ``reset_on_unsaturate`` re-initializes mu so that s = 0 at the
sample after a saturated one (see `ismc.control.laws.ismc`).

Gains (`ismc.control.design`): k2 = 1.1 C / gamma_min and k1 = 1.5 sqrt(C / gamma_min) (Levant's
rule, with the plant's gain uncertainty gamma_min), C the declared bound on the disturbance's
rate at the output (friction turning with the heading, the gain error on the jerk) floored by
what the sampled loop needs, for the koala-lab campaign bounds (mass 2.52-5.04 kg, Coulomb
0-0.1 N m per wheel, torque lag 0-50 ms, latency 0-20 ms, Ts = 0.05 s). c1 = 1 1/s, c2 = 1 as in
the paper's ISMC.
"""
from __future__ import annotations

from dataclasses import field
from typing import NamedTuple

import numpy as np
from numba import njit

from ismc.control.laws import ismc as _ismc
from ismc.control.laws import pid as _pid
from ismc.control.laws.base import NAN
from ismc.control.linearization import pseudo_acceleration
from ismc.schema import Finite, NonNegative, Positive, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold


@params
class SuperTwisting:
    """Super-twisting on the integral sliding variable s = c1 e + c2 e' + mu.

    c1 [1/s], c2 [-]: the sliding variable (as the ISMC's). k1 [m^(1/2) s^(-3/2)]: the gain of
    the |s|^(1/2) term; k2 [m/s^3]: the rate of the integral term w, which must exceed the
    disturbance's rate bound. reset_on_unsaturate: s = 0 after a saturated sample."""

    pid: _pid.PID = field(default_factory=_pid.PID)   # the nominal PID loop z0 the sliding mode builds on
    c1: Finite = 1.0          # [1/s]
    c2: Positive = 1.0        # [-]
    k1: NonNegative = 1.5     # [m^(1/2) s^(-3/2)]
    k2: NonNegative = 1.1     # [m/s^3]
    reset_on_unsaturate: bool = True


Params = SuperTwisting


def _default() -> SuperTwisting:
    # design(koala_lab_bounds()).k1, .k2 (ismc.control.design; tests/test_laws_sliding.py
    # checks these literals against the rule): C = 1.63 m/s^3, gamma_min = 0.767
    return SuperTwisting(k1=2.187, k2=2.339)


NAMES = {"super-twisting": _default}


class State(NamedTuple):
    """sigma: the PID's integrals of e [m s]; mu: the integral terms of s [m/s]; w: the
    super-twisting integrals [m/s^2]; sat_prev: 1.0 after a saturated sample."""

    sigma1: float
    sigma2: float
    mu1: float
    mu2: float
    w1: float
    w2: float
    sat_prev: float


@njit(**_JIT)
def _sign(s):
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    return 0.0


@njit(**_JIT)
def _terms(cp, st, m, r):
    z01, z02, s1, s2, mu1, mu2, e1, e2, de1, de2 = _ismc.sliding_terms(
        cp, st.sigma1, st.sigma2, st.mu1, st.mu2, st.sat_prev, m, r)
    z11 = -cp.k1 * np.sqrt(abs(s1)) * _sign(s1) + st.w1
    z12 = -cp.k1 * np.sqrt(abs(s2)) * _sign(s2) + st.w2
    return z01, z02, z11, z12, s1, s2, mu1, mu2, de1, de2, e1, e2


@njit(**_JIT)
def init(cp, t, m, r):
    """mu(0) so that s(0) = 0; w(0) = 0."""
    mu1, mu2 = _ismc.initial_mu(cp, m, r)
    return State(0.0, 0.0, mu1, mu2, 0.0, 0.0, 0.0)


@njit(**_JIT)
def update(cp, st, t, m, r):
    """The sample's pseudo-acceleration u [m/s^2, rad/s^2] and reports (s, z, gain), as the
    protocol of `ismc.control.laws.base` says; the state advances in `commit`."""
    z01, z02, z11, z12, s1, s2, _, _, _, _, _, _ = _terms(cp, st, m, r)
    zc1 = z01 + z11
    zc2 = z02 + z12
    u1, u2 = pseudo_acceleration(m[2], m[3], m[4], zc1, zc2, cp.lookahead)
    return u1, u2, s1, s2, zc1, zc2, NAN  # no switching gain in m/s^2


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, ur, wr):
    """The state after the sample (integrals held or fed the realized command when the command
    stage saturated: anti-windup), per the protocol of `ismc.control.laws.base`."""
    z01, z02, z11, z12, s1, s2, mu1, mu2, de1, de2, e1, e2 = _terms(cp, st, m, r)
    sig1, sig2 = _pid.integrate_sigma(cp, st.sigma1, st.sigma2, e1, e2, saturated)
    mu1, mu2 = _ismc.advance_mu(cp, mu1, mu2, de1, de2, z01, z02, z11, z12, m, r, saturated, ur, wr)
    if saturated and cp.anti_windup != 0.0:  # hold w: it must not integrate what cannot be given
        w1 = st.w1
        w2 = st.w2
    else:
        w1 = st.w1 - cp.ts * cp.k2 * _sign(s1)
        w2 = st.w2 - cp.ts * cp.k2 * _sign(s2)
    return State(sig1, sig2, mu1, mu2, w1, w2, 1.0 if saturated else 0.0)
