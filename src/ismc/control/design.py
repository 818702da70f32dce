"""Gain design for the sliding-mode laws: from declared uncertainty bounds and Ts to gains.

The rule, in four steps (every number it uses is a field of `UncertaintyBounds`, SI units):

1. **Gain ratio.** The controller applies tau = (G^T B)^-1 J_nom u with its nominal model; the
   plant realizes J^-1 G^T B_true tau. Per channel the realized pseudo-acceleration is gamma u with

       gamma_v = (m_nom R_nom) / (m R),       gamma_w = (I_nom R_nom D) / (I R D_nom),

   and `gain_range` is [min, max] of both over the box of declared (m, I, R, D).
2. **Matched-disturbance bound** at the output's acceleration level, |d| <= d_max [m/s^2]
   (`disturbance_bound`), the sum of

   - Coulomb + viscous friction: the linear channel's a_v = 2 (tau_c + b w_wheel) / (R_min m_min),
     the yaw part a_w = D_max dtau_c / (2 R_min I_min) for a left/right friction difference
     dtau_c, seen at the output through D(q) (a rotation times diag(1, L)): sqrt(a_v^2 + (L a_w)^2);
   - the gain error on the commanded acceleration: max|gamma - 1| a_cmd;
   - the torque lag and the command latency: the applied acceleration is late by about
     (lag + latency), an error of |z'| (lag + latency) with |z'| <= j_cmd.

   The disturbance's rate bound C [m/s^3] (`disturbance_rate_bound`): the friction force turns
   with the heading, so C = d_friction w_max + max|gamma - 1| j_cmd.
3. **The sampled loop.** `loop_matrix` is one output channel in closed loop over one sample,
   linearized and discretized exactly: e'' = gamma a, a the command held (ZOH), acting
   `latency` after the sample (the previous command before), through the first-order torque
   lag; e' seen as a difference over one sample (encoder velocities); the nominal PID
   (kp, ki, kd), the integral term mu and a law linear in (s_k, s_{k-1}, z1_{k-1}). Its
   eigenvalues give `damping`, the smallest damping ratio of the loop's poles (slow real poles,
   such as an integral term's, count as damped; what chatters is a fast, lightly damped pair).
   `damping_margin` asks, at every corner of (gamma, lag, latency), for a damping of at least
   zeta = 0.1 or, where the PID alone is already below that (kd = 10.59 1/s with the longest
   lag and latency on the lightest robot), at most 0.1 less than the PID alone. zeta = 0.1 is
   calibrated on docs/koala-lab.md's sweep: the chatter-free phi = 0.3 at M = 1 has 0.13, the
   chattering phi = 0.2 has 0.06. `max_loop_gain` is the largest lambda of z1 = -(lambda / c2) s
   (the boundary layer's slope M / phi) that the margin admits.
4. **The laws' gains** (`design`):

   - ISMC (boundary layer): M = margin d_max (margin 1.25), phi = c2 M / lambda_max, so the
     switching does not saturate at the declared bound and the loop inside the layer is
     admissible at every corner;
   - adaptive ISMC: the same phi; M starts at, and decays to, M_min = margin x the disturbance
     of the nominal friction level (`nominal_coulomb`), bounded by M_max = margin d_max (so
     M / phi <= lambda_max); the band eps = phi / 4 (M settles near phi |d| / eps = 4 |d|);
     gamma_a so that M climbs from M_min to M_max in `adapt_time` with |s| = 2 eps;
   - super-twisting: Levant's rule k2 = 1.1 C / gamma_min, k1 = 1.5 sqrt(C / gamma_min) with
     the rate bound C (no sampled-loop check: the sqrt term has no linear gain at s = 0);
   - discrete ISMC: z1_k = -D_k - (1 - rho) s_k / (c2 Ts), D_k = (1 - alpha) D_{k-1} +
     alpha d_hat_{k-1}, d_hat_{k-1} = (s_k - s_{k-1}) / (c2 Ts) - z1_{k-1} (Abidi, Xu & Yu 2007,
     alpha = 1; alpha < 1 filters the estimate): (alpha, rho) is the pair of a 25 x 25 grid with
     the largest integral gain alpha (1 - rho) / (c2 Ts^2) that the margin admits; the estimate
     is clipped at margin d_max.

`koala_lab_bounds()` are the bounds of the campaign that judges the laws (mass 2.52-5.04 kg,
Coulomb 0-0.1 N m per wheel, torque lag 0-50 ms, latency 0-20 ms, Ts = 0.05 s); the laws'
registered defaults are `design(koala_lab_bounds())`.
"""
from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass

