"""The batch engine: a run in a batch is the run alone, bit for bit; Monte Carlo draws; the CLI."""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ismc.errors import ParameterError
from ismc.models.layers import Disturbance
from ismc.experiments.scenarios import paper_experiment
from ismc.experiments.parameters import PARAMETERS, ParameterSpace, draw_configs, parameter_value, vary
from ismc.simulation.batch import simulate_batch
from ismc.simulation.kernel.specialize import cold_cache_env
from ismc.simulation.metrics import METRIC_NAMES
from ismc.simulation.simulate import simulate

T_END = 10.0
RANGES = {"mass": (3.2, 4.2), "coulomb_left": (0.0, 0.05), "wheel_radius": (0.040, 0.046),
          "lag": (0.002, 0.03), "kp": (7.0, 11.0), "theta0": (-0.2, 0.2)}
ISMC_RANGES = {**RANGES, "gain": (0.5, 2.0), "c2": (0.5, 1.5)}


def noisy_base(controller: str):
    """koala-lab, 10 s, with position and heading noise so each run's stream matters."""
    base = paper_experiment(controller, "koala-lab", t_end=T_END)
    sensors = dataclasses.replace(base.plant.sensors, position_noise=0.002, heading_noise=0.003)
    return base.replace(plant=dataclasses.replace(base.plant, sensors=sensors))


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module", params=["pid", "ismc"])
def campaign(request):
    ranges = ISMC_RANGES if request.param == "ismc" else RANGES
    configs = draw_configs(noisy_base(request.param), ranges, 16, seed=7)
    return configs, simulate_batch(configs, record=[0, 5, 15], chunk_size=16)


# --------------------------------------------------------------------------- bit for bit

def test_run_in_batch_equals_run_alone(campaign):
    configs, batch = campaign
    assert len({c.seed for c in configs}) == len(configs)
    assert batch.metrics.shape == (16, len(METRIC_NAMES))
    assert set(batch.recorded) == {0, 5, 15}
    for i, cfg in enumerate(configs):
        alone = simulate(cfg, record=i in batch.recorded)
        assert batch.status[i] == alone.status == "ok"
        assert batch.samples_done[i] == alone.samples_done == cfg.n_samples
        assert same_bits(batch.metrics[i], np.array(list(alone.kernel_metrics.values())))
        assert batch.run_metrics(i) == pytest.approx(alone.kernel_metrics, nan_ok=True)
        if i in batch.recorded:
            rec = batch.records(i)
            assert same_bits(rec.record, alone.record)
            assert np.array_equal(rec.record, alone.record, equal_nan=True)
            assert rec.config == cfg and rec.status == alone.status
            assert rec.samples_done == alone.samples_done
            assert same_bits(np.array(list(rec.kernel_metrics.values())),
                             np.array(list(alone.kernel_metrics.values())))


def test_noise_streams_differ_between_runs(campaign):
    configs, _ = campaign
    a, b = (simulate(configs[0].replace(seed=c.seed)) for c in configs[:2])
    assert not np.array_equal(a.measurement, b.measurement)  # each run has its own sensor noise


def test_chunking_and_order_do_not_change_runs(campaign):
    configs, batch = campaign
    chunked = simulate_batch(configs, record=[0, 5, 15], chunk_size=3)
    assert same_bits(chunked.metrics, batch.metrics)
    assert np.array_equal(chunked.status, batch.status)
    assert np.array_equal(chunked.samples_done, batch.samples_done)
    for i in (0, 5, 15):
        assert same_bits(chunked.records(i).record, batch.records(i).record)
    backwards = simulate_batch(configs[::-1], chunk_size=5)
    assert same_bits(backwards.metrics[::-1], batch.metrics)


def test_progress_callback_counts_every_run(campaign):
    configs, _ = campaign
    seen = []
    simulate_batch(configs[:7], chunk_size=3, progress=seen.append)
    assert seen == [3, 3, 1]


