"""The tabulated reference: a C2 cubic spline through samples, packed into one float vector.

A table of n + 1 samples (t_i, y_i) with t strictly increasing is fitted by the *clamped*
cubic spline: on [t_i, t_i+1] each coordinate is y(t) = a0 + a1 tau + a2 tau^2 + a3 tau^3,
tau = t - t_i, with y, y' and y'' continuous at every interior knot and y'(t_0), y'(t_n)
given (the "end velocities"). Its derivatives are exact (the polynomial's own), so the
controllers get y_d' and y_d'' without any finite difference; y_d''' is piecewise constant.

Packed layout (`pack_table`), read by `table_reference` in the compiled kernel:

    p[0] = n (segments), p[1] = t_0, p[2] = t_n, p[3:6] = 0, p[6] = kind code (TABLE),
    p[7 : 8 + n]          the knots t_0 .. t_n,
    p[8 + n + 8 i : ...]  segment i's (a0, a1, a2, a3) for y_1, then for y_2.

Outside [t_0, t_n] the reference holds its end point at rest (zero velocity and acceleration):
defined, never NaN; a simulation is refused a t_end beyond t_n (`SimulationConfig`), so only a
hand-driven StepController (or t < t_0) meets the hold.
"""
from __future__ import annotations

import numpy as np

from ismc._jit import jitable

#: Slots before the table (as for every reference: 6 parameters, then the kind code).
TABLE_HEADER = 7


@jitable
def table_reference(p, t):
    """(y_1, y_2, y_1', y_2', y_1'', y_2'') of the packed table p at a scalar time t [s].

    The segment is found by bisection on the knots (O(log n)); before t_0 and after t_n the
    end point is held at rest."""
    n = int(p[0])
    k0 = TABLE_HEADER
    c0 = k0 + n + 1
    if t < p[1]:
        b = c0
        return (p[b], p[b + 4], 0.0, 0.0, 0.0, 0.0)
    if t > p[2]:
        b = c0 + 8 * (n - 1)
        tau = p[k0 + n] - p[k0 + n - 1]
        return (p[b] + tau * (p[b + 1] + tau * (p[b + 2] + tau * p[b + 3])),
                p[b + 4] + tau * (p[b + 5] + tau * (p[b + 6] + tau * p[b + 7])), 0.0, 0.0, 0.0, 0.0)
    lo = 0
    hi = n  # invariant: knot[lo] <= t, and t < knot[hi] or hi = n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if p[k0 + mid] <= t:
            lo = mid
        else:
            hi = mid
    tau = t - p[k0 + lo]
    b = c0 + 8 * lo
    a0, a1, a2, a3 = p[b], p[b + 1], p[b + 2], p[b + 3]
    d0, d1, d2, d3 = p[b + 4], p[b + 5], p[b + 6], p[b + 7]
    return (a0 + tau * (a1 + tau * (a2 + tau * a3)),
            d0 + tau * (d1 + tau * (d2 + tau * d3)),
            a1 + tau * (2.0 * a2 + 3.0 * tau * a3),
            d1 + tau * (2.0 * d2 + 3.0 * tau * d3),
            2.0 * a2 + 6.0 * tau * a3,
            2.0 * d2 + 6.0 * tau * d3)


def clamped_slopes(t: np.ndarray, y: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Knot slopes m (n + 1, d) of the clamped C2 cubic spline through (t (n + 1,), y (n + 1, d))
    with m_0 = start, m_n = end (each (d,)).

    Continuity of y'' at interior knot i gives the tridiagonal system (de Boor, "A Practical
    Guide to Splines", ch. IV):  h_i m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_{i-1} m_{i+1}
    = 3 (h_i delta_{i-1} + h_{i-1} delta_i),  h_i = t_{i+1} - t_i,  delta_i = (y_{i+1} - y_i) / h_i.
    It is strictly diagonally dominant, so the Thomas algorithm (no pivoting) is stable."""
    n = len(t) - 1
    h = np.diff(t)
    delta = np.diff(y, axis=0) / h[:, None]
    m = np.empty_like(y)
    m[0] = start
    m[n] = end
    if n == 1:
        return m
    k = n - 1  # unknowns m_1 .. m_{n-1}
    sub = h[1:n].copy()          # coefficient of m_{i-1} in row i (i = 1 .. n-1)
    diag = 2.0 * (h[:n - 1] + h[1:n])
    sup = h[:n - 1].copy()       # coefficient of m_{i+1}
    rhs = 3.0 * (h[1:n, None] * delta[:n - 1] + h[:n - 1, None] * delta[1:n])
    rhs[0] -= sub[0] * m[0]
    rhs[k - 1] -= sup[k - 1] * m[n]
    # forward sweep, then back substitution
    for i in range(1, k):
        w = sub[i] / diag[i - 1]
        diag[i] -= w * sup[i - 1]
        rhs[i] -= w * rhs[i - 1]
    x = np.empty((k, y.shape[1]))
    x[k - 1] = rhs[k - 1] / diag[k - 1]
    for i in range(k - 2, -1, -1):
        x[i] = (rhs[i] - sup[i] * x[i + 1]) / diag[i]
    m[1:n] = x
    return m


def hermite_coefficients(t: np.ndarray, y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(n, d, 4) power-basis coefficients (a0, a1, a2, a3) in tau = t - t_i of the cubic
    Hermite segments with values y and slopes m at the knots."""
    h = np.diff(t)[:, None]
    delta = np.diff(y, axis=0) / h
    a0 = y[:-1]
    a1 = m[:-1]
    a2 = (3.0 * delta - 2.0 * m[:-1] - m[1:]) / h
    a3 = (m[:-1] + m[1:] - 2.0 * delta) / (h * h)
    return np.stack([a0, a1, a2, a3], -1)


def pack_table(t, y, start_velocity, end_velocity, kind: int) -> np.ndarray:
    """The packed vector (TABLE_HEADER + (n + 1) + 8 n,) of the clamped spline through
    t (n + 1,) [s], y (n + 1, 2) [m] with end velocities start_velocity, end_velocity (2,) [m/s]."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t) - 1
    m = clamped_slopes(t, y, np.asarray(start_velocity, float), np.asarray(end_velocity, float))
    coef = hermite_coefficients(t, y, m)          # (n, 2, 4)
    out = np.zeros(TABLE_HEADER + n + 1 + 8 * n)
    out[0] = n
    out[1] = t[0]
    out[2] = t[-1]
    out[TABLE_HEADER - 1] = float(kind)
    out[TABLE_HEADER:TABLE_HEADER + n + 1] = t
    out[TABLE_HEADER + n + 1:] = coef.reshape(n, 8).ravel()
    return out