import numpy as np

from ismc.errors import ParameterError, check_finite, check_nonnegative, check_positive

__all__ = ["UncertaintyBounds", "SlidingGains", "koala_lab_bounds", "gain_range", "disturbance_bound",
           "disturbance_rate_bound", "loop_matrix", "spectral_radius_worst", "max_loop_gain",
           "design", "koala_lab_gains"]


def _check_range(lo_name, lo, hi_name, hi):
    if hi < lo:
        raise ParameterError(f"{hi_name} must be >= {lo_name} = {lo:g}, got {hi:g}")


@dataclass(frozen=True, kw_only=True)
class UncertaintyBounds:
    """What is declared known about the plant and the loop, for the gain design.

    Robot: mass [kg], yaw inertia [kg m^2], wheel radius [m], axle length [m], each a true-value
    range; the controller's nominal model (nominal_*). Friction per wheel: Coulomb up to
    coulomb_max [N m] (nominal_coulomb: what a typical robot has, the adaptive law's floor),
    a left/right difference up to coulomb_difference_max [N m], viscous up to viscous_max
    [N m s/rad] at wheel speeds up to wheel_speed_max [rad/s]. Loop: torque lag (first-order time
    constant) up to lag_max [s], command latency up to latency_max [s], Ts [s], lookahead [m],
    c2 [-] of the sliding variable. Reference: its output acceleration a_cmd [m/s^2] and jerk
    j_cmd [m/s^3] bounds and its heading rate w_max [rad/s] (the figure-eight's, with margin).
    velocity_differenced: the velocities are encoder differences over one sample (koala-lab).
    """

    mass_min: float = 3.6               # [kg] the true mass's range: lowest
    mass_max: float = 3.6               # [kg] highest
    inertia_min: float = 0.054          # [kg m^2] the true yaw inertia's range: lowest
    inertia_max: float = 0.054          # [kg m^2] highest
    wheel_radius_min: float = 0.045     # [m] the true wheel radius's range: lowest
    wheel_radius_max: float = 0.045     # [m] highest
    axle_min: float = 0.30              # [m] the true axle length's range: lowest
    axle_max: float = 0.30              # [m] highest
    nominal_mass: float = 3.6           # [kg] the controller's nominal model: mass
    nominal_inertia: float = 0.054      # [kg m^2] yaw inertia
    nominal_wheel_radius: float = 0.045  # [m] wheel radius
    nominal_axle: float = 0.30          # [m] axle length
    coulomb_max: float = 0.0            # [N m] per wheel
    nominal_coulomb: float = 0.0        # [N m] per wheel
    coulomb_difference_max: float = 0.0  # [N m]
    viscous_max: float = 0.0            # [N m s/rad]
    wheel_speed_max: float = 10.0       # [rad/s]
    lag_max: float = 0.0                # [s]
    latency_max: float = 0.0            # [s]
    ts: float = 0.05                    # [s]
    lookahead: float = 0.1              # [m]
    c2: float = 1.0                     # [-]
    c1: float = 1.0                     # [1/s]
    kp: float = 9.17                    # the nominal PID's gains [1/s^2, 1/s^3, 1/s]
    ki: float = 0.72                    # the nominal PID's integral gain [1/s^3]
    kd: float = 10.59                   # the nominal PID's derivative gain [1/s]
    accel_max: float = 0.5              # a_cmd [m/s^2]
    jerk_max: float = 0.5               # j_cmd [m/s^3]
    heading_rate_max: float = 0.6       # w_max [rad/s]
    velocity_differenced: bool = True

    def __post_init__(self):
        for name in ("mass_min", "mass_max", "inertia_min", "inertia_max", "wheel_radius_min",
                     "wheel_radius_max", "axle_min", "axle_max", "nominal_mass", "nominal_inertia",
                     "nominal_wheel_radius", "nominal_axle", "ts", "c2"):
            check_positive(name, getattr(self, name))
        for name in ("coulomb_max", "nominal_coulomb", "coulomb_difference_max", "viscous_max",
                     "wheel_speed_max", "lag_max", "latency_max", "accel_max", "jerk_max",
                     "heading_rate_max", "kp", "ki", "kd"):
            check_nonnegative(name, getattr(self, name))
        check_finite("lookahead", self.lookahead)
        check_finite("c1", self.c1)
        if self.lookahead == 0.0:
            raise ParameterError("lookahead must be != 0 (det D(q) = L), got 0")
        for a, b in (("mass_min", "mass_max"), ("inertia_min", "inertia_max"),
                     ("wheel_radius_min", "wheel_radius_max"), ("axle_min", "axle_max"),
                     ("nominal_coulomb", "coulomb_max")):
            _check_range(a, getattr(self, a), b, getattr(self, b))
        if self.latency_max >= self.ts:
            raise ParameterError(f"latency_max must be < ts = {self.ts:g} s, got {self.latency_max:g}")


