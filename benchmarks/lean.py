"""Minimal hand-written numba kernels of exactly the loops ismc runs: the floor of issue 7's targets.

Written independently of ismc's kernel (nothing from `ismc.simulation.kernel`, `ismc.control`
or `ismc.models` is imported): the only thing taken from ismc is the `SimulationConfig`, read
field by field by `peers.spec_from_config`, plus its divergence and runaway bounds. What makes
them lean:

- the plant state and the RK4 stages live in local scalars (registers): no array stores per
  stage, no tuples built and indexed through generic helpers;
- every parameter is read once, before the loop, into a local;
- no run-time branch for a layer the run does not use: each kernel is the loop of one scenario
  only, and refuses any other (`LeanUnsupported`);
- the metrics are folded in scalars (all eleven of `ismc.simulation.metrics`, the divergence,
  runaway and non-finite checks too, so that the work is the same as ismc's).

Kernels:

- (a) `ideal_run`: the ideal plant (rigid body only: exact state measured, no lag, envelope,
  friction, limit, latency or delay) under the paper's ISMC (sat), figure-eight reference;
- (b) `koala_run`: the koala-lab loop: encoder odometry (calibrated geometry), tanh Coulomb +
  viscous friction, first-order torque lag, DC-motor envelope, actuator torque limit, true vs
  nominal model, command latency with the RK4 substep that straddles it split there, ISMC with
  boundary layer and anti-windup, RK4 substeps from `config.timing`;
- `koala_batch`: (b) over B runs in parallel (numba prange), one parameter row per run.

The arithmetic is written in the same order as the paper's formulas in ismc, so the lean
kernels agree with `simulate` to rounding (in practice bit for bit); `check_agreement` checks
it to 1e-8 m on the error trajectory and on the three error metrics.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import peers as P

TWO_PI = 2.0 * np.pi
METRIC_NAMES = ("max_error_m", "rms_error_m", "max_error_after_transient_m",
                "rms_error_after_transient_m", "iae", "torque_total_variation", "energy_j",
                "peak_torque_nm", "saturated_fraction", "max_abs_s", "rms_s")
ERROR_METRICS = ("max_error_m", "max_error_after_transient_m", "rms_error_after_transient_m")
STATUS = {0: "ok", 1: "diverged", 2: "nonfinite", 3: "runaway"}
AGREEMENT_M = 1e-8


class LeanUnsupported(ValueError):
    """The config is not the scenario a lean kernel was written for."""


# the lean kernels' own flat parameter layout
(Q_TS, Q_H, Q_N, Q_SUB, Q_WIN, Q_MAXE, Q_MAXV,
 Q_X0, Q_Y0, Q_TH0, Q_V0, Q_W0,
 Q_MASS, Q_INERTIA, Q_RR, Q_RL, Q_AXLE,
 Q_COUL_R, Q_COUL_L, Q_VISC_R, Q_VISC_L, Q_COUL_W,
 Q_LAG, Q_TLIM, Q_STALL, Q_NOLOAD,
 Q_PPR, Q_ODO_RR, Q_ODO_RL, Q_ODO_AXLE, Q_LATENCY,
 Q_KP, Q_KI, Q_KD, Q_C1, Q_C2, Q_GAIN, Q_PHI,
 Q_L, Q_NMASS, Q_NINERTIA, Q_NRR, Q_NRL, Q_NAXLE, Q_CTLIM,
 Q_A1, Q_A2, Q_PERIOD, Q_CX, Q_CY) = range(50)
N_Q = 50


def _refuse(problems, which):
    if problems:
        raise LeanUnsupported(f"the lean kernel {which} is written for one scenario only; this config "
                              f"has " + "; ".join(problems))


def _common_problems(cfg, sp):
    out = []
    if not sp.ismc or not sp.sat:
        out.append("another law than the ISMC with boundary layer (sat)")
    if not sp.anti_windup:
        out.append("anti-windup off")
    if sp.delay:
        out.append(f"a measurement delay of {sp.delay} sample(s)")
    return out


def check_ideal(cfg, sp=None) -> "P.Spec":
    """The Spec of `cfg` if kernel (a) runs it (ideal plant, ISMC sat), else LeanUnsupported."""
    sp = P.spec_from_config(cfg) if sp is None else sp
    pr = _common_problems(cfg, sp)
    for name, on in (("an actuator lag", sp.lag > 0.0), ("an actuator torque limit", math.isfinite(sp.tlim)),
                     ("a DC-motor envelope", math.isfinite(sp.stall)),
                     ("friction", sp.coul_r or sp.coul_l or sp.visc_r or sp.visc_l),
                     ("encoders", sp.ppr > 0), ("a command latency", sp.latency > 0.0)):
        if on:
            pr.append(name)
    _refuse(pr, "(a) ideal")
    return sp


def check_koala(cfg, sp=None) -> "P.Spec":
    """The Spec of `cfg` if kernel (b) runs it (koala-lab's layers), else LeanUnsupported."""
    sp = P.spec_from_config(cfg) if sp is None else sp
    pr = _common_problems(cfg, sp)
    for name, off in (("no actuator lag", sp.lag <= 0.0), ("no DC-motor envelope", not math.isfinite(sp.stall)),
                      ("no friction", not (sp.coul_r or sp.coul_l or sp.visc_r or sp.visc_l)),
                      ("no encoders", sp.ppr <= 0), ("no command latency", sp.latency <= 0.0)):
        if off:
            pr.append(name)
    _refuse(pr, "(b) koala-lab")
    return sp


def params(cfg, sp=None) -> np.ndarray:
    """The flat parameter vector (N_Q,) of one run, every number from the config."""
    sp = P.spec_from_config(cfg) if sp is None else sp
    q = np.empty(N_Q)
    q[:] = (sp.ts, sp.h, sp.n_samples, sp.substeps, sp.transient_s, cfg.max_error, cfg.max_speed,
            *sp.x0,
            sp.mass, sp.inertia, sp.rr, sp.rl, sp.axle,
            sp.coul_r, sp.coul_l, sp.visc_r, sp.visc_l, sp.coul_w,
            sp.lag, sp.tlim, sp.stall, sp.no_load,
            sp.ppr, sp.odo_rr, sp.odo_rl, sp.odo_axle, sp.latency,
            sp.kp, sp.ki, sp.kd, sp.c1, sp.c2, sp.gain, sp.phi,
            sp.lk, sp.n_mass, sp.n_inertia, sp.n_rr, sp.n_rl, sp.n_axle, sp.c_tlim,
            sp.a1, sp.a2, sp.period, sp.cx, sp.cy)
    return q


_JIT = dict(cache=True, nogil=True, error_model="numpy")


# ============================================================================ (a) ideal plant

@njit(inline="always", **_JIT)
def _ideal_rhs(th, v, w, tr, tl, rr, rl, hax, mass, inertia):
    fr = tr / rr
    fl = tl / rl
    return v * np.cos(th), v * np.sin(th), w, (fr + fl) / mass, hax * (fr - fl) / inertia


@njit(**_JIT)
def ideal_run(q, errs):
    """(a) One run on the ideal plant. errs: None (metrics only) or an (n + 1, 2) array that
    receives the output error e_k of the true state. Returns (metrics (11,) tuple, status, done)."""
    ts = q[Q_TS]
    h = q[Q_H]
    n = int(q[Q_N])
    sub = int(q[Q_SUB])
    win = q[Q_WIN]
    max_e = q[Q_MAXE]
    max_v = q[Q_MAXV]
    mass = q[Q_MASS]
    inertia = q[Q_INERTIA]
    rr = q[Q_RR]
    rl = q[Q_RL]
    hax = 0.5 * q[Q_AXLE]
    kp = q[Q_KP]
    ki = q[Q_KI]
    kd = q[Q_KD]
    c1 = q[Q_C1]
    c2 = q[Q_C2]
    gain = q[Q_GAIN]
    phi = q[Q_PHI]
    lk = q[Q_L]
    n_mass = q[Q_NMASS]
    n_inertia = q[Q_NINERTIA]
    n_rr = q[Q_NRR]
    n_rl = q[Q_NRL]
    n_axle = q[Q_NAXLE]
    ctlim = q[Q_CTLIM]
    a1 = q[Q_A1]
    a2 = q[Q_A2]
    cx = q[Q_CX]
    cy = q[Q_CY]
    w1 = 2.0 * np.pi / q[Q_PERIOD]
    w2 = 0.5 * w1
    hh = 0.5 * h
    h6 = h / 6.0
    x = q[Q_X0]
    y = q[Q_Y0]
    th = q[Q_TH0]
    v = q[Q_V0]
    w = q[Q_W0]
    sig1 = sig2 = mu1 = mu2 = 0.0
    # metric accumulators
    m_max = m_sq = m_n = m_maxw = m_sqw = m_nw = m_iae = m_tv = m_en = m_peak = m_nsat = 0.0
    m_nt = m_smax = m_ssq = m_ns = 0.0
    prev_r = prev_l = 0.0
    status = 0
    done = 0
    for k in range(n + 1):
        t = k * ts
        st1 = np.sin(w1 * t)
        st2 = np.sin(w2 * t)
        yd1 = a1 * st1 + cx
        yd2 = a2 * st2 + cy
        vd1 = a1 * w1 * np.cos(w1 * t)
        vd2 = a2 * w2 * np.cos(w2 * t)
        ad1 = -a1 * w1 * w1 * st1
        ad2 = -a2 * w2 * w2 * st2
        # the controller sees the exact state
        c = np.cos(th)
        s = np.sin(th)
        e1 = x + lk * c - yd1
        e2 = y + lk * s - yd2
        de1 = c * v - lk * s * w - vd1
        de2 = s * v + lk * c * w - vd2
        if k == 0:
            mu1 = -(c1 * e1 + c2 * de1)
            mu2 = -(c1 * e2 + c2 * de2)
        z01 = ad1 - kp * e1 - kd * de1 - ki * sig1
        z02 = ad2 - kp * e2 - kd * de2 - ki * sig2
        s1 = c1 * e1 + c2 * de1 + mu1
        s2 = c1 * e2 + c2 * de2 + mu2
        r1 = s1 / phi
        r2 = s2 / phi
        z11 = -gain * (1.0 if r1 > 1.0 else (-1.0 if r1 < -1.0 else r1))
        z12 = -gain * (1.0 if r2 > 1.0 else (-1.0 if r2 < -1.0 else r2))
        f1 = -v * w * s - lk * w * w * c
        f2 = v * w * c - lk * w * w * s
        b1 = z01 + z11 - f1
        b2 = z02 + z12 - f2
        u1 = c * b1 + s * b2
        u2 = (c * b2 - s * b1) / lk
        half = 0.5 * (n_mass * u1)
        turn = (n_inertia * u2) / n_axle
        cmd_r = n_rr * (half + turn)
        cmd_l = n_rl * (half - turn)
        peak = max(abs(cmd_r), abs(cmd_l))
        sat = 0.0
        if peak > ctlim:
            scale = ctlim / peak
            cmd_r *= scale
            cmd_l *= scale
            sat = 1.0
            ur = u1 * scale
            wr = u2 * scale
            z0r1 = f1 + c * ur - lk * s * wr - z11
            z0r2 = f2 + s * ur + lk * c * wr - z12
        else:
            z0r1 = z01
            z0r2 = z02
            sig1 += ts * e1
            sig2 += ts * e2
        mu1 -= ts * (c1 * de1 + c2 * (z0r1 - ad1))
        mu2 -= ts * (c1 * de2 + c2 * (z0r2 - ad2))
        # the true output error (the measurement is the state: the same numbers)
        if errs is not None:
            errs[k, 0] = e1
            errs[k, 1] = e2
        en = np.sqrt(e1 * e1 + e2 * e2)
        m_max = max(m_max, en)
        m_sq += en * en
        m_n += 1.0
        m_iae += en * ts
        if t >= win:
            m_maxw = max(m_maxw, en)
            m_sqw += en * en
            m_nw += 1.0
        m_smax = max(m_smax, abs(s1), abs(s2))
        m_ssq += s1 * s1 + s2 * s2
        m_ns += 2.0
        if k == n:
            break
        pd_r = (v + hax * w) / rr
        pd_l = (v - hax * w) / rl
        if m_nt > 0:
            m_tv += abs(cmd_r - prev_r) + abs(cmd_l - prev_l)
        prev_r = cmd_r
        prev_l = cmd_l
        m_nt += 1.0
        m_en += (abs(cmd_r * pd_r) + abs(cmd_l * pd_l)) * ts
        m_peak = max(m_peak, abs(cmd_r), abs(cmd_l))
        m_nsat += sat
        for _ in range(sub):
            k1x, k1y, k1t, k1v, k1w = _ideal_rhs(th, v, w, cmd_r, cmd_l, rr, rl, hax, mass, inertia)
            k2x, k2y, k2t, k2v, k2w = _ideal_rhs(th + hh * k1t, v + hh * k1v, w + hh * k1w,
                                                 cmd_r, cmd_l, rr, rl, hax, mass, inertia)
            k3x, k3y, k3t, k3v, k3w = _ideal_rhs(th + hh * k2t, v + hh * k2v, w + hh * k2w,
                                                 cmd_r, cmd_l, rr, rl, hax, mass, inertia)
            k4x, k4y, k4t, k4v, k4w = _ideal_rhs(th + h * k3t, v + h * k3v, w + h * k3w,
                                                 cmd_r, cmd_l, rr, rl, hax, mass, inertia)
            x = x + h6 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
            y = y + h6 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
            th = th + h6 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
            v = v + h6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            w = w + h6 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        done = k + 1
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(th) and np.isfinite(v) and np.isfinite(w)):
            status = 2
            break
        if abs(e1) > max_e or abs(e2) > max_e:
            status = 1
            break
        if abs(v) > max_v or abs(hax * w) > max_v:
            status = 3
            break
    nan = np.nan
    met = (m_max if m_n > 0 else nan, np.sqrt(m_sq / m_n) if m_n > 0 else nan,
           m_maxw if m_nw > 0 else nan, np.sqrt(m_sqw / m_nw) if m_nw > 0 else nan,
           m_iae, m_tv, m_en, m_peak, m_nsat / m_nt if m_nt > 0 else nan,
           m_smax if m_ns > 0 else nan, np.sqrt(m_ssq / m_ns) if m_ns > 0 else nan)
    return met, status, done


