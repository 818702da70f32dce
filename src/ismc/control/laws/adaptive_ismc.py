"""Integral sliding mode with an adaptive switching gain M(t) (Plestan et al. 2010).

Per output channel, the ISMC's sliding variable and integral term (`ismc.control.laws.ismc`):

    s  = c1 e + c2 e' + mu,     mu' = -(c1 e' + c2 (z0 - y_d'')),     mu(0) = -(c1 e(0) + c2 e'(0)),
    z  = z0 + z1,               z1 = -M sat(s / phi),

with one gain M(t) for both channels, adapted by Plestan, Shtessel, Brégeault & Poznyak,
"New methodologies for adaptive sliding mode control", Int. J. Control 83(9), 2010:

    M' = gamma_a |s| sign(|s| - eps)     (|s| = max of both channels),   M in [M_min, M_max],

so M grows while |s| is outside the band eps and decays inside it: M need not be known in
advance, only bounded. One change, for the sampled boundary-layer law: inside the band the
decay rate is gamma_a eps (not gamma_a |s|), since with a boundary layer s goes to zero
smoothly and Plestan's decay gamma_a |s| would then stop, leaving M high after the disturbance
has gone. Sampled by forward Euler, M_{k+1} = clip(M_k + Ts M'_k, M_min, M_max), M(0) = M_min.
With phi fixed, M / phi is the loop gain inside the layer; M settles where |s| = phi |d| / M =
eps, i.e. M = phi |d| / eps. The gain is reported through update's ``gain`` output.

Anti-windup: while the command saturates, M and the PID's integral are held, and mu is fed the
realized z0 as in the ISMC; ``reset_on_unsaturate`` re-initializes mu so that s = 0 at the
sample after a saturated one.

Gains (`ismc.control.design.design` for `koala_lab_bounds()`: mass 2.52-5.04 kg, Coulomb 0-0.1
N m per wheel, torque lag 0-50 ms, latency 0-20 ms, Ts = 0.05 s): M_max = 1.25 d_max (the
matched-disturbance bound d_max = 2.58 m/s^2), phi = c2 M_max / lambda_max with lambda_max the
largest loop gain the sampled loop's damping rule admits, M_min = 1.25 x the disturbance of the
nominal friction level (0.035 N m), eps = phi / 4, and gamma_a so that M climbs from M_min to
M_max in 1 s with |s| = 2 eps.
"""
from __future__ import annotations

from dataclasses import field
from typing import NamedTuple

from numba import njit

from ismc.control.laws import ismc as _ismc
from ismc.control.laws import pid as _pid
from ismc.control.linearization import pseudo_acceleration
from ismc.schema import Finite, Positive, field_error, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold


@params
class AdaptiveISMC:
    """ISMC whose switching gain M(t) [m/s^2] adapts inside [gain_min, gain_max].

    c1 [1/s], c2 [-]: the sliding variable; boundary_layer phi [m/s]; band eps [m/s]: |s| above
    it raises M; adapt_rate gamma_a [(m/s^2) / (m/s) / s]; gain_min, gain_max [m/s^2]: floor
    (and start) and bound of M. reset_on_unsaturate: s = 0 after a saturated sample."""

    pid: _pid.PID = field(default_factory=_pid.PID)   # the nominal PID loop z0 the sliding mode builds on
    c1: Finite = 1.0                # [1/s]
    c2: Positive = 1.0              # [-]
    boundary_layer: Positive = 1.517  # phi [m/s]
    band: Positive = 0.379          # eps [m/s]
    adapt_rate: Positive = 2.526    # gamma_a
    gain_min: Positive = 1.305      # [m/s^2]
    gain_max: Positive = 3.220      # [m/s^2]
    reset_on_unsaturate: bool = True

    def __post_init__(self):
        if self.gain_max < self.gain_min:
            raise field_error(self, "gain_max", f"must be >= gain_min = {self.gain_min:g}, got {self.gain_max:g}")


Params = AdaptiveISMC
# the defaults above are design(koala_lab_bounds()) (tests/test_laws_sliding.py checks them)
NAMES = {"adaptive-ismc": AdaptiveISMC}


class State(NamedTuple):
    """sigma: the PID's integrals [m s]; mu: the integral terms of s [m/s]; gain: M [m/s^2];
    sat_prev: 1.0 after a saturated sample."""

    sigma1: float
    sigma2: float
    mu1: float
    mu2: float
    gain: float
    sat_prev: float


@njit(**_JIT)
def _terms(cp, st, m, r):
    z01, z02, s1, s2, mu1, mu2, e1, e2, de1, de2 = _ismc.sliding_terms(
        cp, st.sigma1, st.sigma2, st.mu1, st.mu2, st.sat_prev, m, r)
    z11 = -st.gain * _ismc.switching(s1, _ismc.SAT, cp.boundary_layer)
    z12 = -st.gain * _ismc.switching(s2, _ismc.SAT, cp.boundary_layer)
    return z01, z02, z11, z12, s1, s2, mu1, mu2, e1, e2, de1, de2


@njit(**_JIT)
def adapt(cp, gain, s_abs):
    """M after one sample: up at gamma_a |s| outside the band, down at gamma_a eps inside,
    clipped to [gain_min, gain_max]."""
    if s_abs > cp.band:
        rate = cp.adapt_rate * s_abs
    else:
        rate = -cp.adapt_rate * cp.band
    return min(max(gain + cp.ts * rate, cp.gain_min), cp.gain_max)


@njit(**_JIT)
def init(cp, t, m, r):
    """mu(0) so that s(0) = 0; M(0) = gain_min."""
    mu1, mu2 = _ismc.initial_mu(cp, m, r)
    return State(0.0, 0.0, mu1, mu2, cp.gain_min, 0.0)


@njit(**_JIT)
def update(cp, st, t, m, r):
    """The sample's pseudo-acceleration u [m/s^2, rad/s^2] and reports (s, z, gain), as the
    protocol of `ismc.control.laws.base` says; the state advances in `commit`."""
    z01, z02, z11, z12, s1, s2, _, _, _, _, _, _ = _terms(cp, st, m, r)
    zc1 = z01 + z11
    zc2 = z02 + z12
    u1, u2 = pseudo_acceleration(m[2], m[3], m[4], zc1, zc2, cp.lookahead)
    return u1, u2, s1, s2, zc1, zc2, st.gain


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, ur, wr):
    """The state after the sample (integrals held or fed the realized command when the command
    stage saturated: anti-windup), per the protocol of `ismc.control.laws.base`."""
    z01, z02, z11, z12, s1, s2, mu1, mu2, e1, e2, de1, de2 = _terms(cp, st, m, r)
    sig1, sig2 = _pid.integrate_sigma(cp, st.sigma1, st.sigma2, e1, e2, saturated)
    mu1, mu2 = _ismc.advance_mu(cp, mu1, mu2, de1, de2, z01, z02, z11, z12, m, r, saturated, ur, wr)
    if saturated and cp.anti_windup != 0.0:  # the gain must not grow on what cannot be given
        gain = st.gain
    else:
        gain = adapt(cp, st.gain, max(abs(s1), abs(s2)))
    return State(sig1, sig2, mu1, mu2, gain, 1.0 if saturated else 0.0)
