"""Traction control on the controller's side (`ismc.control.traction_control`): the detector on
hand-made slip events (a spin it must flag, a hard but legal acceleration it must not), the
torque cut and the learned limit, the integral hold, the bridged odometry, and the doors
(campaign parameters mu and load_share, the CLI flag, experiment files)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ismc.cli import main
from ismc.control.controller import make_controller
from ismc.control.traction_control import TractionControl
from ismc.errors import ParameterError
from ismc.experiments.parameters import draw_configs, vary
from ismc.experiments.scenarios import paper_experiment
from ismc.references.trajectories import FigureEight
from ismc.simulation.step import StepController

TS = 0.05
LIMIT = 0.3
ON = TractionControl(mode="on", start=1.0)  # the detection and the cut alone, from the driver's limit


def stepper(mode="on", law="pid", **tc):
    """A stepper whose traction control starts at the driver's limit (start=1, unless given), so
    a test sees the detection and the cut on their own; the soft start has its own test."""
    tc = {"start": 1.0, **tc}
    ctrl = make_controller(law, torque_limit=LIMIT, traction_control=TractionControl(mode=mode, **tc))
    return StepController(ctrl, FigureEight(), ts=TS)


def rolling(ctrl, tau_r, tau_l):
    """The nominal rolling robot's (v', omega') [m/s^2, rad/s^2] under the torques, written out
    from the model in the module docstring (an independent copy of `rolling_accel`)."""
    n = ctrl.nominal
    r = 0.5 * (n.wheel_radius_right + n.wheel_radius_left)
    j = ctrl.traction_control.wheel_inertia / r ** 2
    half = 0.5 * n.axle_length
    return ((tau_r + tau_l) / r / (n.mass + 2 * j),
            half * (tau_r - tau_l) / r / (n.inertia + 2 * j * half ** 2))


def advance(m, dv, dw):
    """The measurement one sample later for a robot whose (v, omega) changed by (dv, dw) over it."""
    v, w = m[3] + dv, m[4] + dw
    th = m[2] + w * TS
    mid = m[2] + 0.5 * w * TS
    return (m[0] + v * TS * math.cos(mid), m[1] + v * TS * math.sin(mid), th, v, w)


def first_two(step, factor):
    """Sample 0 from rest, then sample 1 with the robot accelerated at `factor` times the
    nominal rolling rate under sample 0's torques (held over the sample)."""
    m0 = (0.0, 0.0, 0.0, 0.0, 0.0)
    state = step.init(0.0, m0)
    cmd0, state, info0 = step.update(0.0, m0, state)
    dv, dw = rolling(step.controller, *cmd0)
    m1 = advance(m0, factor * dv * TS, factor * dw * TS)
    cmd1, state1, info1 = step.update(TS, m1, state)
    return cmd0, m1, cmd1, state, state1, info0, info1


def test_spin_flagged_and_hard_legal_acceleration_not():
    step = stepper()
    cmd0, m1, cmd1, _, _, info0, info1 = first_two(step, 1.0)
    assert max(abs(cmd0)) == pytest.approx(LIMIT)  # the start is saturated: the hardest push there is
    assert not info0["slip"].any() and not info1["slip"].any()
    # a robot half the nominal mass's worth faster (within margin 1.0: up to twice) is still legal
    assert not first_two(step, 1.9)[-1]["slip"].any()
    # a spin: the rims ran at three times what the torque can do to a rolling robot; the wheel
    # pushing at the limit (the right one, the start turns left) is flagged, the other is not
    # tested (a wheel below the limit is not where the grip is probed)
    cmd0, _, _, _, _, _, info = first_two(step, 3.0)
    assert abs(cmd0[0]) == max(abs(cmd0)) > abs(cmd0[1])
    assert info["slip"].tolist() == [True, False] and info["bridged"]
    # the threshold is the model's: a robot told a 5x wider margin takes the same spin as legal
    assert not first_two(stepper(margin=5.0), 3.0)[-1]["slip"].any()