# ============================================================================ (b) koala-lab

@njit(inline="always", **_JIT)
def _koala_rhs(th, v, w, tr, tl, u_r, u_l, rr, rl, hax, mass, inertia, lag, stall, no_load,
               cr_, cl_, vr_, vl_, cw):
    pd_r = (v + hax * w) / rr
    pd_l = (v - hax * w) / rl
    dtr = (u_r - tr) / lag
    dtl = (u_l - tl) / lag
    ratio = pd_r / no_load
    hi = stall * (1.0 - ratio)
    lo = -stall * (1.0 + ratio)
    if tr > hi:
        tr = hi
    elif tr < lo:
        tr = lo
    ratio = pd_l / no_load
    hi = stall * (1.0 - ratio)
    lo = -stall * (1.0 + ratio)
    if tl > hi:
        tl = hi
    elif tl < lo:
        tl = lo
    tr -= cr_ * np.tanh(pd_r / cw) + vr_ * pd_r
    tl -= cl_ * np.tanh(pd_l / cw) + vl_ * pd_l
    fr = tr / rr
    fl = tl / rl
    return (v * np.cos(th), v * np.sin(th), w, (fr + fl) / mass, hax * (fr - fl) / inertia, pd_r, pd_l,
            dtr, dtl)


@njit(inline="always", **_JIT)
def _koala_rk4(x, y, th, v, w, pr, pl, tr, tl, hs, u_r, u_l, rr, rl, hax, mass, inertia, lag, stall,
               no_load, cr_, cl_, vr_, vl_, cw):
    """One RK4 step of size hs, the stages in scalars."""
    hh = 0.5 * hs
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = _koala_rhs(th, v, w, tr, tl, u_r, u_l, rr, rl, hax, mass,
                                                    inertia, lag, stall, no_load, cr_, cl_, vr_, vl_, cw)
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = _koala_rhs(th + hh * a2, v + hh * a3, w + hh * a4, tr + hh * a7,
                                                    tl + hh * a8, u_r, u_l, rr, rl, hax, mass, inertia,
                                                    lag, stall, no_load, cr_, cl_, vr_, vl_, cw)
    c0, c1, c2, c3, c4, c5, c6, c7, c8 = _koala_rhs(th + hh * b2, v + hh * b3, w + hh * b4, tr + hh * b7,
                                                    tl + hh * b8, u_r, u_l, rr, rl, hax, mass, inertia,
                                                    lag, stall, no_load, cr_, cl_, vr_, vl_, cw)
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = _koala_rhs(th + hs * c2, v + hs * c3, w + hs * c4, tr + hs * c7,
                                                    tl + hs * c8, u_r, u_l, rr, rl, hax, mass, inertia,
                                                    lag, stall, no_load, cr_, cl_, vr_, vl_, cw)
    h6 = hs / 6.0
    return (x + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0), y + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
            th + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2), v + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
            w + h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4), pr + h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5),
            pl + h6 * (a6 + 2.0 * b6 + 2.0 * c6 + d6), tr + h6 * (a7 + 2.0 * b7 + 2.0 * c7 + d7),
            tl + h6 * (a8 + 2.0 * b8 + 2.0 * c8 + d8))


