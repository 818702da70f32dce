"""One controller sample: the law, then the command stage, then the law's commit.

Template module (see `ismc.simulation.kernel.specialize`): `law_init`, `law_update` and
`law_commit` are the functions of the kernel key's law; COMMAND chooses torque or speed
set-points. The step API (`ismc.simulation.step`) calls these very functions, so it gives the
simulator's commands bit for bit.

Never a NaN command: when the measurement is physically impossible (a speed beyond
`MAX_PLAUSIBLE_SPEED`) or the law's command is not finite (finite but huge inputs overflow, e.g.
omega^2 L in the drift for omega = 1e200), the sample is a *safe stop*: zero torques (or zero
speed set-points, from which the next sample integrates again), the law's state is not
committed with the unusable sample, and info's ``safe_stop`` is 1 (the simulator then stops
the run with status "safe-stop").
"""
import numpy as np
from numba import njit

from ismc.control.command import MAX_PLAUSIBLE_SPEED, speed_command, torque_command_within, velocity_command
from ismc.control.laws.base import output_errors
from ismc.control.traction_control import rate_limit, traction_commit, traction_init, traction_observe

# --- specialization (replaced in generated kernels) ---
from ismc.simulation.kernel.flags import CMD_SPEED, CMD_TORQUE, COMMAND, NOMINAL, law_commit, law_init, law_update
# --- end specialization ---

_JIT = dict(cache=True, nogil=True, error_model="numpy", inline="always")  # inlined into the controller: shared trig and errors fold


@njit(**_JIT)
def controller_init(cp, t, m, r):
    """-> (law state, command state): the law's own start; the command state is the speed
    set-points starting from the measured velocity (speed robots), then the traction state
    (`ismc.control.traction_control`, N_TRACTION values)."""
    return law_init(cp, t, m, r), (m[3], m[4]) + traction_init(cp, m)


@njit(**_JIT)
def plausible(cp, m):
    """False for a measured speed no wheeled robot reaches: |v| or the rim speed |omega| D / 2
    beyond MAX_PLAUSIBLE_SPEED [m/s] (NaN is not plausible either)."""
    return abs(m[3]) <= MAX_PLAUSIBLE_SPEED and abs(0.5 * cp.axle_length * m[4]) <= MAX_PLAUSIBLE_SPEED


@njit(**_JIT)
def controller_update(cp, st, cs, t, m, r):
    """-> (cmd_r, cmd_l, law state, command state, info (layout.INFO order)). The command is
    wheel torques [N m], or rim-speed set-points [m/s] for a speed robot. The command state is
    the (v, omega) set-point sent [m/s, rad/s] (speed robots), then the traction state. On
    torque robots the traction control (`ismc.control.traction_control`) sees the measurement
    first: the law gets the bridged one, and the torques keep within the learned limit."""
    tc = cs[2:]
    usable = plausible(cp, m)
    # a NOMINAL kernel never runs an acting traction control (`packing.kernel_key`): folded away
    if not NOMINAL and COMMAND == CMD_TORQUE and usable:
        m, slip_r, slip_l, bridged, tc = traction_observe(cp, tc, m)
    else:
        slip_r = 0.0
        slip_l = 0.0
        bridged = 0.0
    e1, e2, _, _ = output_errors(cp.lookahead, m, r)
    u1, u2, s1, s2, z1, z2, gain = law_update(cp, st, t, m, r)
    if COMMAND == CMD_TORQUE:
        cmd_r, cmd_l, ur, wr, scale = torque_command_within(cp, u1, u2, cp.torque_limit if NOMINAL else tc[6])
        cs_new = (cs[0], cs[1])
    elif COMMAND == CMD_SPEED:  # the learned limit as the set-points' rate (a soft start)
        if NOMINAL:
            rate = 1.0
        else:
            u1, u2, tc, rate = rate_limit(cp, tc, u1, u2)
        cmd_r, cmd_l, vn, wn, ur, wr, scale = speed_command(cp, cs[0], cs[1], m[3], m[4], u1, u2)
        scale *= rate
        cs_new = (vn, wn)
    else:  # CMD_VELOCITY: (u1, u2) is the law's (v, omega) set-point; commit gets the realized one
        cmd_r, cmd_l, ur, wr, scale = velocity_command(cp, u1, u2)
        cs_new = (ur, wr)
    saturated = scale < 1.0
    if usable and np.isfinite(cmd_r) and np.isfinite(cmd_l) and np.isfinite(ur) and np.isfinite(wr):
        st = law_commit(cp, st, t, m, r, saturated, ur, wr)
        safe_stop = 0.0
    else:  # a safe stop: no torque, or speed set-points of zero
        cmd_r = 0.0
        cmd_l = 0.0
        if COMMAND != CMD_TORQUE:
            cs_new = (0.0, 0.0)
        safe_stop = 1.0
    if not NOMINAL and COMMAND == CMD_TORQUE:
        tc = traction_commit(tc, cmd_r, cmd_l)
    return cmd_r, cmd_l, st, cs_new + tc, (e1, e2, s1, s2, z1, z2, 1.0 if saturated else 0.0, gain, safe_stop,
                                           slip_r, slip_l, bridged, tc[6], m[0], m[1], m[2], m[3], m[4])
