"""The sampled-data loop: sense -> law -> hold and integrate -> record.

Template module (see `ismc.simulation.kernel.specialize`). Every Ts the controller reads the
(possibly quantized, noisy, delayed) measurement and computes its command; the command is held
(zero-order hold) while the plant is integrated by RK4 in `substeps` equal steps. A command
latency makes the previous command act until t_k + latency (the substep that straddles it is
split exactly); an on-board speed loop runs `ticks` times per sample. `run_one` serves the
single-run and the batch entry points, so a run inside a batch is bit for bit the run alone.
"""
import numpy as np
from numba import njit

from ismc.control.linearization import output
from ismc.models.layers.actuator import clip_symmetric
from ismc.models.layers.sensors import TWO_PI, pulses
from ismc.models.layers.speed_interface import (SPEED_LAG, SPEED_OFF, SPEED_PI, SPEED_PID, firmware_pid, pi_torque,
                                               quantize_speed, voltage_torque)
from ismc.models.robot import torques_from_force_moment, wheel_speeds
from ismc.references.trajectories import evaluate_reference
from ismc.simulation import metrics as M
from ismc.simulation.layout import (I_SAFE_STOP, N_INFO, N_MEAS, N_REC, N_STATE, R_CMD, R_E, R_GAIN,
                                    R_BRIDGED, R_MEAS, R_S, R_SAT, R_SEEN, R_SLIP, R_STATE, R_T, R_TLIMIT, R_Y, R_YD, STATUS_DIVERGED,
                                    STATUS_NONFINITE, STATUS_OK, STATUS_RUNAWAY, STATUS_SAFE_STOP, X_PHI_L, X_PHI_R, X_TAU_L, X_TAU_R, X_V,
                                    X_W, X_X, X_Y, X_TH)

# --- specialization (replaced in generated kernels) ---
from ismc.simulation.kernel.controller import controller_init, controller_update
from ismc.simulation.kernel.flags import HAS_TRACTION, NOMINAL
from ismc.simulation.kernel.integrator import initial_state, rk4_step, with_torques
from ismc.simulation.kernel.plant import layer_switches, rhs
from ismc.simulation.kernel.sensors import measure, odometry_init
# --- end specialization ---

_JIT = dict(cache=True, nogil=True, error_model="numpy")


@njit(**_JIT)
def fold_sample(acc, rec, k, record, x, t, ts, window_start, e1, e2, info, rr, rl, ax, with_torque):
    """Store the plant state of sample k (when recording) and fold the sample into the metrics."""
    if record:
        for i in range(len(x)):
            rec[k, R_STATE + i] = x[i]
        for i in range(len(x), N_STATE):  # the states this plant does not have (no traction)
            rec[k, R_STATE + i] = 0.0
    pd_r, pd_l = wheel_speeds(x[X_V], x[X_W], rr, rl, ax)
    M.acc_update(acc, t, ts, window_start, e1, e2, x[X_TAU_R], x[X_TAU_L], pd_r, pd_l,
                 info[6], info[2], info[3], with_torque)