@njit(**_JIT)
def koala_run(q, errs):
    """(b) One koala-lab run. errs: None or an (n + 1, 2) array for the true output error.
    Returns (metrics (11,) tuple, status, done)."""
    ts = q[Q_TS]
    h = q[Q_H]
    n = int(q[Q_N])
    sub = int(q[Q_SUB])
    win = q[Q_WIN]
    max_e = q[Q_MAXE]
    max_v = q[Q_MAXV]
    mass = q[Q_MASS]
    inertia = q[Q_INERTIA]
    rr = q[Q_RR]
    rl = q[Q_RL]
    hax = 0.5 * q[Q_AXLE]
    cr_ = q[Q_COUL_R]
    cl_ = q[Q_COUL_L]
    vr_ = q[Q_VISC_R]
    vl_ = q[Q_VISC_L]
    cw = q[Q_COUL_W]
    lag = q[Q_LAG]
    tlim = q[Q_TLIM]
    stall = q[Q_STALL]
    no_load = q[Q_NOLOAD]
    ppr = q[Q_PPR]
    odo_rr = q[Q_ODO_RR]
    odo_rl = q[Q_ODO_RL]
    odo_axle = q[Q_ODO_AXLE]
    latency = q[Q_LATENCY]
    kp = q[Q_KP]
    ki = q[Q_KI]
    kd = q[Q_KD]
    c1 = q[Q_C1]
    c2 = q[Q_C2]
    gain = q[Q_GAIN]
    phi = q[Q_PHI]
    lk = q[Q_L]
    n_mass = q[Q_NMASS]
    n_inertia = q[Q_NINERTIA]
    n_rr = q[Q_NRR]
    n_rl = q[Q_NRL]
    n_axle = q[Q_NAXLE]
    ctlim = q[Q_CTLIM]
    a1 = q[Q_A1]
    a2 = q[Q_A2]
    cx = q[Q_CX]
    cy = q[Q_CY]
    w1 = 2.0 * np.pi / q[Q_PERIOD]
    w2 = 0.5 * w1
    x = q[Q_X0]
    y = q[Q_Y0]
    th = q[Q_TH0]
    v = q[Q_V0]
    w = q[Q_W0]
    pr = pl = tr = tl = 0.0
    # odometry: the known start pose, the encoders' first counts (wheel angles 0)
    ox = x
    oy = y
    oth = th
    last_r = np.floor(pr * ppr / TWO_PI)
    last_l = np.floor(pl * ppr / TWO_PI)
    sig1 = sig2 = mu1 = mu2 = 0.0
    old_r = old_l = 0.0
    m_max = m_sq = m_n = m_maxw = m_sqw = m_nw = m_iae = m_tv = m_en = m_peak = m_nsat = 0.0
    m_nt = m_smax = m_ssq = m_ns = 0.0
    prev_r = prev_l = 0.0
    status = 0
    done = 0
    for k in range(n + 1):
        t = k * ts
        # encoders and odometry
        cr = np.floor(pr * ppr / TWO_PI)
        cl = np.floor(pl * ppr / TWO_PI)
        dr = (cr - last_r) * TWO_PI * odo_rr / ppr
        dl = (cl - last_l) * TWO_PI * odo_rl / ppr
        last_r = cr
        last_l = cl
        ds = 0.5 * (dr + dl)
        dth = (dr - dl) / odo_axle
        mid = oth + 0.5 * dth
        ox = ox + ds * np.cos(mid)
        oy = oy + ds * np.sin(mid)
        oth = oth + dth
        if k == 0:
            mv = v
            mw = w
        else:
            mv = ds / ts
            mw = dth / ts
        # reference
        st1 = np.sin(w1 * t)
        st2 = np.sin(w2 * t)
        yd1 = a1 * st1 + cx
        yd2 = a2 * st2 + cy
        vd1 = a1 * w1 * np.cos(w1 * t)
        vd2 = a2 * w2 * np.cos(w2 * t)
        ad1 = -a1 * w1 * w1 * st1
        ad2 = -a2 * w2 * w2 * st2
        # ISMC on the measured output
        c = np.cos(oth)
        s = np.sin(oth)
        me1 = ox + lk * c - yd1
        me2 = oy + lk * s - yd2
        de1 = c * mv - lk * s * mw - vd1
        de2 = s * mv + lk * c * mw - vd2
        if k == 0:
            mu1 = -(c1 * me1 + c2 * de1)
            mu2 = -(c1 * me2 + c2 * de2)
        z01 = ad1 - kp * me1 - kd * de1 - ki * sig1
        z02 = ad2 - kp * me2 - kd * de2 - ki * sig2
        s1 = c1 * me1 + c2 * de1 + mu1
        s2 = c1 * me2 + c2 * de2 + mu2
        r1 = s1 / phi
        r2 = s2 / phi
        z11 = -gain * (1.0 if r1 > 1.0 else (-1.0 if r1 < -1.0 else r1))
        z12 = -gain * (1.0 if r2 > 1.0 else (-1.0 if r2 < -1.0 else r2))
        f1 = -mv * mw * s - lk * mw * mw * c
        f2 = mv * mw * c - lk * mw * mw * s
        b1 = z01 + z11 - f1
        b2 = z02 + z12 - f2
        u1 = c * b1 + s * b2
        u2 = (c * b2 - s * b1) / lk
        half = 0.5 * (n_mass * u1)
        turn = (n_inertia * u2) / n_axle
        cmd_r = n_rr * (half + turn)
        cmd_l = n_rl * (half - turn)
        peak = max(abs(cmd_r), abs(cmd_l))
        sat = 0.0
        if peak > ctlim:
            scale = ctlim / peak
            cmd_r *= scale
            cmd_l *= scale
            sat = 1.0
            ur = u1 * scale
            wr = u2 * scale
            z0r1 = f1 + c * ur - lk * s * wr - z11
            z0r2 = f2 + s * ur + lk * c * wr - z12
        else:
            z0r1 = z01
            z0r2 = z02
            sig1 += ts * me1
            sig2 += ts * me2
        mu1 -= ts * (c1 * de1 + c2 * (z0r1 - ad1))
        mu2 -= ts * (c1 * de2 + c2 * (z0r2 - ad2))
        if k == 0:  # no older command to hold before the first one
            old_r = cmd_r
            old_l = cmd_l
        # the true output error
        e1 = x + lk * np.cos(th) - yd1
        e2 = y + lk * np.sin(th) - yd2
        if errs is not None:
            errs[k, 0] = e1
            errs[k, 1] = e2
        en = np.sqrt(e1 * e1 + e2 * e2)
        m_max = max(m_max, en)
        m_sq += en * en
        m_n += 1.0
        m_iae += en * ts
        if t >= win:
            m_maxw = max(m_maxw, en)
            m_sqw += en * en
            m_nw += 1.0
        m_smax = max(m_smax, abs(s1), abs(s2))
        m_ssq += s1 * s1 + s2 * s2
        m_ns += 2.0
        if k == n:
            break
        pd_r = (v + hax * w) / rr
        pd_l = (v - hax * w) / rl
        if m_nt > 0:
            m_tv += abs(tr - prev_r) + abs(tl - prev_l)
        prev_r = tr
        prev_l = tl
        m_nt += 1.0
        m_en += (abs(tr * pd_r) + abs(tl * pd_l)) * ts
        m_peak = max(m_peak, abs(tr), abs(tl))
        m_nsat += sat
        # the driver's limit; the previous command acts until t + latency
        u_r = tlim if cmd_r > tlim else (-tlim if cmd_r < -tlim else cmd_r)
        u_l = tlim if cmd_l > tlim else (-tlim if cmd_l < -tlim else cmd_l)
        o_r = tlim if old_r > tlim else (-tlim if old_r < -tlim else old_r)
        o_l = tlim if old_l > tlim else (-tlim if old_l < -tlim else old_l)
        t_switch = t + latency
        for mm in range(sub):
            t0 = t + mm * h
            # one or two pieces: the substep that straddles t_switch is split there (one RK4
            # call site, so the inlined right-hand side is compiled once, not four times)
            if t0 >= t_switch:
                pieces = 1
                ha = h
                ar = u_r
                al = u_l
            elif t0 + h <= t_switch:
                pieces = 1
                ha = h
                ar = o_r
                al = o_l
            else:
                pieces = 2
                ha = t_switch - t0
                ar = o_r
                al = o_l
            for piece in range(pieces):
                if piece == 1:
                    ha = h - ha
                    ar = u_r
                    al = u_l
                x, y, th, v, w, pr, pl, tr, tl = _koala_rk4(x, y, th, v, w, pr, pl, tr, tl, ha, ar, al,
                                                            rr, rl, hax, mass, inertia, lag, stall,
                                                            no_load, cr_, cl_, vr_, vl_, cw)
        old_r = cmd_r
        old_l = cmd_l
        done = k + 1
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(th) and np.isfinite(v) and np.isfinite(w)
                and np.isfinite(pr) and np.isfinite(pl) and np.isfinite(tr) and np.isfinite(tl)):
            status = 2
            break
        if abs(e1) > max_e or abs(e2) > max_e:
            status = 1
            break
        if abs(v) > max_v or abs(hax * w) > max_v:
            status = 3
            break
    nan = np.nan
    met = (m_max if m_n > 0 else nan, np.sqrt(m_sq / m_n) if m_n > 0 else nan,
           m_maxw if m_nw > 0 else nan, np.sqrt(m_sqw / m_nw) if m_nw > 0 else nan,
           m_iae, m_tv, m_en, m_peak, m_nsat / m_nt if m_nt > 0 else nan,
           m_smax if m_ns > 0 else nan, np.sqrt(m_ssq / m_ns) if m_ns > 0 else nan)
    return met, status, done


