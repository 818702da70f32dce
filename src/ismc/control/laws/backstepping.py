"""Fierro & Lewis (1997) dynamic backstepping of Kanayama's kinematic law into the dynamics.

Source: R. Fierro, F. L. Lewis, "Control of a nonholonomic mobile robot: backstepping kinematics
into dynamics", Journal of Robotic Systems 14(3), 1997, pp. 149-163. The kinematic part, the
posture error (e_x, e_y, e_theta), the auxiliary velocity command v_c = (v_c, omega_c) and its
analytic derivative v_c' are those of `ismc.control.laws.kanayama` (same functions, same gains).

**Backstepping.** Let eps = v_c - v be the velocity error (Fierro-Lewis's e_c). With the robot's
(v, omega) = v_c - eps instead of v_c, Kanayama's V1 = (e_x^2 + e_y^2)/2 + (1 - cos e_theta)/k_y has

    V1' = -k_x e_x^2 - v_d (k_theta/k_y) sin^2 e_theta + e_x eps_v + (sin e_theta / k_y) eps_omega,

two cross terms that the kinematic law alone leaves. Add the velocity error to the Lyapunov
function with weights 1/c_v [s^2] and 1/c_w [s^2 / m^2]:

    V2 = V1 + eps_v^2 / (2 c_v) + eps_omega^2 / (2 c_w),      eps' = v_c' - u  (nominal model, J u = G^T B tau).

The pseudo-acceleration

    u = v_c' + k_v (v_c - v) + (kc e_x,  kc_theta sin e_theta),     kc = c_v,  kc_theta = c_w / k_y,

cancels both cross terms exactly and leaves

    V2' = -k_x e_x^2 - v_d (k_theta/k_y) sin^2 e_theta - k_v (eps_v^2 / c_v + eps_omega^2 / c_w) <= 0,

so the closed loop is stable for any k_v > 0 (no "k_v large enough" argument), and the torque
is Fierro-Lewis's tau = (G^T B)^-1 J u (the command stage, eq. 4, m(q, v) = 0 for the
unicycle). Without the cross terms (kc = kc_theta = 0) this is `kanayama`.

**Gains.** kx, ky, ktheta, kv: Kanayama's (`Kanayama.critically_damped(rate=2, speed=0.25, kv=10)`).
kc: linearized on a straight stretch, (e_x, eps_v) obey e_x' = -kx e_x + eps_v,
eps_v' = -kc e_x - kv eps_v, i.e. s^2 + (kx + kv) s + kx kv + kc; kc = (kv - kx)^2 / 4 = 16 1/s^2
makes that pair critically damped at -(kx + kv)/2 = -6 1/s instead of Kanayama's -kx = -2 1/s:
the position gain of the along-track loop goes from kv kx = 20 to 36 1/s^2, so a constant
disturbance acceleration d leaves e_x ~ d / 36 instead of d / 20. kc_theta: any value > 0
makes V2 a Lyapunov function, but the linearization (`kanayama.error_dynamics_matrix`) shows
that the heading cross term only slows the lateral mode (it pulls e_theta to 0, and the
lateral error is corrected *through* e_theta): at 0.25 m/s the slowest lateral pole is -2.0,
-1.68, -1.57, -1.42 1/s for kc_theta = 0, 0.5, 1, 2 1/s^2. We take kc_theta = 0.5 1/s^2, the
smallest round value that keeps the proof, at a 16 % slower lateral mode.

**Saturation.** As for `kanayama`: the state is the desired heading theta_d, a function of the
reference alone, and v_c' is analytic from the measured state, so a scaled command winds
nothing up.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ismc.control.laws import kanayama as _kin
from ismc.control.laws.base import NAN
from ismc.control.linearization import output_acceleration
from ismc.schema import NonNegative, Positive, params

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold


@params
class Backstepping:
    """Fierro-Lewis backstepping on Kanayama's law: the kinematic gains kx [1/s], ky [1/m^2],
    ktheta [1/m], the velocity loop kv [1/s] (all > 0), and the Lyapunov cross-term gains kc
    [1/s^2] (along-track: u_v += kc e_x) and kc_theta [1/s^2] (heading: u_omega += kc_theta
    sin e_theta), both >= 0 (> 0 for the Lyapunov proof; 0 and 0 is `kanayama`)."""

    kx: Positive = 2.0             # [1/s]
    ky: Positive = 64.0            # [1/m^2]
    ktheta: Positive = 16.0        # [1/m]
    kv: Positive = 10.0            # [1/s]
    kc: NonNegative = 16.0         # [1/s^2], (kv - kx)^2 / 4
    kc_theta: NonNegative = 0.5    # [1/s^2]

    @classmethod
    def designed(cls, *, rate: float = _kin.DESIGN_RATE, speed: float = _kin.DESIGN_SPEED,
                 kv: float = _kin.DESIGN_KV, kc_theta: float = 0.5) -> "Backstepping":
        """Kanayama's critically damped gains for (rate, speed, kv), and kc = (kv - kx)^2 / 4,
        which makes the along-track pair (e_x, eps_v) critically damped at -(kx + kv)/2."""
        k = _kin.Kanayama.critically_damped(rate=rate, speed=speed, kv=kv)
        return cls(kx=k.kx, ky=k.ky, ktheta=k.ktheta, kv=k.kv, kc=(k.kv - k.kx) ** 2 / 4.0,
                   kc_theta=kc_theta)


Params = Backstepping
NAMES = {"backstepping": Backstepping}


class State(NamedTuple):
    """theta_d: the heading of the feasible desired posture (see `kanayama`) [rad]."""

    theta_d: float


@njit(**_JIT)
def init(cp, t, m, r):
    """The desired heading theta_d(0): the reference's tangent at t = 0."""
    return State(_kin.tangent_heading(r))


@njit(**_JIT)
def update(cp, st, t, m, r):
    """u = v_c' + kv (v_c - v) + (kc e_x, kc_theta sin e_theta); reports the realized output
    acceleration z = F + D u on the nominal model [m/s^2]."""
    vc, wc, dvc, dwc, ex, eth = _kin.kinematic_command(cp, st, m, r)
    u1 = dvc + cp.kv * (vc - m[3]) + cp.kc * ex
    u2 = dwc + cp.kv * (wc - m[4]) + cp.kc_theta * np.sin(eth)
    z1, z2 = output_acceleration(m[2], m[3], m[4], u1, u2, cp.lookahead)
    return u1, u2, NAN, NAN, z1, z2, NAN


@njit(**_JIT)
def commit(cp, st, t, m, r, saturated, ur, wr):
    """Advances theta_d along the reference; nothing here depends on the command."""
    return State(_kin.advance_heading(cp, st.theta_d, r))