def fresh(step, state):
    """state with the traction part of a stepper that never saw a slip (its limit the driver's)."""
    return state._replace(traction=step.init(0.0, (0.0, 0.0, 0.0, 0.0, 0.0)).traction)


def on_reference(t, lookahead=0.1):
    """A measurement whose output point is on the reference at t, moving with it (e = e' = 0)."""
    from ismc.references.trajectories import evaluate_reference
    ref = FigureEight()
    yd1, yd2, dy1, dy2, *_ = evaluate_reference(ref.kind, ref.vector(), t)
    th = math.atan2(dy2, dy1)
    return (yd1 - lookahead * math.cos(th), yd2 - lookahead * math.sin(th), th, math.hypot(dy1, dy2), 0.0)


def test_torque_cut_to_the_learned_limit_both_wheels_alike():
    step = stepper()
    cmd0, m1, cmd1, _, state1, _, info1 = first_two(step, 3.0)
    onset = max(abs(cmd0))
    assert info1["traction_limit"] == pytest.approx(ON.cut * onset)
    assert max(abs(cmd1)) == pytest.approx(ON.cut * onset, rel=1e-12)
    assert info1["saturated"]
    # the direction is the law's: its command at the same measurement without the cut, scaled
    off = stepper("off")
    free, _, _ = off.update(TS, info1["seen"], fresh(off, state1))
    assert cmd1[0] / cmd1[1] == pytest.approx(free[0] / free[1], rel=1e-12)
    # the limit rises back toward the driver's with time constant `recovery`, and reaches it
    m, state = info1["seen"], state1
    limits = []
    for k in range(2, 400):
        m = advance(m, 0.0, 0.0)
        _, state, info = step.update(k * TS, m, state)
        assert not info["slip"].any()
        limits.append(info["traction_limit"])
    assert all(b >= a for a, b in zip(limits, limits[1:]))
    rise = TS / ON.recovery
    assert LIMIT - limits[0] == pytest.approx((LIMIT - ON.cut * onset) * (1 - rise), rel=1e-9)
    assert limits[-1] == LIMIT


def test_the_cut_holds_the_integral_as_saturation_does():
    step, off = stepper(cut=0.05, floor=0.01), stepper("off", cut=0.05, floor=0.01)
    _, _, _, state0, state1, _, info1 = first_two(step, 3.0)
    assert info1["saturated"] and state1.law == state0.law  # held through the cut sample
    # a sample the law barely pushes in: unsaturated without the cut, cut with it
    t = 2 * TS
    m = on_reference(t)
    m = (m[0] + 0.01, m[1], m[2], m[3], m[4])  # 1 cm off: a small command, and an error to integrate
    c_on, s_on, i_on = step.update(t, m, state1)
    # the law without the cut, at the very measurement the cut law used
    c_off, s_off, i_off = off.update(t, i_on["seen"], fresh(off, state1))
    assert not i_off["saturated"] and max(abs(c_off)) < LIMIT
    assert i_on["saturated"] and max(abs(c_on)) < max(abs(c_off))
    assert c_on[0] / c_on[1] == pytest.approx(c_off[0] / c_off[1], rel=1e-12)
    assert s_off.law != state1.law          # the free law integrates the error
    assert s_on.law == state1.law           # the cut law holds its integral (anti-windup)