def test_diverging_runs_are_flagged_and_the_batch_goes_on():
    base = paper_experiment("pid", "ideal", t_end=T_END)
    # (unstable gains are refused, so:) the open loop (all gains 0) drifts off (diverged: |e| >
    # max_error = 1 m); a derivative gain far too high for Ts spins the robot up (runaway: speed
    # > max_speed); kp = 1e308 overflows the command, which the controller answers with a safe
    # stop; a disturbance of 1e308 N m overflows the plant itself (non-finite)
    huge = Disturbance(kind="step", amplitude_right=1e308, amplitude_left=1e308)
    configs = [base, vary(base, {"kp": 0.0, "ki": 0.0, "kd": 0.0}).replace(max_error=1.0),
               vary(base, {"kd": 1e4}), vary(base, {"kp": 1e308}), vary(base, {"kd": 8.0}),
               base.replace(plant=dataclasses.replace(base.plant, disturbance=huge))]
    batch = simulate_batch(configs, record=[1, 2, 3, 5])
    assert list(batch.status) == ["ok", "diverged", "runaway", "safe-stop", "ok", "non-finite"]
    assert batch.n_failed == 4 and list(batch.ok) == [True, False, False, False, True, False]
    assert batch.samples_done[0] == batch.samples_done[4] == base.n_samples
    assert all(0 < batch.samples_done[i] < base.n_samples for i in (1, 2)) and batch.samples_done[3] < base.n_samples
    assert batch.metric("max_error_m")[1] > configs[1].max_error
    assert np.all(batch.records(3).command[:batch.samples_done[3]] == 0.0)  # a stop, never a NaN command
    for i in (1, 2, 3, 5):
        alone = simulate(configs[i])
        assert alone.status == batch.status[i] and alone.samples_done == batch.samples_done[i]
        assert same_bits(batch.records(i).record, alone.record)
        assert np.isnan(batch.records(i).t[-1])  # the part never simulated


# --------------------------------------------------------------------------- batch checks

def test_a_batch_mixes_timing_references_and_laws_each_run_as_alone():
    """Runs that differ in length, Ts, substeps, metric window, bounds, reference kind, law and
    lag share one simulate_batch call (grouped by compiled kernel, per-run timing), and each
    equals the same run alone, bit for bit."""
    from ismc.references.trajectories import Circle
    base = paper_experiment("pid", "koala-lab", t_end=T_END)
    lag = lambda c, v: c.replace(plant=dataclasses.replace(c.plant, actuator=dataclasses.replace(  # noqa: E731
        c.plant.actuator, lag=v)))
    configs = [base, base.replace(t_end=5.0), base.replace(ts=0.04, t_end=8.0), base.replace(max_step=0.001),
               base.replace(transient_s=1.0), base.replace(max_error=3.0), base.replace(reference=Circle()),
               paper_experiment("ismc", "koala-lab", t_end=T_END), lag(base, 0.003), lag(base, 0.0)]
    assert len({c.timing for c in configs}) > 2
    batch = simulate_batch(configs, record=range(len(configs)), chunk_size=4)
    for i, c in enumerate(configs):
        alone = simulate(c)
        assert same_bits(batch.records(i).record, alone.record), i
        assert batch.run_metrics(i) == alone.kernel_metrics or same_bits(batch.metrics[i], np.array(list(alone.kernel_metrics.values()))), i


@pytest.mark.parametrize("record", [[4], [-1], [0, 0], [1.0], "0"])
def test_batch_refuses_bad_record_indices(record):
    base = paper_experiment("pid", "ideal", t_end=1.0)
    with pytest.raises(ParameterError, match="record"):
        simulate_batch([base] * 4, record=record)