def koala_lab_bounds(ts: float = 0.05) -> UncertaintyBounds:
    """The judging campaign's bounds (issue 8) around koala-lab (docs/koala-lab.md): mass 2.52-5.04
    kg (0.7-1.4 x 3.6), Coulomb 0-0.1 N m per wheel (koala-lab's own 0.030/0.035 is the nominal
    level and its 0.005 N m asymmetry, doubled, the difference), viscous 0.002 N m s/rad up to
    10 rad/s, inertia 0.06 kg m^2, radius 41.9 mm, axle 0.32 m, torque lag 0-50 ms, latency
    0-20 ms; the figure-eight's |y_d''| <= 0.05 m/s^2 and heading rate <= 0.43 rad/s, taken with
    margin (the PID's feedback adds to the reference's acceleration): 0.5 m/s^2, 0.5 m/s^3,
    0.6 rad/s."""
    return UncertaintyBounds(mass_min=2.52, mass_max=5.04, inertia_min=0.06, inertia_max=0.06,
                             wheel_radius_min=0.0419, wheel_radius_max=0.0419, axle_min=0.32, axle_max=0.32,
                             coulomb_max=0.1, nominal_coulomb=0.035, coulomb_difference_max=0.01,
                             viscous_max=0.002, wheel_speed_max=10.0, lag_max=0.05, latency_max=0.02,
                             ts=ts)


def gain_range(b: UncertaintyBounds) -> tuple[float, float]:
    """[gamma_min, gamma_max]: the realized over the commanded pseudo-acceleration, both channels."""
    gv = [b.nominal_mass * b.nominal_wheel_radius / (m * r)
          for m in (b.mass_min, b.mass_max) for r in (b.wheel_radius_min, b.wheel_radius_max)]
    gw = [b.nominal_inertia * b.nominal_wheel_radius * d / (i * r * b.nominal_axle)
          for i in (b.inertia_min, b.inertia_max) for r in (b.wheel_radius_min, b.wheel_radius_max)
          for d in (b.axle_min, b.axle_max)]
    return min(gv + gw), max(gv + gw)


def _friction_bound(b: UncertaintyBounds) -> float:
    per_wheel = b.coulomb_max + b.viscous_max * b.wheel_speed_max
    a_v = 2.0 * per_wheel / (b.wheel_radius_min * b.mass_min)
    a_w = b.axle_max * b.coulomb_difference_max / (2.0 * b.wheel_radius_min * b.inertia_min)
    return math.hypot(a_v, b.lookahead * a_w)


def disturbance_bound(b: UncertaintyBounds) -> float:
    """d_max [m/s^2]: friction + gain error on the commanded acceleration + lag and latency."""
    g_lo, g_hi = gain_range(b)
    return (_friction_bound(b) + max(abs(g_lo - 1.0), abs(g_hi - 1.0)) * b.accel_max
            + b.jerk_max * (b.lag_max + b.latency_max))


def disturbance_rate_bound(b: UncertaintyBounds) -> float:
    """C [m/s^3]: the friction force turning with the heading, plus the gain error on the jerk."""
    g_lo, g_hi = gain_range(b)
    return _friction_bound(b) * b.heading_rate_max + max(abs(g_lo - 1.0), abs(g_hi - 1.0)) * b.jerk_max


# --------------------------------------------------------------------------- the sampled loop

def _expm(A: np.ndarray) -> np.ndarray:
    """exp(A) by scaling and squaring of a Taylor series (the matrices here are 4 x 4)."""
    norm = float(np.max(np.sum(np.abs(A), axis=1)))
    j = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    X = A / 2.0 ** j
    out = np.eye(A.shape[0])
    term = np.eye(A.shape[0])
    for n in range(1, 16):
        term = term @ X / n
        out = out + term
    for _ in range(j):
        out = out @ out
    return out