def test_soft_start_the_limit_starts_low_and_rises_back():
    step = StepController(make_controller("pid", torque_limit=LIMIT,
                                          traction_control=TractionControl(mode="on")), FigureEight(), ts=TS)
    start = TractionControl().start * LIMIT
    m = (0.0, 0.0, 0.0, 0.0, 0.0)
    state = step.init(0.0, m)
    limits, peaks = [], []
    for k in range(300):
        cmd, state, info = step.update(k * TS, m, state)
        limits.append(info["traction_limit"])
        peaks.append(max(abs(cmd)))
        assert not info["slip"].any()
        dv, dw = rolling(step.controller, *cmd)
        m = advance(m, 0.5 * dv * TS, 0.5 * dw * TS)  # a robot that rolls, slower than the model
    rise = TS / TractionControl().recovery
    assert limits[0] == pytest.approx(start + rise * (LIMIT - start), rel=1e-12)
    assert all(p <= lim + 1e-15 for p, lim in zip(peaks, limits))       # the commands keep within it
    assert all(b >= a for a, b in zip(limits, limits[1:])) and limits[-1] == LIMIT
    # a law that starts saturated is held at the start's limit, not the driver's
    assert peaks[0] == pytest.approx(limits[0])


def test_identified_rolling_response_flags_a_spin_a_heavy_robot_does_not():
    """After the start's rolling samples identify the robot's own response (here a robot that
    accelerates at 0.6 times the nominal model, a heavy one), a rim that outruns *that* by more
    than id_margin is a slip even though it is well within the nominal model's bound."""
    step = StepController(make_controller("pid", torque_limit=LIMIT,
                                          traction_control=TractionControl(mode="on")), FigureEight(), ts=TS)
    m = (0.0, 0.0, 0.0, 0.0, 0.0)
    state = step.init(0.0, m)
    cmds = []
    for k in range(12):
        cmd, state, info = step.update(k * TS, m, state)
        cmds.append(cmd)
        assert not info["slip"].any()
        prev = cmds[-2] if len(cmds) > 1 else cmd
        dv, dw = rolling(step.controller, *(0.5 * (cmd + prev)))
        m = advance(m, 0.6 * dv * TS, 0.6 * dw * TS)
    # the next sample: the rims at 1.3 times the nominal rate, twice the identified one
    cmd, state2, info = step.update(12 * TS, m, state)
    dv, dw = rolling(step.controller, *(0.5 * (cmd + cmds[-1])))
    spun = advance(m, 1.3 * dv * TS, 1.3 * dw * TS)
    _, _, info = step.update(13 * TS, spun, state2)
    assert info["slip"].any() and info["bridged"]
    assert info["traction_limit"] < cmd.max()
    # the same rims under the nominal model's bound alone (no identification yet) are legal
    fresh_step = stepper()
    assert not first_two(fresh_step, 1.3)[-1]["slip"].any()


def test_bridged_odometry_dead_reckons_then_moves_the_encoder_pose_rigidly():
    step = stepper()
    cmd0, m1, cmd1, _, state1, _, info1 = first_two(step, 3.0)
    seen = info1["seen"]
    # the bridged sample: the nominal rolling model under the torque applied, at most the
    # learned limit (the grip the slip revealed), not the encoder
    cap = info1["traction_limit"]
    dv, dw = rolling(step.controller, *np.clip(cmd0, -cap, cap))
    half = 0.5 * step.controller.nominal.axle_length
    right = (dv + half * dw) * TS          # the slipping right rim, from the model (from rest)
    left = m1[3] - half * m1[4]            # the gripping left rim, from its encoder
    assert seen[3] == pytest.approx(0.5 * (right + left), rel=1e-9)
    assert seen[4] == pytest.approx((right - left) / (2 * half), rel=1e-9)
    assert seen[3] < m1[3]
    # afterwards the encoder pose, moved by one rigid motion, for every later sample
    ma = advance(m1, 0.01, 0.2)
    mb = advance(ma, 0.0, -0.1)
    _, sa, ia = step.update(2 * TS, ma, state1)
    _, sb, ib = step.update(3 * TS, mb, sa)
    assert not ia["bridged"] and not ib["bridged"]
    pa, pb = np.asarray(ia["seen"]), np.asarray(ib["seen"])
    qa, qb = np.asarray(ma), np.asarray(mb)
    assert pa[2] - qa[2] == pytest.approx(pb[2] - qb[2], abs=1e-12)      # one rotation
    assert np.hypot(*(pb[:2] - pa[:2])) == pytest.approx(np.hypot(*(qb[:2] - qa[:2])), rel=1e-9)
    assert pa[3:].tolist() == qa[3:].tolist()                           # velocities as measured
    assert np.hypot(*(pa[:2] - qa[:2])) > 1e-4                           # the pose was corrected


