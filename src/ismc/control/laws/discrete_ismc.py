"""Discrete-time integral sliding mode with a one-step-delayed disturbance estimate.

Designed for the sampled system (Abidi, Xu & Yu, "On the discrete-time integral sliding-mode
control", IEEE Trans. Automatic Control 52(4), 2007). Per output channel, the ISMC's sliding
variable (`ismc.control.laws.ismc`), s_k = c1 e_k + c2 e'_k + mu_k, obeys over one sample, for
a matched disturbance d and z1 held,

    s_{k+1} = s_k + c2 Ts (z1_k + d_k),      d_k the disturbance averaged over [t_k, t_k+1).

d_k is unknown at t_k, but the one of the sample before is known from what s did:

    d_hat_{k-1} = (s_k - s_{k-1}) / (c2 Ts) - z1_{k-1}                 (clipped to +-d_bound),
    D_k = (1 - alpha) D_{k-1} + alpha d_hat_{k-1}                       (alpha = 1: Abidi's law),
    z1_k = -D_k - (1 - rho) s_k / (c2 Ts),        z = z0 + z1.

With alpha = 1, s_{k+1} = rho s_k + c2 Ts (d_k - d_{k-1}): since d_k - d_{k-1} = O(Ts), s and
the error band are O(Ts^2), where a switching law's are O(Ts) (the ISMC's boundary layer moves s
by c2 M Ts per sample). alpha < 1 low-passes the estimate (a first-order disturbance observer)
for robustness to lag and latency; the band stays O(Ts^2) for alpha, rho fixed (the estimate's
lag is Ts (1 - alpha) / alpha, so d - D = O(Ts)). Constant disturbances are cancelled exactly.

Anti-windup: while the command saturates, the estimate D and the PID's integral are held (the
interval's s then measures the missing torque, not d), and mu is fed the realized z0 as in the
ISMC; after a saturated sample the next difference is skipped. ``reset_on_unsaturate``
re-initializes mu so that s = 0 at the sample after a saturated one.

Gains (`ismc.control.design.design` for `koala_lab_bounds()`: mass 2.52-5.04 kg, Coulomb
0-0.1 N m per wheel, torque lag 0-50 ms, latency 0-20 ms, Ts = 0.05 s): (alpha, rho) the pair on
a grid with the largest integral gain alpha (1 - rho) / (c2 Ts^2) whose sampled closed loop
(nominal PID + this law, exact ZOH discretization with the lag and latency) keeps the damping
rule at every corner of the bounds; d_bound = 1.25 d_max, the matched-disturbance bound.
"""
from __future__ import annotations

from dataclasses import field
from typing import Annotated, NamedTuple

from numba import njit

from ismc.control.laws import ismc as _ismc
from ismc.control.laws import pid as _pid
from ismc.control.laws.base import NAN
from ismc.control.linearization import pseudo_acceleration
from ismc.schema import Allowed, Field, Finite, Positive, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold


@params
class DiscreteISMC:
    """Discrete ISMC: z1_k = -D_k - (1 - rho) s_k / (c2 Ts), D the filtered one-step-delayed
    disturbance estimate.

    c1 [1/s], c2 [-]: the sliding variable; alpha in (0, 1] [-]: the estimate's filter weight
    (1: Abidi's plain estimate); rho in [0, 1) [-]: the pole of s without disturbance;
    estimate_bound [m/s^2]: |d_hat| is clipped to it. reset_on_unsaturate: s = 0 after a
    saturated sample."""

    pid: _pid.PID = field(default_factory=_pid.PID)   # the nominal PID loop z0 the sliding mode builds on
    c1: Finite = 1.0                                                          # [1/s]
    c2: Positive = 1.0                                                        # [-]
    alpha: Annotated[float, Field(gt=0, le=1), Allowed("in (0, 1]")] = 0.04   # [-]
    rho: Annotated[float, Field(ge=0, lt=1), Allowed("in [0, 1)")] = 0.96     # [-]
    estimate_bound: Positive = 3.220                                          # [m/s^2]
    reset_on_unsaturate: bool = True