@functools.lru_cache(maxsize=256)
def _phase(h, lag, gamma):
    """(Phi (3, 3), Gamma (3,)): one interval of length h with the command c held, for
    e' = v, v' = gamma a, a' = (c - a) / lag (a = c at once when lag = 0, then v' = gamma c)."""
    if lag > 0.0:
        M = np.array([[0, 1, 0, 0], [0, 0, gamma, 0], [0, 0, -1 / lag, 1 / lag], [0, 0, 0, 0]], float)
    else:
        M = np.array([[0, 1, 0, 0], [0, 0, 0, gamma], [0, 0, 0, 0], [0, 0, 0, 0]], float)
    E = _expm(M * h)
    phi, gam = E[:3, :3].copy(), E[:3, 3].copy()
    if lag <= 0.0:  # a follows c at once
        phi[2, :] = 0.0
        gam[2] = 1.0
    phi.flags.writeable = False
    gam.flags.writeable = False
    return phi, gam


#: state of `loop_matrix`: error, its rate, the applied (lagged) command, the previous error,
#: the PID's integral, mu, the previous command, the previous measured s, the previous z1
LOOP_STATE = ("e", "v", "a", "e_prev", "sigma", "mu", "u_prev", "s_prev", "z1_prev")


def loop_matrix(gains, *, gamma: float, lag: float, latency: float, ts: float, c1: float = 1.0,
                c2: float = 1.0, kp: float = 9.17, ki: float = 0.72, kd: float = 10.59,
                averaged: bool = True) -> np.ndarray:
    """The one-sample transition (9, 9) of one output channel in closed loop, linearized: the
    plant e'' = gamma a with the command held (zero-order hold), acting `latency` after the
    sample (the previous one before) through the first-order torque lag; the controller sees
    e' differenced over one sample (`averaged`) or exact; the nominal PID z0 = -kp e - kd e'
    - ki sigma, the ISMC's s = c1 e + c2 e' + mu with mu_{k+1} = mu_k - Ts (c1 e' + c2 z0) and a
    law linear in (s_k, s_{k-1}, z1_{k-1}): z1_k = g0 s_k + g1 s_{k-1} + g2 z1_{k-1}.
    State `LOOP_STATE`."""
    g0, g1, g2 = gains
    p1, b1 = _phase(latency, lag, gamma)
    p2, b2 = _phase(ts - latency, lag, gamma)

    def step(X):
        e, v, a, e_prev, sigma, mu, u_prev, s_prev, z1_prev = X
        dm = (e - e_prev) / ts if averaged else v
        z0 = -kp * e - kd * dm - ki * sigma
        s = c1 * e + c2 * dm + mu
        z1 = g0 * s + g1 * s_prev + g2 * z1_prev
        u = z0 + z1
        x = p1 @ np.array([e, v, a]) + b1 * u_prev
        x = p2 @ x + b2 * u
        return np.array([x[0], x[1], x[2], e, sigma + ts * e, mu - ts * (c1 * dm + c2 * z0), u, s, z1])

    return np.column_stack([step(col) for col in np.eye(len(LOOP_STATE))])


def _corners(b: UncertaintyBounds):
    g_lo, g_hi = gain_range(b)
    return list(itertools.product((g_lo, g_hi), sorted({0.0, b.lag_max}), sorted({0.0, b.latency_max})))


def _radius(gains, b: UncertaintyBounds, corner) -> float:
    g, lag, lat = corner
    return float(np.max(np.abs(np.linalg.eigvals(loop_matrix(
        gains, gamma=g, lag=lag, latency=lat, ts=b.ts, c1=b.c1, c2=b.c2, kp=b.kp, ki=b.ki, kd=b.kd,
        averaged=b.velocity_differenced)))))


def spectral_radius_worst(gains, b: UncertaintyBounds) -> float:
    """The largest |eigenvalue| of `loop_matrix(gains)` over the corners of (gamma, lag, latency)."""
    return max(_radius(gains, b, c) for c in _corners(b))