def test_unrecorded_run_says_how_to_record_it():
    base = paper_experiment("pid", "ideal", t_end=1.0)
    batch = simulate_batch([base, base], record=[1])
    with pytest.raises(ParameterError, match=r"run 0 was not recorded.*record=\[0\]"):
        batch.records(0)
    with pytest.raises(ParameterError, match="empty"):
        simulate_batch([])


# --------------------------------------------------------------------------- draws

def test_draw_configs_is_reproducible_and_seeded_per_run():
    base = noisy_base("ismc")
    a = draw_configs(base, ISMC_RANGES, 12, seed=3)
    assert a == draw_configs(base, ISMC_RANGES, 12, seed=3)
    assert a[:5] == draw_configs(base, ISMC_RANGES, 5, seed=3)  # run i does not depend on runs
    b = draw_configs(base, ISMC_RANGES, 12, seed=4)
    assert all(x != y for x, y in zip(a, b))
    assert len({c.seed for c in a + b}) == 24
    for name, (lo, hi) in ISMC_RANGES.items():
        values = np.array([parameter_value(c, name) for c in a])
        assert np.all((lo <= values) & (values <= hi)), name
        assert np.unique(values).size == values.size, name


def test_plant_parameters_change_the_plant_only_and_gains_the_controller_only():
    base = noisy_base("ismc")
    plant_runs = draw_configs(base, {"mass": (3.0, 4.5), "wheel_radius": (0.04, 0.05),
                                     "coulomb": (0.0, 0.1), "axle_length": (0.28, 0.34)}, 6, seed=1)
    for c in plant_runs:
        assert c.controller == base.controller and c.controller.nominal.mass == 3.6
        assert c.plant.robot.wheel_radius_right == c.plant.robot.wheel_radius_left
        assert c.plant.friction.coulomb_right == c.plant.friction.coulomb_left
        assert c.plant.sensors == base.plant.sensors and c.plant.actuator == base.plant.actuator
        assert c.plant.robot != base.plant.robot
    gain_runs = draw_configs(base, {"kp": (5.0, 10.0), "gain": (0.5, 2.0), "lookahead": (0.05, 0.2)}, 6, seed=1)
    for c in gain_runs:
        assert c.plant == base.plant
        assert c.controller.nominal == base.controller.nominal
        assert c.controller.law.pid.kp != base.controller.law.pid.kp
        assert c.controller.law.gain != base.controller.law.gain


def test_fixed_range_and_initial_pose():
    base = paper_experiment("pid", "ideal", t_end=1.0)
    configs = draw_configs(base, {"mass": (4.0, 4.0), "y0": (-0.1, 0.1)}, 4, seed=0)
    assert all(c.plant.robot.mass == 4.0 for c in configs)
    assert all(c.initial_pose[0] == 0.0 and -0.1 <= c.initial_pose[1] <= 0.1 for c in configs)


def test_draws_over_the_lag_keep_each_runs_own_timing():
    """A lag range gives runs with different RK4 substeps; each keeps its own (max_step is not
    touched), run i does not depend on the number of runs, and the batch runs them all."""
    base = paper_experiment("pid", "koala-lab", t_end=1.0)
    configs = draw_configs(base, {"lag": (0.001, 0.05), "command_latency": (0.0, 0.02)}, 8, seed=2)
    assert len({c.timing for c in configs}) > 1
    assert all(c.max_step == base.max_step for c in configs)
    assert configs[:3] == draw_configs(base, {"lag": (0.001, 0.05), "command_latency": (0.0, 0.02)}, 3, seed=2)
    batch = simulate_batch(configs)
    assert list(batch.status) == ["ok"] * 8
    assert same_bits(batch.metrics[5], np.array(list(simulate(configs[5], record=False).kernel_metrics.values())))