@njit(parallel=True, **_JIT)
def koala_batch(Q, metrics, status, done):
    """(b) over B runs in parallel: Q (B, N_Q) parameter rows; writes metrics (B, 11), status, done."""
    for i in prange(Q.shape[0]):
        met, st, dn = koala_run(Q[i], None)
        for j in range(11):
            metrics[i, j] = met[j]
        status[i] = st
        done[i] = dn


# ============================================================================ Python side

class Lean:
    """A lean kernel bound to one config: `run()` times it, `errors()` gives e_k for the checks."""

    def __init__(self, cfg, kind: str):
        if kind == "ideal":
            self.sp, self.fn = check_ideal(cfg), ideal_run
        elif kind == "koala":
            self.sp, self.fn = check_koala(cfg), koala_run
        else:
            raise ValueError(f"kind must be 'ideal' or 'koala', got {kind!r}")
        self.cfg = cfg
        self.kind = kind
        self.q = params(cfg, self.sp)

    def run(self):
        """Metrics only (what `simulate(record=False)` computes): ({name: value}, status, done)."""
        met, st, dn = self.fn(self.q, None)
        return dict(zip(METRIC_NAMES, met)), STATUS[st], dn

    def errors(self):
        """(e (n + 1, 2) true output errors, metrics dict, status, done)."""
        e = np.full((self.sp.n_samples + 1, 2), np.nan)
        met, st, dn = self.fn(self.q, e)
        return e, dict(zip(METRIC_NAMES, met)), STATUS[st], dn