def damping(gains, b: UncertaintyBounds, corner) -> float:
    """The smallest damping ratio zeta = -Re(p) / |p| over the loop's eigenvalues z = exp(p Ts)
    at `corner` = (gamma, lag, latency); <= 0 when the loop is unstable there. A slow real pole
    (an integral term) has zeta = 1: what chatters is a fast, lightly damped pair."""
    ev = np.linalg.eigvals(loop_matrix(gains, gamma=corner[0], lag=corner[1], latency=corner[2],
                                       ts=b.ts, c1=b.c1, c2=b.c2, kp=b.kp, ki=b.ki, kd=b.kd,
                                       averaged=b.velocity_differenced))
    out = 1.0
    for z in ev:
        if abs(z) < 1e-12 or abs(z - 1.0) < 1e-12:  # a pure delay state; a pure integrator
            continue
        p = np.log(complex(z)) / b.ts
        out = min(out, -p.real / abs(p))
    return out


@functools.lru_cache(maxsize=64)
def _pid_damping(b: UncertaintyBounds, corner) -> float:
    return damping((0.0, 0.0, 0.0), b, corner)


def damping_margin(gains, b: UncertaintyBounds, *, zeta: float = 0.1, slack: float = 0.1) -> float:
    """min over the corners of (damping(gains) - limit) with limit = min(zeta, zeta_PID - slack),
    zeta_PID the damping of the loop with the nominal PID alone (gains 0) at that corner.
    >= 0 means admissible: the law keeps the damping above `zeta` wherever the PID alone has
    more, and costs at most `slack` where the PID alone is already lightly damped (the paper's
    kd = 10.59 1/s with the longest lag and latency on the lightest robot). zeta = 0.1
    separates, on koala-lab (lag 20 ms, latency 11 ms), the paper's chatter-free phi = 0.3 at
    M = 1 (lambda = 3.3 1/s, zeta 0.13) from the chattering phi = 0.2 (lambda = 5 1/s, zeta 0.06;
    docs/koala-lab.md's sweep)."""
    out = math.inf
    for c in _corners(b):
        limit = min(zeta, _pid_damping(b, c) - slack)
        out = min(out, damping(gains, b, c) - limit)
    return out


def max_loop_gain(b: UncertaintyBounds, *, zeta: float = 0.1) -> float:
    """lambda_max [1/s]: the largest lambda for which z1 = -(lambda / c2) s is admissible by
    `damping_margin` (scanned on a grid of lambda Ts in (0, 2], then bisected)."""
    check_positive("zeta", zeta)
    f = lambda lam: damping_margin((-lam / b.c2, 0.0, 0.0), b, zeta=zeta)  # noqa: E731
    grid = np.linspace(0.01, 2.0, 200) / b.ts
    vals = np.array([f(x) for x in grid])
    ok = np.flatnonzero(vals >= 0.0)
    if ok.size == 0:
        raise ParameterError(f"no linear sliding gain keeps the damping >= {zeta:g} over the "
                             f"declared bounds; declare smaller lag/latency/gain ranges or a larger radius")
    # the first admissible run from below: lambda is increased until the margin is lost
    k = ok[0]
    while k + 1 < grid.size and vals[k + 1] >= 0.0:
        k += 1
    lo, hi = grid[k], grid[min(k + 1, grid.size - 1)]
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) >= 0.0 else (lo, mid)
    return float(lo)


# --------------------------------------------------------------------------- the laws' gains

@dataclass(frozen=True, kw_only=True)
class SlidingGains:
    """The designed gains (see the module docstring), SI units.

    d_max [m/s^2], rate C [m/s^3], gamma range [-], lambda_max [1/s]; ISMC: gain M [m/s^2],
    boundary_layer phi [m/s]; adaptive: gain_min, gain_max [m/s^2], band eps [m/s], rate
    gamma_a [1/s^2 ... (m/s^2) per (m/s) s]; super-twisting: k1 [m^1/2 s^-3/2], k2 [m/s^3];
    discrete: alpha [-], rho [-], estimate bound [m/s^2]; the worst-case spectral radii of the
    linear loops (information: above 1 where the PID alone is unstable in the linear model)."""

    d_max: float
    rate: float
    gamma_min: float        # [-] the gain ratio's range over the bounds: lowest
    gamma_max: float        # [-] highest
    lambda_max: float
    gain: float
    boundary_layer: float
    gain_min: float
    gain_max: float
    band: float
    adapt_rate: float       # the adaptive law's rate gamma_a [(m/s^2) per (m/s) s]
    k1: float
    k2: float
    alpha: float
    rho: float
    estimate_bound: float   # [m/s^2] the discrete law's bound on its disturbance estimate
    radius_ismc: float      # [-] worst-case spectral radius of the ISMC's linear loop (information)
    radius_discrete: float  # [-] worst-case spectral radius of the discrete law's linear loop