@pytest.mark.parametrize("ranges, match", [
    ({"mas": (3.0, 4.0)}, r"unknown parameter 'mas' \(did you mean 'mass'\?\); the names that can be varied are: mass, "),
    ({"mass": (4.0, 3.0)}, r"range of mass is empty: lo = 4 > hi = 3"),
    ({"coulomb": (0.0, float("nan"))}, r"range of coulomb must be finite"),
    ({"kd": (0.0, float("inf"))}, r"range of kd must be finite"),
    ({"mass": (0.0, 1.0)}, r"range of mass \[0, 1\] is not allowed: RobotParams.mass must be in \(0, inf\), got 0"),
    ({"lookahead": (-0.1, 0.1)}, r"range of lookahead \[-0.1, 0.1\] is not allowed: Controller.lookahead must be in \(0, inf\) m"),
    ({"lag": (-0.01, 0.02)}, r"range of lag \[-0.01, 0.02\] is not allowed: Actuator.lag must be in \[0, inf\)"),
    ({"kp": (-9.17, 9.17)}, r"range of kp \[-9.17, 9.17\] is not allowed: PID.kp must be in \[0, inf\), got -9\.17"),
    ({"gain": (0.5, 1.0)}, r"gain is not a parameter of the pid law; its numeric fields are kp, ki, kd"),
])
def test_bad_ranges_raise_one_line_errors(ranges, match):
    base = paper_experiment("pid", "ideal", t_end=1.0)
    with pytest.raises(ParameterError, match=match) as info:
        draw_configs(base, ranges, 4, seed=0)
    assert "\n" not in str(info.value)


def test_every_parameter_can_be_varied_and_read_back():
    base = paper_experiment("ismc", "koala-lab", t_end=1.0)
    base = base.replace(controller=dataclasses.replace(
        base.controller, law=dataclasses.replace(base.controller.law, switching="sat")))
    for name in PARAMETERS:
        value = parameter_value(base, name)
        new = value * 1.1 + 0.01
        cfg = vary(base, {name: new})
        assert parameter_value(cfg, name) == new, name
        assert (cfg.plant == base.plant) != (PARAMETERS[name].target in
                                             ("robot", "friction", "actuator", "sensors", "link",
                                              "disturbance", "traction")), name
        assert cfg.controller.nominal == base.controller.nominal, name
    assert ParameterSpace({"mass": (3, 4)}).ranges == {"mass": (3.0, 4.0)}


# --------------------------------------------------------------------------- CLI