@njit(**_JIT)
def run_one(pp, cp, rp, x0, n_samples, substeps, ticks, seed, window_start, max_error, max_speed,
            record, rec, metrics_out):
    """One run of n_samples control periods. Writes rows 0..n_samples of rec (N_REC columns)
    when `record`, the metrics into metrics_out (N_METRICS,), and returns (status, samples done)."""
    np.random.seed(seed)
    ts = cp.ts
    h = ts / substeps
    per_tick = substeps // ticks
    dt_tick = ts / ticks
    rr = pp.robot_wheel_radius_right
    rl = pp.robot_wheel_radius_left
    ax = pp.robot_axle_length
    tlim = pp.actuator_torque_limit
    lk = cp.lookahead
    latency = pp.link_command_latency
    delay = int(pp.link_delay_samples)
    unit = pp.speed_interface_unit
    max_units = pp.speed_interface_max_units
    # the run-time layer switches (packing.SWITCHES), read once: predictable branches in the loop
    # (constants in a NOMINAL kernel, whose code then has none of these layers)
    has_lag = not NOMINAL and pp.on_lag != 0.0
    encoders = not NOMINAL and pp.on_encoders != 0.0
    delayed = not NOMINAL and pp.on_delay != 0.0
    latent = not NOMINAL and pp.on_latency != 0.0
    ref_kind = int(rp[6])
    sw = layer_switches(pp)
    speed_mode = sw[4]  # SPEED_OFF, or the on-board loop's mode (a constant on torque robots)
    if HAS_TRACTION:  # the wheels start rolling with the body
        spin_r, spin_l = wheel_speeds(x0[3], x0[4], rr, rl, ax)
    else:
        spin_r = None
        spin_l = None
    x = initial_state(x0, spin_r, spin_l)
    odo = odometry_init(pp, x)
    buf = np.zeros((delay + 1 if delayed else 1, N_MEAS))
    acc = np.zeros(M.N_ACC)
    old_r = 0.0
    old_l = 0.0
    pi_int_r = 0.0
    pi_int_l = 0.0
    fw_prev_r = 0.0  # the firmware PID's previous error [pulses/tick]
    fw_prev_l = 0.0
    fw_div = 2.0 ** pp.speed_interface_pid_shift
    last_r = 0.0
    last_l = 0.0
    # typed placeholders for the controller's state (numba needs them typed before the loop);
    # the real start is computed at k = 0 from the first measurement
    st, cs = controller_init(cp, 0.0, (x0[0], x0[1], x0[2], x0[3], x0[4]),
                             evaluate_reference(ref_kind, rp, 0.0))
    status = STATUS_OK
    done = 0
    for k in range(n_samples + 1):
        t = k * ts
        meas, odo = measure(pp, x, ts, odo, k == 0)
        if delayed:
            slot = k % (delay + 1)
            for i in range(N_MEAS):
                buf[slot, i] = meas[i]
            row_sensed = buf[(k - delay) % (delay + 1)] if k >= delay else buf[0]
            sensed = (row_sensed[0], row_sensed[1], row_sensed[2], row_sensed[3], row_sensed[4])
        else:
            sensed = meas
        ref = evaluate_reference(ref_kind, rp, t)
        if k == 0:
            st, cs = controller_init(cp, t, sensed, ref)
        cmd_r, cmd_l, st, cs, info = controller_update(cp, st, cs, t, sensed, ref)
        if speed_mode != SPEED_OFF:
            cmd_r = quantize_speed(cmd_r, unit, max_units) * unit
            cmd_l = quantize_speed(cmd_l, unit, max_units) * unit
        if k == 0:  # before the first command there is none older to hold
            old_r = cmd_r
            old_l = cmd_l
        # what acts at t_k: the previous command while the new one is in flight
        if latent:
            act_r = old_r
            act_l = old_l
        else:
            act_r = cmd_r
            act_l = cmd_l
        if speed_mode == SPEED_OFF and not has_lag:
            x = with_torques(x, clip_symmetric(act_r, tlim), clip_symmetric(act_l, tlim))
        if speed_mode == SPEED_LAG:  # report the torques that produce the lagged response
            dx = rhs(pp, sw, t, x, act_r, act_l)
            tr, tl = torques_from_force_moment(pp.robot_mass * dx[X_V], pp.robot_inertia * dx[X_W],
                                               rr, rl, ax)
            x = with_torques(x, tr, tl)
        y1, y2 = output(x[X_X], x[X_Y], x[X_TH], lk)
        e1 = y1 - ref[0]
        e2 = y2 - ref[1]
        if record:
            row = rec[k]
            row[R_T] = t
            row[R_CMD] = cmd_r
            row[R_CMD + 1] = cmd_l
            row[R_Y] = y1
            row[R_Y + 1] = y2
            row[R_YD] = ref[0]
            row[R_YD + 1] = ref[1]
            row[R_E] = e1
            row[R_E + 1] = e2
            row[R_S] = info[2]
            row[R_S + 1] = info[3]
            for i in range(N_MEAS):
                row[R_MEAS + i] = sensed[i]
                row[R_SEEN + i] = info[13 + i]
            row[R_SAT] = info[6]
            row[R_GAIN] = info[7]
            row[R_SLIP] = info[9]
            row[R_SLIP + 1] = info[10]
            row[R_BRIDGED] = info[11]
            row[R_TLIMIT] = info[12]
        if k == n_samples:
            fold_sample(acc, rec, k, record, x, t, ts, window_start, e1, e2, info, rr, rl, ax, False)
            break
        # hold the command over [t_k, t_k+1); it acts from t_switch = t_k + latency
        t_switch = t + latency
        for j in range(ticks):
            tj = t + j * dt_tick
            if speed_mode == SPEED_PI or speed_mode == SPEED_PID:
                if latent:
                    tgt_r = cmd_r if tj >= t_switch else old_r
                    tgt_l = cmd_l if tj >= t_switch else old_l
                else:
                    tgt_r = cmd_r
                    tgt_l = cmd_l
                if encoders:  # the rim speed from the encoder increment over the last tick
                    ppr = pp.sensors_encoder_ppr
                    pr_r = TWO_PI * rr / ppr / dt_tick  # [m/s] per pulse per tick
                    pr_l = TWO_PI * rl / ppr / dt_tick
                    cr = pulses(x[X_PHI_R], ppr)
                    cl = pulses(x[X_PHI_L], ppr)
                    if k == 0 and j == 0:
                        last_r = cr
                        last_l = cl
                        sp_r, sp_l = wheel_speeds(x[X_V], x[X_W], 1.0, 1.0, ax)
                    else:
                        sp_r = (cr - last_r) * pr_r
                        sp_l = (cl - last_l) * pr_l
                    last_r = cr
                    last_l = cl
                else:  # without encoders the firmware's speed unit is the command unit
                    pr_r = unit
                    pr_l = unit
                    sp_r, sp_l = wheel_speeds(x[X_V], x[X_W], 1.0, 1.0, ax)
                if speed_mode == SPEED_PI:
                    tq_r, pi_int_r = pi_torque(tgt_r - sp_r, pi_int_r, pp.speed_interface_kp,
                                               pp.speed_interface_ki, tlim, dt_tick)
                    tq_l, pi_int_l = pi_torque(tgt_l - sp_l, pi_int_l, pp.speed_interface_kp,
                                               pp.speed_interface_ki, tlim, dt_tick)
                    if not has_lag:
                        x = with_torques(x, tq_r, tq_l)
                    u_r = tq_r
                    u_l = tq_l
                else:  # the firmware PID in pulses per tick; its output is a PWM duty
                    er = (tgt_r - sp_r) / pr_r
                    el = (tgt_l - sp_l) / pr_l
                    tq_r, pi_int_r = firmware_pid(er, pi_int_r, fw_prev_r, pp.speed_interface_fw_kp,
                                                  pp.speed_interface_fw_ki, pp.speed_interface_fw_kd,
                                                  fw_div, pp.speed_interface_pwm_max)
                    tq_l, pi_int_l = firmware_pid(el, pi_int_l, fw_prev_l, pp.speed_interface_fw_kp,
                                                  pp.speed_interface_fw_ki, pp.speed_interface_fw_kd,
                                                  fw_div, pp.speed_interface_pwm_max)
                    fw_prev_r = er
                    fw_prev_l = el
                    if not has_lag:  # report the torque at the tick's wheel speeds
                        pd_r, pd_l = wheel_speeds(x[X_V], x[X_W], rr, rl, ax)
                        x = with_torques(x, voltage_torque(tq_r, pd_r, pp.actuator_stall_torque,
                                                           pp.actuator_no_load_speed, tlim),
                                         voltage_torque(tq_l, pd_l, pp.actuator_stall_torque,
                                                        pp.actuator_no_load_speed, tlim))
                    u_r = tq_r
                    u_l = tq_l
                o_r = u_r
                o_l = u_l
            elif speed_mode == SPEED_LAG:
                u_r = cmd_r
                u_l = cmd_l
                o_r = old_r
                o_l = old_l
            else:
                u_r = clip_symmetric(cmd_r, tlim)
                u_l = clip_symmetric(cmd_l, tlim)
                o_r = clip_symmetric(old_r, tlim)
                o_l = clip_symmetric(old_l, tlim)
            if j == 0:  # the state at t_k, with the torques that act from t_k
                fold_sample(acc, rec, k, record, x, t, ts, window_start, e1, e2, info, rr, rl, ax, True)
            for mm in range(per_tick):
                t0 = tj + mm * h
                # with a latency, the previous command acts until t_switch and the new one after:
                # the substep that straddles t_switch is two pieces. One rk4 call site for all
                # cases (an inlined RK4 written three times costs three times its compile)
                if not latent or t0 >= t_switch:
                    pieces = 1
                    h1 = h
                else:
                    pieces = 1 if t0 + h <= t_switch else 2
                    h1 = h if pieces == 1 else t_switch - t0
                for piece in range(pieces):
                    if piece == 0:
                        ta = t0
                        ha = h1
                        if not latent or t0 >= t_switch:
                            va = u_r
                            wa = u_l
                        else:
                            va = o_r
                            wa = o_l
                    else:
                        ta = t_switch
                        ha = h - h1
                        va = u_r
                        wa = u_l
                    x = rk4_step(pp, sw, ta, x, ha, va, wa)
        old_r = cmd_r
        old_l = cmd_l
        done = k + 1
        finite = True
        for i in range(len(x)):
            if not np.isfinite(x[i]):
                finite = False
        if not finite:
            status = STATUS_NONFINITE
            break
        if abs(e1) > max_error or abs(e2) > max_error:
            status = STATUS_DIVERGED
            break
        if abs(x[X_V]) > max_speed or abs(0.5 * ax * x[X_W]) > max_speed:
            status = STATUS_RUNAWAY
            break
        if info[I_SAFE_STOP] != 0.0:  # the controller could not use its measurement: it stopped
            status = STATUS_SAFE_STOP
            break
    if record and status != STATUS_OK:
        for kk in range(done + 1, n_samples + 1):
            for i in range(N_REC):
                rec[kk, i] = np.nan
    M.acc_finalize(acc, metrics_out)
    return status, done