def design(b: UncertaintyBounds, *, margin: float = 1.25, zeta: float = 0.1,
           adapt_time: float = 1.0) -> SlidingGains:
    """The sliding-mode gains for bounds `b` (the rule in the module docstring).

    margin [-]: M over d_max; zeta: the damping ratio the sampled loop must keep (`damping_margin`); adapt_time [s]: the adaptive gain's rise time from floor to bound."""
    if not isinstance(b, UncertaintyBounds):
        raise ParameterError(f"bounds must be an UncertaintyBounds, got {type(b).__name__}")
    check_positive("margin", margin)
    check_positive("adapt_time", adapt_time)
    if margin < 1.0:
        raise ParameterError(f"margin must be >= 1 (M must exceed the disturbance bound), got {margin:g}")
    g_lo, g_hi = gain_range(b)
    d_max = disturbance_bound(b)
    rate = disturbance_rate_bound(b)
    lam = max_loop_gain(b, zeta=zeta)
    gain = margin * d_max
    phi = b.c2 * gain / lam
    # adaptive: floor from the nominal friction level, same phi, band phi / 4
    nominal = UncertaintyBounds(**{**b.__dict__, "coulomb_max": b.nominal_coulomb})
    gain_min = min(gain, margin * _friction_bound(nominal))
    band = phi / 4.0
    adapt_rate = (gain - gain_min) / (adapt_time * 2.0 * band) if gain > gain_min else 1.0
    # super-twisting: Levant's rule on C / gamma_min
    c_eff = rate / g_lo
    k1 = 1.5 * math.sqrt(c_eff)
    k2 = 1.1 * c_eff
    alpha, rho, r_disc = _discrete_design(b, zeta)
    return SlidingGains(d_max=d_max, rate=rate, gamma_min=g_lo, gamma_max=g_hi, lambda_max=lam,
                        gain=gain, boundary_layer=phi, gain_min=gain_min, gain_max=gain, band=band,
                        adapt_rate=adapt_rate, k1=k1, k2=k2, alpha=alpha, rho=rho,
                        estimate_bound=margin * d_max,
                        radius_ismc=spectral_radius_worst((-lam / b.c2, 0.0, 0.0), b),
                        
                        radius_discrete=r_disc)


def discrete_gains(alpha: float, rho: float, ts: float, c2: float) -> tuple[float, float, float]:
    """(g0, g1, g2) of z1_k = g0 s_k + g1 s_{k-1} + g2 z1_{k-1} for the discrete ISMC
    z1_k = -D_k - g s_k, D_k = (1 - alpha) D_{k-1} + alpha d_hat_{k-1},
    d_hat_{k-1} = (s_k - s_{k-1}) / (c2 Ts) - z1_{k-1}, g = (1 - rho) / (c2 Ts) (unclipped)."""
    a = c2 * ts
    g = (1.0 - rho) / a
    return (-g - alpha / a, (1.0 - alpha) * g + alpha / a, 1.0)


def _discrete_design(b: UncertaintyBounds, zeta: float) -> tuple[float, float, float]:
    """(alpha, rho, worst radius): on a grid, the admissible pair (`radius_margin` >= 0) with the
    largest integral gain alpha (1 - rho) / (c2 Ts^2) of the estimate, which sets how well a
    disturbance turning with the heading is followed."""
    pairs = [(alpha * (1.0 - rho), float(alpha), float(rho))
             for alpha in np.linspace(0.04, 1.0, 25) for rho in np.linspace(0.0, 0.96, 25)]
    best = None
    for key, alpha, rho in sorted(pairs, reverse=True):  # the first admissible one is the best
        if damping_margin(discrete_gains(alpha, rho, b.ts, b.c2), b, zeta=zeta) >= 0.0:
            best = (key, alpha, rho)
            break
    if best is None:
        raise ParameterError("no discrete-ISMC gains are admissible for the declared bounds; declare "
                             "smaller lag/latency/gain ranges or a larger radius")
    return best[1], best[2], spectral_radius_worst(discrete_gains(best[1], best[2], b.ts, b.c2), b)


@functools.lru_cache(maxsize=8)
def koala_lab_gains(ts: float = 0.05) -> SlidingGains:
    """`design(koala_lab_bounds(ts))`, cached: the laws' registered defaults."""
    return design(koala_lab_bounds(ts))