def run_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "ismc.experiments.batch_cli", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_writes_one_row_per_run(tmp_path: Path):
    out = tmp_path / "campaign"
    proc = run_cli("--runs", "8", "--controller", "ismc", "--scenario", "koala-lab", "--vary",
                   "mass=3.0:4.5", "--vary", "coulomb=0:0.1", "--seed", "5", "--out", str(out),
                   "--t-end", "5", "--record", "2", "--chunk-size", "3", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "max |e| t>=2.5s [cm]" in proc.stdout  # the default window: half a 5-s run
    assert "stopped early: 0 of 8 runs (diverged 0, non-finite 0, runaway 0, safe-stop 0)" in proc.stdout
    table = pq.read_table(out)  # the campaign store: one part per chunk, read as one table
    assert table.num_rows == 8
    assert table.column_names == (["run", "seed", "mass", "coulomb", *METRIC_NAMES, "status",
                                   "samples_done"])
    cols = table.to_pydict()
    assert cols["run"] == list(range(8)) and set(cols["status"]) == {"ok"}
    assert all(3.0 <= m <= 4.5 for m in cols["mass"]) and cols["samples_done"] == [100] * 8
    meta = json.loads((out / "_campaign.json").read_text())
    spec = meta["spec"]
    assert spec["runs"] == 8 and spec["seed"] == 5 and spec["ranges"] == {"mass": [3.0, 4.5], "coulomb": [0.0, 0.1]}
    assert spec["base"]["t_end"] == 5.0 and "ismc_version" in meta and meta["sessions"][0]["wall_s"] > 0
    # the same campaign in Python gives the same numbers
    base = paper_experiment("ismc", "koala-lab", t_end=5.0)
    configs = draw_configs(base, {"mass": (3.0, 4.5), "coulomb": (0.0, 0.1)}, 8, seed=5)
    assert cols["seed"] == [c.seed for c in configs]
    assert np.array_equal(cols["max_error_m"], simulate_batch(configs).metric("max_error_m"))
    records = pq.read_table(out / "_records")
    assert records.num_rows == 2 * 101 and records.column("run").to_pylist()[-1] == 1
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize("vary_arg, match", [
    ("mass:3:4", "expected NAME=LO:HI"), ("mass=a:4", "must be numbers"),
    ("weight=1:2", "unknown parameter 'weight'"), ("mass=4.5:3.0", "range of mass is empty")])
def test_cli_bad_vary_is_one_line_and_exit_2(tmp_path: Path, vary_arg, match):
    proc = run_cli("--runs", "8", "--controller", "pid", "--vary", vary_arg, "--out",
                   str(tmp_path / "x"), "--t-end", "5", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ismc batch: error: ") and match in lines[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "x").exists()


def test_precompile_fills_the_disk_cache_in_workers(tmp_path):
    """`ismc precompile` compiles each missing kernel of the standard set once, in spawned
    workers, with a progress line and an estimate; a second call compiles nothing; the main
    process then finds the kernels on disk (`ahead.missing` is empty, nothing is announced) and
    the runs are unchanged. Fresh kernel and numba cache directories, in child processes, so the
    suite's warm caches do not hide a compile."""
    import textwrap
    env = cold_cache_env(tmp_path)
    cli = [sys.executable, "-m", "ismc.cli", "precompile", "--controller", "pid", "--workers", "2"]
    first = subprocess.run(cli, env=env, capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stderr[-2000:]
    # the PID on the nominal plant (a single run), the layered torque robot, traction and the
    # speed robot (batches): four kernels
    assert "ismc precompile: compiling 4 kernels on 2 cores, about" in first.stderr
    assert "compiled 4 of 4 kernels" in first.stderr
    assert "4 kernels ready: 4 compiled now, 0 already cached" in first.stdout
    again = subprocess.run(cli, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and again.stderr == "", again.stderr[-2000:]
    assert "4 kernels ready: 0 compiled now, 4 already cached" in again.stdout
    code = textwrap.dedent("""
        from ismc.experiments.scenarios import paper_experiment
        from ismc.simulation import ahead
        from ismc.simulation.batch import simulate_batch
        from ismc.simulation.simulate import simulate
        cfgs = [paper_experiment("pid", s, t_end=1.0) for s in ("ideal", "koala-lab", "koala-lab-traction")]
        assert len(ahead.needed(cfgs, cfgs)) == 3   # the batch kernels of lab and traction, the nominal single
        assert ahead.missing(cfgs, cfgs) == []
        assert ahead.precompile(cfgs, singles=cfgs, workers=2) == 0
        told = []
        ahead.compile_notice(told.append)
        b = simulate_batch(cfgs)
        for i, c in enumerate(cfgs):
            assert b.metric("max_error_m")[i] == simulate(c).kernel_metrics["max_error_m"]
        assert told == [], told
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


def test_a_kernel_compiled_in_process_is_announced(tmp_path):
    """The command line never compiles silently: a kernel that is not on disk is announced on
    stderr once, with an estimate, before it compiles; a warm one is not."""
    env = cold_cache_env(tmp_path)
    cmd = [sys.executable, "-m", "ismc.cli", "simulate", "--controller", "pid", "--scenario", "ideal"]
    cold = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert cold.returncode == 0, cold.stderr[-2000:]
    lines = [ln for ln in cold.stderr.splitlines() if "compiling" in ln]
    assert lines == ["ismc: compiling the pid kernel, about 9 s (once: numba caches it on disk)"], cold.stderr
    warm = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert warm.returncode == 0 and "compiling" not in warm.stderr, warm.stderr
