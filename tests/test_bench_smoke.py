"""The benchmark's peer implementations agree with ismc (not a timing test).

benchmarks/peers.py re-implements the koala-lab run five ways (python-control twice, scipy,
plain Python, numba). benchmarks/bench_simulation.py only times a peer after it agrees with ismc;
this test runs that agreement check on a 5-s run so the peers stay correct as the scenario is tuned,
and checks the lean kernels of benchmarks/lean.py (the floor of issue 7's targets) against simulate
on the layers they cover.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("control")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import peers as P  # noqa: E402

from ismc.experiments.scenarios import paper_experiment  # noqa: E402
from ismc.simulation.metrics import compute_metrics  # noqa: E402
from ismc.simulation.simulate import simulate  # noqa: E402


@pytest.fixture(scope="module")
def run():
    cfg = paper_experiment("ismc", "koala-lab", t_end=5.0, transient_s=2.5)
    sp = P.spec_from_config(cfg)
    res = simulate(cfg)
    assert res.status == "ok"
    ref = P.tracking_metrics(sp, P.ismc_trajectory(res))
    fine = simulate(cfg.replace(max_step=0.5 * sp.ts / sp.substeps))  # ismc's own step error
    return cfg, sp, res, ref, P.step_sensitivity(ref, P.tracking_metrics(sp, P.ismc_trajectory(fine)))


def test_metric_definitions_match_ismc(run):
    cfg, sp, res, ref, sens = run
    official = compute_metrics(res, transient_s=cfg.transient_s)
    for key in P.METRICS:
        assert np.isfinite(ref[key])
        assert ref[key] == pytest.approx(official[key], rel=1e-12)


@pytest.mark.parametrize("key", list(P.VARIANTS))
def test_peer_agrees_with_ismc(run, key):
    cfg, sp, res, ref, sens = run
    variant = P.VARIANTS[key]
    traj = variant.run(sp)
    assert traj.x.shape == (sp.n_samples + 1, P.N_STATE)
    np.testing.assert_array_equal(traj.t, res.t)
    rtol, atol = P.tolerance(variant.fixed_step, sp, sens)
    got = P.tracking_metrics(sp, traj)
    ok, worst, _ = P.compare(ref, got, rtol, atol)
    assert ok, f"{key} {variant.label}: {got} vs ismc {ref} (max rel. diff {worst:.2e})"
    if variant.fixed_step:  # same equations, same steps: the trajectories themselves agree
        # the peers model the rolling plant: its STATE_CORE states (ismc's traction states are 0 here)
        np.testing.assert_allclose(traj.x, res.state[:, :P.N_STATE], rtol=1e-9, atol=1e-12)
        assert not res.state[:, P.N_STATE:].any()


def test_unsupported_layers_are_refused():
    from dataclasses import replace

    from ismc.models.layers import Disturbance

    cfg = paper_experiment("ismc", "koala-lab")
    noisy = cfg.replace(plant=replace(cfg.plant, sensors=replace(cfg.plant.sensors, position_noise=0.001)))
    with pytest.raises(P.UnsupportedScenario, match="sensor noise"):
        P.spec_from_config(noisy)
    disturbed = cfg.replace(plant=replace(cfg.plant, disturbance=Disturbance(kind="step", amplitude_right=0.01)))
    with pytest.raises(P.UnsupportedScenario, match="disturbance"):
        P.spec_from_config(disturbed)


def test_python_control_refuses_mixed_timebases(run):
    sp = run[1]
    assert "timebase" in P.mixed_timebase_error(sp)


@pytest.mark.parametrize("change", ["delay", "sign", "pid", "no-lag", "latency"])
def test_fixed_step_peers_follow_the_scenario(change):
    """The layers the scenario may switch while it is tuned: a longer delay, the paper's sign(),
    the PID alone, no actuator lag (RK4 substeps then come from max_step alone), another command
    latency (none, or one that splits a substep)."""
    from dataclasses import replace

    from ismc.experiments.scenarios import paper_controller

    cfg = paper_experiment("ismc", "koala-lab", t_end=5.0, transient_s=2.5)
    pl, ctrl = cfg.plant, cfg.controller
    if change == "delay":
        cfg = cfg.replace(plant=replace(pl, link=replace(pl.link, delay_samples=2)))
    elif change == "sign":
        cfg = cfg.replace(controller=replace(ctrl, law=replace(ctrl.law, switching="sign")))
    elif change == "pid":
        cfg = cfg.replace(controller=paper_controller("pid", "koala-lab"))
    elif change == "no-lag":
        cfg = cfg.replace(plant=replace(pl, actuator=replace(pl.actuator, lag=0.0)))
    else:
        lat = 0.0 if pl.link.command_latency else 0.0137
        cfg = cfg.replace(plant=replace(pl, link=replace(pl.link, command_latency=lat)))
    sp = P.spec_from_config(cfg)
    res = simulate(cfg)
    for key in ("(a1)", "(c)", "(d)"):
        traj = P.VARIANTS[key].run(sp)
        # without a lag the torque columns are a record of the command; (a1)'s plant state can only
        # hold the previous sample's (its input is not part of its state), so compare the rest
        cols = slice(0, 7) if key == "(a1)" and sp.lag == 0.0 else slice(None)
        np.testing.assert_allclose(traj.x[:, cols], res.state[:, :P.N_STATE][:, cols], rtol=1e-9, atol=1e-12,
                                   err_msg=key)


# --------------------------------------------------------------------------- lean kernels
# benchmarks/lean.py holds the minimal hand-written kernels that issue 7's targets are measured
# against; they must agree with simulate to 1e-8 m on the error trajectory and the three error
# metrics (bench_simulation.py checks it again before timing them).

import lean as LN  # noqa: E402


def _with(cfg, part, **changes):
    from dataclasses import replace

    pl = cfg.plant
    return cfg.replace(plant=replace(pl, **{part: replace(getattr(pl, part), **changes)}))


def _ideal_variants():
    base = paper_experiment("ismc", "ideal", t_end=5.0, transient_s=2.5)
    return {
        "paper": base,
        "offset-start": base.replace(initial_pose=(0.2, -0.1, 0.3)),
        "ts-0.02": paper_experiment("ismc", "ideal", t_end=5.0, transient_s=2.5, ts=0.02),
        "fine-step": base.replace(max_step=0.004),
    }


def _koala_variants():
    base = paper_experiment("ismc", "koala-lab", t_end=5.0, transient_s=2.5)
    return {
        "paper": base,
        "latency-in-first-substep": _with(base, "link", command_latency=0.004),
        "latency-splits-2nd-substep": _with(base, "link", command_latency=0.0137),
        "lag-30ms": _with(base, "actuator", lag=0.03),
        "lag-12ms": _with(base, "actuator", lag=0.012),   # h = 6 ms, 9 substeps
        "envelope-0.45": _with(base, "actuator", stall_torque=0.45, no_load_speed=9.0),
        "friction": _with(base, "friction", coulomb_right=0.05, viscous_left=0.004),
        "odometry-nominal": _with(base, "sensors", odometry="nominal"),
        "ppr-2000": _with(base, "sensors", encoder_ppr=2000),
        "80s": paper_experiment("ismc", "koala-lab"),
    }


@pytest.mark.parametrize("name", list(_ideal_variants()))
def test_lean_ideal_agrees_with_simulate(name):
    cfg = _ideal_variants()[name]
    got = LN.check_agreement(LN.Lean(cfg, "ideal"), simulate(cfg))
    assert got["max_abs_error_diff_m"] <= LN.AGREEMENT_M


@pytest.mark.parametrize("name", list(_koala_variants()))
def test_lean_koala_agrees_with_simulate(name):
    cfg = _koala_variants()[name]
    res = simulate(cfg)
    assert res.status == "ok"
    got = LN.check_agreement(LN.Lean(cfg, "koala"), res)
    assert got["max_abs_error_diff_m"] <= LN.AGREEMENT_M
    assert got["max_metric_diff_m"] <= LN.AGREEMENT_M


def test_lean_metrics_are_ismcs():
    """All eleven metrics, not only the error ones, so the lean loop does the same work."""
    cfg = paper_experiment("ismc", "koala-lab", t_end=5.0, transient_s=2.5)
    met, st, dn = LN.Lean(cfg, "koala").run()
    res = simulate(cfg, record=False)
    assert (st, dn) == (res.status, res.samples_done)
    for k in LN.METRIC_NAMES:
        assert met[k] == pytest.approx(res.kernel_metrics[k], rel=1e-9, abs=1e-12), k


def test_lean_batch_is_the_single_run():
    from ismc.simulation.batch import simulate_batch

    base = paper_experiment("ismc", "koala-lab", t_end=5.0, transient_s=2.5)
    cfgs = [base, _with(base, "link", command_latency=0.0137), base, _with(base, "actuator", lag=0.03)]
    m, st, dn = LN.run_batch(LN.batch_params(cfgs))
    for i, c in enumerate(cfgs):
        single, s1, d1 = LN.Lean(c, "koala").run()
        np.testing.assert_array_equal(m[i], np.array([single[k] for k in LN.METRIC_NAMES]))
        assert (LN.STATUS[int(st[i])], int(dn[i])) == (s1, d1)
    ref = simulate_batch(cfgs)
    np.testing.assert_allclose(m[:, :4], np.asarray(ref.metrics)[:, :4], rtol=0, atol=LN.AGREEMENT_M)


def test_lean_kernels_refuse_other_scenarios():
    from ismc.experiments.scenarios import paper_controller

    koala = paper_experiment("ismc", "koala-lab", t_end=5.0)
    ideal = paper_experiment("ismc", "ideal", t_end=5.0)
    with pytest.raises(LN.LeanUnsupported, match="lag"):
        LN.Lean(koala, "ideal")
    with pytest.raises(LN.LeanUnsupported, match="no encoders"):
        LN.Lean(ideal, "koala")
    with pytest.raises(LN.LeanUnsupported, match="delay"):
        LN.Lean(_with(koala, "link", delay_samples=1), "koala")
    with pytest.raises(LN.LeanUnsupported, match="no command latency"):
        LN.Lean(_with(koala, "link", command_latency=0.0), "koala")
    with pytest.raises(LN.LeanUnsupported, match="sat"):
        LN.Lean(koala.replace(controller=paper_controller("pid", "koala-lab")), "koala")
    with pytest.raises(LN.LeanUnsupported, match="sat"):
        LN.Lean(koala.replace(controller=paper_controller("ismc-sign", "koala-lab")), "koala")