def batch_params(cfgs) -> np.ndarray:
    """(B, N_Q) parameter rows of koala-lab configs (checked)."""
    Q = np.empty((len(cfgs), N_Q))
    cache: dict = {}
    for i, c in enumerate(cfgs):
        if id(c) not in cache:
            cache[id(c)] = params(c, check_koala(c))
        Q[i] = cache[id(c)]
    return Q


def run_batch(Q):
    """koala_batch over the rows of Q: (metrics (B, 11), status (B,), done (B,))."""
    b = Q.shape[0]
    metrics = np.empty((b, 11))
    status = np.empty(b, dtype=np.int64)
    done = np.empty(b, dtype=np.int64)
    koala_batch(Q, metrics, status, done)
    return metrics, status, done


def check_agreement(lean: Lean, result) -> dict:
    """Check the lean kernel against an ismc `SimulationResult` of the same config (record=True):
    |e_k(lean) - e_k(ismc)| <= AGREEMENT_M for every sample, and the same on the three error
    metrics. Returns {"max_abs_error_diff_m", "max_metric_diff_m", "bit_identical"}; raises
    AssertionError naming what disagrees."""
    e, met, st, dn = lean.errors()
    if st != result.status or dn != result.samples_done:
        raise AssertionError(f"lean {lean.kind}: status {st} after {dn} samples, ismc {result.status} "
                             f"after {result.samples_done}")
    ref = np.asarray(result.error)
    de = float(np.nanmax(np.abs(e - ref))) if e.size else 0.0
    if not de <= AGREEMENT_M:
        raise AssertionError(f"lean {lean.kind}: error trajectory differs from ismc's by {de:.3g} m "
                             f"(> {AGREEMENT_M:g} m)")
    dm = 0.0
    for k in ERROR_METRICS:
        a, b = met[k], result.kernel_metrics[k]
        if a != a and b != b:
            continue
        d = abs(a - b)
        dm = max(dm, d)
        if not d <= AGREEMENT_M:
            raise AssertionError(f"lean {lean.kind}: {k} = {a!r} vs ismc {b!r} (|d| = {d:.3g} m)")
    same = bool(np.array_equal(e, ref)) and all(
        met[k] == result.kernel_metrics[k] or (met[k] != met[k] and result.kernel_metrics[k] != result.kernel_metrics[k])
        for k in METRIC_NAMES)
    return {"max_abs_error_diff_m": de, "max_metric_diff_m": dm, "bit_identical": same}