@njit(**_JIT)
def batch_kernel(PP, CP, RP, X0, n_samples, substeps, ticks, seeds, window_start, max_error, max_speed,
                 rec_index, records, metrics, status, done, lo, hi):
    """Runs lo..hi-1 of a batch, one after the other; the per-run scalars are (B,) arrays. Run i
    writes its record into records[rec_index[i], :n_samples[i] + 1] when rec_index[i] >= 0; its
    metrics into metrics[i], status[i], done[i]. The one entry point of the loop: `simulate` is a
    batch of one, and `simulate_batch` runs disjoint ranges in threads (nogil), so no parallel
    (parfor) variant of the loop is compiled."""
    dummy = np.empty((1, N_REC))
    for i in range(lo, hi):
        ri = rec_index[i]
        keep = ri >= 0
        rec = records[ri] if keep else dummy
        # one call site with a run-time flag: a literal True/False would compile run_one twice
        st, dn = run_one(PP[i], CP[i], RP[i], X0[i], n_samples[i], substeps[i], ticks[i], seeds[i],
                         window_start[i], max_error[i], max_speed[i], keep, rec, metrics[i])
        status[i] = st
        done[i] = dn


@njit(**_JIT)
def step_init(cp, rp, t, m):
    """The step API's start: (law state, command state) from the measurement m at time t."""
    return controller_init(cp, t, m, evaluate_reference(int(rp[6]), rp, t))


@njit(**_JIT)
def step_update(cp, rp, st, cs, t, m):
    """The step API's sample: exactly the loop's controller call, reference included."""
    return controller_update(cp, st, cs, t, m, evaluate_reference(int(rp[6]), rp, t))
