"""The command stage: a law's pseudo-acceleration u = (v', omega') made into what the robot takes.

- torque robots: tau = (G^T B)^-1 J u (eq. 4, nominal model), scaled to the torque limit (the
  controller's `wheel_torque_limit`: the driver's limit, or the traction limit mu N R of its
  nominal model when that is smaller, so no wheel is asked for more than the floor can take);
- speed robots (set-points through an on-board speed loop): the pseudo-acceleration is
  integrated over Ts into (v, omega) set-points, sent as rim speeds, scaled to the speed limit
  (`speed_command`: where the integration starts and the lead that the on-board loop's lag
  needs are the controller's `speed_anchor` and `speed_lead`);
- velocity-level laws on speed robots (`velocity_command`): the law's output is the (v, omega)
  set-point itself, sent as rim speeds and scaled to the speed limit; nothing is integrated.

Both scale the two wheels by one factor, so the direction of the acceleration is kept, and
return what was realized so the law can hold or feed its integral terms (anti-windup).
"""
from __future__ import annotations

from ismc._jit import jitable
from ismc.control.linearization import linearizing_torques
from ismc.models.robot import wheel_speeds

#: A measured speed beyond this [m/s] (three times the speed of sound) is not a wheeled robot's:
#: the controller answers it with a safe stop (`ismc.simulation.kernel.controller`).
MAX_PLAUSIBLE_SPEED = 1000.0


@jitable
def limit_scale(a, b, limit):
    """The one factor in (0, 1] that brings max(|a|, |b|) within `limit` (1 when it already is):
    every command stage scales both wheels by it, so the direction of the command is kept."""
    peak = max(abs(a), abs(b))
    if peak > limit:
        return limit / peak
    return 1.0


@jitable
def torque_command(cp, u1, u2):
    """-> (tau_r, tau_l [N m], realized u1, u2, scale in (0, 1]), within cp.torque_limit."""
    return torque_command_within(cp, u1, u2, cp.torque_limit)


@jitable
def torque_command_within(cp, u1, u2, limit):
    """`torque_command` within `limit` [N m] (the traction control's learned limit, at most
    cp.torque_limit)."""
    cmd_r, cmd_l = linearizing_torques(u1, u2, cp.mass, cp.inertia, cp.wheel_radius_right,
                                       cp.wheel_radius_left, cp.axle_length)
    scale = limit_scale(cmd_r, cmd_l, limit)
    return cmd_r * scale, cmd_l * scale, u1 * scale, u2 * scale, scale


@jitable
def speed_command(cp, w_v, w_w, mv, mw, u1, u2):
    """Speed set-points for the pseudo-acceleration u = (u1, u2) [m/s^2, rad/s^2].

    (w_v, w_w) [m/s, rad/s] is the host's integrated velocity, the velocity it asked the robot
    to have at t_k; (mv, mw) the measured one (encoder differences over the last sample). With
    anchor a = cp.speed_anchor in [0, 1] and lead T = cp.speed_lead [s]:

        w*      = (1 - a) w_k + a v_meas                 (where the integration starts)
        v_cmd   = w* + (Ts + T) u_k                      (sent, then scaled to the speed limit)
        w_k+1   = w* + Ts u_realized,  u_realized = (v_cmd - w*) / (Ts + T).

    a = 0, T = 0 is the plain integration v_cmd(k+1) = v_cmd(k) + Ts u; a = 1 integrates from
    the measured velocity. T is the on-board loop's ramp lag: a loop that follows a ramp
    set-point r(t) = w + u t at r(t - T) realizes the acceleration u from t_k on when the
    set-point is led by T u.

    -> (rim speed right, left [m/s], w_v, w_w at k+1, realized u1, u2, scale in (0, 1])."""
    ts = cp.ts
    a = cp.speed_anchor
    if a != 0.0:
        w_v = (1.0 - a) * w_v + a * mv
        w_w = (1.0 - a) * w_w + a * mw
    horizon = ts + cp.speed_lead
    vn = w_v + horizon * u1
    wn = w_w + horizon * u2
    sr, sl = wheel_speeds(vn, wn, 1.0, 1.0, cp.axle_length)
    scale = limit_scale(sr, sl, cp.speed_limit)
    vn *= scale
    wn *= scale
    ur = (vn - w_v) / horizon
    wr = (wn - w_w) / horizon
    cmd_r, cmd_l = wheel_speeds(vn, wn, 1.0, 1.0, cp.axle_length)
    return cmd_r, cmd_l, w_v + ts * ur, w_w + ts * wr, ur, wr, scale


@jitable
def velocity_command(cp, v, w):
    """Speed set-points for a velocity-level law's (v [m/s], omega [rad/s]): the rim speeds of
    that velocity, both scaled by one factor to the speed limit.

    -> (rim speed right, left [m/s], realized v, omega, scale in (0, 1])."""
    sr, sl = wheel_speeds(v, w, 1.0, 1.0, cp.axle_length)
    scale = limit_scale(sr, sl, cp.speed_limit)
    v *= scale
    w *= scale
    cmd_r, cmd_l = wheel_speeds(v, w, 1.0, 1.0, cp.axle_length)
    return cmd_r, cmd_l, v, w, scale
