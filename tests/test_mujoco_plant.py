"""The MuJoCo Koala plant (real MuJoCo, no skips): agreement with the analytic plant, slip and
odometry, the traction-aware limit, and the closed loop's SimulationResult."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ismc.errors import ParameterError
from ismc.experiments.scenarios import koala_lab, koala_lab_traction, paper_experiment
from ismc.models.layers import Actuator, Disturbance
from ismc.plants import mujoco_koala as mk
from ismc.simulation import layout as L
from ismc.simulation.metrics import compute_metrics
from ismc.simulation.openloop import OpenLoop
from ismc.simulation.result import SimulationResult

TS = 0.05
# validated tolerances (docs/mujoco.md, gentle run): MuJoCo's wheels and rotors add about 0.39 kg
# of equivalent mass (11 %) that the analytic plant lacks, so the speed lags during accelerations
# and the six wheels' turning resistance holds the yaw rate to about a third of the analytic one
# under this run's small torque difference (the yaw check is on the sign of the turn only)
V_TOL, POS_TOL = 0.10, 0.10


def strong_actuator():
    """koala-lab with a 1.2 N m driver limit, so the test can ask for more than the 0.59 N m a
    side's three geared wheels can pass to the floor."""
    return dataclasses.replace(koala_lab(), actuator=Actuator(lag=0.02, torque_limit=1.2,
                                                              stall_torque=2.4, no_load_speed=12.0))


def contact_slip(sim: mk.KoalaSim) -> np.ndarray:
    """Driven wheels' rim speed minus the chassis speed at their floor points (right, left) [m/s]."""
    return np.array(sim.rim_speeds()) - np.array(sim.contact_speeds())


def odometry_error(plant, states) -> np.ndarray:
    """|odometry position - true position| [m] per sample, through the kernel's own `measure`."""
    sensors = OpenLoop(dataclasses.replace(plant, robot=mk.model_facts().robot()), plant.robot)
    odo = sensors.odometry_init(states[0])
    err = []
    for k, x in enumerate(states):
        meas, odo = sensors.measure(x, TS, odo, k == 0)
        err.append(np.hypot(meas[0] - x[0], meas[1] - x[1]))
    return np.array(err)


def test_traction_limit_formula_and_model():
    assert mk.traction_torque_limit(0.8, 3.6, 1 / 6, 0.0419) == pytest.approx(0.8 * 3.6 * 9.81 / 6 * 0.0419)
    f = mk.model_facts()
    assert f.mass == pytest.approx(3.6)
    assert f.yaw_inertia == pytest.approx(0.060, rel=0.01)
    # the rolling radius under load (geom radius minus half the sink): K-Team's 41.9 mm to 1 um
    assert f.wheel_radius == pytest.approx(0.0419, abs=1e-6) and f.axle_length == pytest.approx(0.32)
    assert f.driven_share == pytest.approx(0.475, abs=0.002)   # the lowered middle axle: koala-lab's 0.475
    assert 0.5 < f.traction_limit < 0.6   # a middle wheel's grip, above the driver's 0.3 N m
    with pytest.raises(ParameterError, match="driven_share must be in"):
        mk.traction_torque_limit(0.8, 3.6, 0.7, 0.0419)
    with pytest.raises(ParameterError, match="mu must be"):
        mk.traction_torque_limit(-1, 3.6, 0.2, 0.0419)


def test_agrees_with_analytic_plant_on_gentle_open_loop():
    t = np.arange(120) * TS  # 6 s: a speed-up, then a slow sinusoidal weave
    base = 0.09 + 0.02 * np.sin(2 * np.pi * t / 6.0)
    turn = 0.015 * np.sin(2 * np.pi * t / 4.0)
    cmd = np.stack([base + turn, base - turn], axis=1)
    a = mk.open_loop_analytic(koala_lab_traction(), cmd, TS)  # the analytic plant with traction
    m = mk.open_loop_mujoco(koala_lab(), cmd, TS)
    assert np.max(np.abs(m[:, L.X_V] - a[:, L.X_V])) < V_TOL * np.max(np.abs(a[:, L.X_V]))
    assert np.corrcoef(m[:, L.X_W], a[:, L.X_W])[0, 1] > 0.8
    travelled = lambda s: np.sum(np.hypot(*np.diff(s[:, :2], axis=0).T))  # noqa: E731
    assert abs(travelled(m) - travelled(a)) < POS_TOL * travelled(a)


@pytest.mark.parametrize("torque, slips", [(0.1, False), (0.6, True)])
def test_slip_above_traction_limit_only(torque, slips, tmp_path):
    # on a floor of little grip (mu 0.35): on rubber's 0.8 a torque above a side's grip (0.59 N m)
    # lifts the middle wheels (a wheelie on the rear springs) before the wheels can spin much
    path = _slippery_model(tmp_path)
    limit = 0.35 * 0.5 * 3.6 * mk.GRAVITY * mk.model_facts(path).wheel_radius  # a side's three wheels, straight
    assert (torque > limit) == slips
    sim = mk.KoalaSim(strong_actuator(), path=path)
    sim.reset((0.0, 0.0, 0.0))
    peak = 0.0
    for _ in range(10):  # 0.5 s from rest, both wheels alike
        sim.advance((torque, torque), (torque, torque), 50, latency_steps=0)
        peak = max(peak, float(np.max(np.abs(contact_slip(sim)))))
    if slips:
        assert peak > 0.05  # the wheels spin: the rim runs ahead of the chassis
    else:
        assert peak < 2e-3  # rolling, up to MuJoCo's soft-friction creep