Params = DiscreteISMC
# the defaults above are design(koala_lab_bounds()) (tests/test_laws_sliding.py checks them)
NAMES = {"discrete-ismc": DiscreteISMC}


class State(NamedTuple):
    """sigma [m s], mu [m/s] per channel; D: the disturbance estimates [m/s^2]; s_prev [m/s],
    z1_prev [m/s^2]: the previous sample's s and z1; valid: 1.0 when the previous sample can
    give an estimate (not the first, not saturated); sat_prev: 1.0 after a saturated sample."""

    sigma1: float
    sigma2: float
    mu1: float
    mu2: float
    d1: float
    d2: float
    s_prev1: float
    s_prev2: float
    z1_prev1: float
    z1_prev2: float
    valid: float
    sat_prev: float


@njit(**_JIT)
def _estimate(cp, d_old, s, s_prev, z1_prev, valid):
    """D_k from D_{k-1} and the interval [t_{k-1}, t_k): held when that interval is not valid."""
    if valid == 0.0:
        return d_old
    d_hat = (s - s_prev) / (cp.c2 * cp.ts) - z1_prev
    d_hat = min(max(d_hat, -cp.estimate_bound), cp.estimate_bound)
    return (1.0 - cp.alpha) * d_old + cp.alpha * d_hat


@njit(**_JIT)
def _terms(cp, st, m, r):
    z01, z02, s1, s2, mu1, mu2, e1, e2, de1, de2 = _ismc.sliding_terms(
        cp, st.sigma1, st.sigma2, st.mu1, st.mu2, st.sat_prev, m, r)
    d1 = _estimate(cp, st.d1, s1, st.s_prev1, st.z1_prev1, st.valid)
    d2 = _estimate(cp, st.d2, s2, st.s_prev2, st.z1_prev2, st.valid)
    g = (1.0 - cp.rho) / (cp.c2 * cp.ts)
    z11 = -d1 - g * s1
    z12 = -d2 - g * s2
    return z01, z02, z11, z12, s1, s2, mu1, mu2, e1, e2, de1, de2, d1, d2


@njit(**_JIT)
def init(cp, t, m, r):
    """mu(0) so that s(0) = 0; no estimate yet."""
    mu1, mu2 = _ismc.initial_mu(cp, m, r)
    return State(0.0, 0.0, mu1, mu2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(**_JIT)
def update(cp, st, t, m, r):
    """The sample's pseudo-acceleration u [m/s^2, rad/s^2] and reports (s, z, gain), as the
    protocol of `ismc.control.laws.base` says; the state advances in `commit`."""
    z01, z02, z11, z12, s1, s2, _, _, _, _, _, _, _, _ = _terms(cp, st, m, r)
    zc1 = z01 + z11
    zc2 = z02 + z12
    u1, u2 = pseudo_acceleration(m[2], m[3], m[4], zc1, zc2, cp.lookahead)
    return u1, u2, s1, s2, zc1, zc2, NAN  # no switching gain


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, ur, wr):
    """The state after the sample (integrals held or fed the realized command when the command
    stage saturated: anti-windup), per the protocol of `ismc.control.laws.base`."""
    z01, z02, z11, z12, s1, s2, mu1, mu2, e1, e2, de1, de2, d1, d2 = _terms(cp, st, m, r)
    sig1, sig2 = _pid.integrate_sigma(cp, st.sigma1, st.sigma2, e1, e2, saturated)
    mu1, mu2 = _ismc.advance_mu(cp, mu1, mu2, de1, de2, z01, z02, z11, z12, m, r, saturated, ur, wr)
    held = saturated and cp.anti_windup != 0.0
    if held:  # the estimate must not learn the torque the actuator could not give
        d1 = st.d1
        d2 = st.d2
    return State(sig1, sig2, mu1, mu2, d1, d2, s1, s2, z11, z12, 0.0 if held else 1.0,
                 1.0 if saturated else 0.0)