def test_off_and_nothing_slipping_pass_everything_unchanged():
    on, off = stepper("on"), stepper("off")
    m = (0.0, 0.0, 0.0, 0.0, 0.0)
    s_on, s_off = on.init(0.0, m), off.init(0.0, m)
    for k in range(40):
        c_on, s_on, i_on = on.update(k * TS, m, s_on)
        c_off, s_off, i_off = off.update(k * TS, m, s_off)
        assert c_on.tolist() == c_off.tolist() and s_on.law == s_off.law
        assert not i_on["slip"].any() and list(i_on["seen"]) == list(m) == list(i_off["seen"])
        dv, dw = rolling(on.controller, *c_on)
        m = advance(m, 0.5 * dv * TS, 0.5 * dw * TS)


def test_simulated_runs_off_equal_before_and_on_equal_off_where_nothing_slips():
    from ismc.simulation.simulate import simulate
    from ismc.simulation import layout as L
    base = paper_experiment("ismc", "koala-lab", t_end=8.0)
    # without the soft start, on a plant that never slips: every bit as with traction control off
    on = base.replace(controller=dataclasses.replace(base.controller, traction_control=ON))
    a, b = simulate(base), simulate(on)
    assert np.nansum(b.record[:, L.R_SLIP:L.R_SLIP + 2]) == 0
    assert np.array_equal(a.record[:, :L.R_SLIP], b.record[:, :L.R_SLIP], equal_nan=True)
    assert (a.record[:, L.R_TLIMIT] == LIMIT).all()


def test_bad_traction_control_values_are_refused_with_one_line():
    for kw, word in ((dict(margin=-1.0), "margin"), (dict(cut=0.0), "cut"), (dict(cut=1.5), "cut"),
                     (dict(recovery=0.0), "recovery"), (dict(mode="maybe"), "mode"),
                     (dict(wheel_inertia=-1e-3), "wheel_inertia"), (dict(encoder_ppr=0), "encoder_ppr")):
        with pytest.raises(ParameterError, match=word) as exc:
            TractionControl(**kw)
        assert "\n" not in str(exc.value)


def test_mu_and_load_share_are_campaign_parameters():
    base = paper_experiment("ismc", "koala-lab-traction", torque_limit="driver")
    cfg = vary(base, {"mu": 0.3, "load_share": 0.4})
    assert cfg.plant.traction.mu == 0.3 and cfg.plant.traction.middle_share == 0.4
    assert base.controller.traction_mu == 0.0  # the controller is told nothing of the floor
    draws = draw_configs(base, {"mu": (0.15, 0.9), "load_share": (0.33, 0.5)}, runs=20, seed=11)
    mus = [c.plant.traction.mu for c in draws]
    assert min(mus) >= 0.15 and max(mus) <= 0.9 and len(set(mus)) == 20
    with pytest.raises(ParameterError, match="middle_share"):
        vary(base, {"load_share": 0.7})


def test_cli_batch_with_mu_and_traction_control(tmp_path, capsys):
    out = tmp_path / "c"
    rc = main(["batch", "--runs", "2", "--controller", "ismc", "--scenario", "koala-lab-traction",
               "--torque-limit", "driver", "--traction-control", "on", "--vary", "mu=0.15:0.9",
               "--vary", "load_share=0.33:0.5", "--t-end", "2", "--seed", "11", "--out", str(out)])
    assert rc == 0
    from ismc.io.dataset import read_table
    table = read_table(out)
    assert table.num_rows == 2 and len(set(table.column("mu").to_pylist())) == 2
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--traction-control", "maybe"])
    assert exc.value.code == 2
    assert "--traction-control" in capsys.readouterr().err