def test_odometry_error_grows_only_while_slipping(tmp_path):
    plant = strong_actuator()
    phases = [(0.05, 6), (0.6, 10), (0.0, 20)]  # creep 0.3 s, spin 0.5 s, coast 1 s (mu 0.35 floor)
    cmd = np.concatenate([np.full((n, 2), tq) for tq, n in phases])
    err = odometry_error(plant, mk.open_loop_mujoco(plant, cmd, TS, path=_slippery_model(tmp_path)))
    a, b = phases[0][1], phases[0][1] + phases[1][1]
    assert err[a] < 2e-3                 # before the spin: quantization and creep only
    assert err[b] - err[a] > 1e-3        # during it: the rim runs ahead
    assert abs(err[-1] - err[b]) < 2e-3  # after it: the offset is kept, not grown


def _slippery_model(tmp_path, mu=0.35) -> str:
    """The packaged MJCF with every tyre at `mu` (a floor of little grip, like koala-lab-slippery):
    at koala-lab's mu = 0.8 a side's three geared wheels pass more than the driver can give, so the
    start cannot spin them; on this floor the paper's saturated start asks for more than it holds."""
    text = Path(mk.model_path()).read_text().replace('friction="0.8 0 0"', f'friction="{mu} 0 0"')
    path = tmp_path / "koala-slippery.xml"
    path.write_text(text)
    return str(path)


def _start_slip(controller, path, t_end=5.0):
    """Peak contact slip [m/s] over the paper's saturated start, on the MuJoCo model at `path`."""
    cfg = paper_experiment("ismc", "koala-lab", t_end=t_end)
    cfg = cfg.replace(controller=controller(cfg.controller), plant=strong_actuator())
    r = mk.simulate_mujoco(cfg, path=path)
    half = 0.5 * mk.model_facts().axle_length
    rim = np.diff(r.state[:, [L.X_PHI_R, L.X_PHI_L]], axis=0) * mk.model_facts().wheel_radius / TS
    mid = 0.5 * (r.state[:-1] + r.state[1:])  # sample means, like the rim's increments
    v, w = mid[:, L.X_V], mid[:, L.X_W]
    body = np.stack([v + half * w, v - half * w], axis=1)
    return float(np.max(np.abs(rim - body))), r


def test_traction_aware_limit_prevents_startup_slip(tmp_path):
    path = _slippery_model(tmp_path)
    facts = mk.model_facts(path)
    greedy, _ = _start_slip(lambda c: dataclasses.replace(c, torque_limit=1.2), path)
    aware, r = _start_slip(lambda c: mk.traction_aware(c, facts), path)
    assert r.config.controller.traction_mu == facts.mu == 0.35
    assert greedy > 0.05   # asked for 1.2 N m, the wheels spin at the start
    assert aware < 0.02    # within traction: sample-mean rim and body speeds agree


def test_closed_loop_gives_a_valid_result(tmp_path):
    cfg = paper_experiment("ismc", "koala-lab", t_end=10.0)
    r = mk.simulate_mujoco(cfg.replace(controller=mk.traction_aware(cfg.controller)))
    assert isinstance(r, SimulationResult) and r.status == "ok" and r.samples_done == 200
    assert r.record.shape == (201, L.N_REC) and np.all(np.isfinite(r.record[:, :L.R_S]))
    assert r.config.plant.robot == mk.model_facts().robot()
    m = compute_metrics(r, transient_s=5.0)
    assert m["max_error_m"] == pytest.approx(r.kernel_metrics["max_error_m"])
    assert np.hypot(*r.error[-1]) < 0.5 * np.hypot(*r.error[0])  # converging from the 0.9 m start
    assert abs(r.measurement[0, 0]) < 1e-12 and abs(r.state[-1, L.X_X] - r.measurement[-1, 0]) < 0.01
    from ismc.io.store import load_result, save_result
    back = load_result(save_result(r, tmp_path / "run"))
    np.testing.assert_array_equal(back.record, r.record)


def test_batch_matches_single_runs():
    cfgs = [paper_experiment(n, "koala-lab", t_end=2.0) for n in ("pid", "ismc")]
    batch = mk.simulate_mujoco_batch(cfgs, workers=2)
    alone = mk.simulate_mujoco(cfgs[1])
    np.testing.assert_array_equal(batch[1].record, alone.record)
    assert [r.controller_name for r in batch] == ["pid", "ismc"]
    assert not batch[0].record.flags.writeable


def test_unsupported_layers_are_refused():
    cfg = paper_experiment("ismc", "koala-lab", t_end=1.0)
    bad = cfg.replace(plant=dataclasses.replace(cfg.plant, disturbance=Disturbance(kind="step", amplitude_right=0.1)))
    with pytest.raises(ParameterError, match="disturbance.kind = 'step' is not supported on the MuJoCo plant"):
        mk.simulate_mujoco(bad)
    with pytest.raises(ParameterError, match="workers must be"):
        mk.simulate_mujoco_batch([cfg], workers=0)


def test_ismc_meets_the_issue_criterion_on_mujoco():
    """Issue 9's done criterion on the MuJoCo Koala: the boundary-layer ISMC, q(0) = (0, 0, 0),
    encoder odometry, traction-aware (as `ismc reproduce --plant mujoco`), max error after the
    transient <= 1 cm (0.89 cm measured) with odometry that stays within 3 mm of the truth
    (1.2 mm at 80 s measured: the wheels roll on the radius their encoders count on, and the
    outer wheels' springs keep the middle ones loaded, docs/mujoco.md)."""
    r = mk.simulate_mujoco(mk.prepare(paper_experiment("ismc", "koala-lab")))
    assert r.status == "ok" and r.samples_done == 1600
    assert r.kernel_metrics["max_error_after_transient_m"] <= 0.010
    odometry = np.hypot(*(r.measurement[:, :2] - r.state[:, :2]).T)
    assert odometry.max() < 0.003