def test_experiment_file_sets_traction_control(tmp_path):
    from ismc.experiments.experiment import load_experiment
    path = tmp_path / "e.toml"
    path.write_text('kind = "simulate"\n[start]\nscenario = "koala-lab-traction"\ncontroller = "ismc"\n'
                    '[config.controller.traction_control]\nmode = "on"\nmargin = 0.5\n')
    exp = load_experiment(path, out=str(tmp_path / "o"))
    cfg = exp.config if hasattr(exp, "config") else exp.spec().base
    assert cfg.controller.traction_control == TractionControl(mode="on", margin=0.5)
    path.write_text('kind = "simulate"\n[start]\nscenario = "koala-lab"\ncontroller = "ismc"\n'
                    '[config.controller.traction_control]\ncut = 2.0\n')
    with pytest.raises(ParameterError, match="cut"):
        load_experiment(path, out=str(tmp_path / "o"))


def test_speed_robot_soft_start_bounds_the_set_points_rate():
    """On a speed robot the learned limit bounds the set-points' rate: the rim acceleration the
    limit's torque gives the nominal rolling robot, R tau / (m R^2 / 2 + J)."""
    def speed_step(mode):
        ctrl = make_controller("pid", command="speed", torque_limit=LIMIT, speed_limit=1.0,
                               traction_control=TractionControl(mode=mode))
        return StepController(ctrl, FigureEight(), ts=TS)
    m0 = (0.0, 0.0, 0.0, 0.0, 0.0)
    on, off = speed_step("on"), speed_step("off")
    c_on, _, i_on = on.update(0.0, m0, on.init(0.0, m0))
    c_off, _, i_off = off.update(0.0, m0, off.init(0.0, m0))
    n = on.controller.nominal
    r = 0.5 * (n.wheel_radius_right + n.wheel_radius_left)
    a_max = r * i_on["traction_limit"] / (0.5 * n.mass * r * r + on.controller.traction_control.wheel_inertia)
    assert i_on["traction_limit"] < LIMIT and i_off["traction_limit"] == LIMIT
    assert max(abs(c_on)) == pytest.approx(TS * a_max, rel=1e-12)   # from rest: Ts times the rate
    assert i_on["saturated"] and max(abs(c_on)) < max(abs(c_off))
    assert c_on[0] / c_on[1] == pytest.approx(c_off[0] / c_off[1], rel=1e-12)


def test_slippery_speed_robot_told_nothing_within_a_centimetre():
    """koala-speed on a floor of mu 0.2 (its on-board loop's 0.3 N m above the grip): the start
    spins the wheels (9 cm after the transient), the soft start keeps them within it."""
    from ismc.experiments.scenarios import koala_lab_traction
    from ismc.simulation.simulate import simulate
    e = {}
    for tc in ("off", "auto"):
        cfg = paper_experiment("pid", "koala-speed", "driver", tc)
        plant = dataclasses.replace(cfg.plant, traction=dataclasses.replace(koala_lab_traction().traction, mu=0.2))
        e[tc] = simulate(cfg.replace(plant=plant), record=False).kernel_metrics["max_error_after_transient_m"]
    assert e["auto"] <= 0.01 < 0.05 < e["off"]


def test_reproduce_door_records_the_mode(tmp_path):
    """`ismc reproduce --torque-limit driver --traction-control on`: the runs use it (each run's
    stored config says so) and metrics.json names the mode and the command that made it."""
    import json
    from ismc.io.store import load_result
    out = tmp_path / "rep"
    assert main(["reproduce", "--torque-limit", "driver", "--traction-control", "on", "--t-end", "2",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["traction_control"] == "on" and "--traction-control on" in metrics["command"]
    stored = load_result(out / "results" / "ismc")
    assert stored.config.controller.traction_control.mode == "on"
    assert stored.config.controller.traction_mu == 0.0
    assert (stored.traction_limit < LIMIT).any()  # the soft start acted
