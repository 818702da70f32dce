"""`ismc simulate --plant mujoco` and `ismc reproduce --plant mujoco` (real MuJoCo, short runs, one
worker): the analytic plant's outputs, and a one-line error (exit 2) for what the MuJoCo plant
does not model."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ismc.cli import main
from ismc.io.store import load_result
from ismc.plants import mujoco_koala as mk


def _error(capsys, *args) -> str:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    return lines[0]


def test_simulate_on_mujoco_prints_metrics_and_stores_the_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--plant", "mujoco", "--scenario", "koala-lab", "--t-end", "2",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("feasibility of eight over 2 s: ")  # the reference's line, then the run's
    assert text.splitlines()[1] == "ismc on eight, scenario koala-lab on the MuJoCo plant, 2 s, Ts = 0.05 s: ok"
    assert "max |e| t>=1s [cm]" in text and f"wrote {out}" in text
    r = load_result(out)
    assert r.status == "ok" and r.samples_done == 40
    assert r.config.plant.robot == mk.model_facts().robot()          # the MJCF's values, stored
    assert r.config.controller.traction_mu == mk.model_facts().mu    # traction-aware, as reproduce
    assert np.all(np.isfinite(r.record[:, :5]))
    assert main(["plot", str(out)]) == 0  # the analytic plant's figures draw it
    assert all((out / f"{name}.png").exists() for name in ("plane", "errors", "torques", "sliding"))


@pytest.mark.parametrize("args, match", [
    (("--scenario", "koala-speed"),
     r"^ismc simulate: error: --plant mujoco: speed_interface.enabled is not supported on the MuJoCo plant"),
    (("--scenario", "koala-lab-slippery"),
     r"^ismc simulate: error: --plant mujoco: plant.traction.mu = 0.35 is not the MJCF's tyre friction \(0.8\)"),
    (("--scenario", "koala-lab", "--ts", "0.0125", "--t-end", "1"),
     r"^ismc simulate: error: --plant mujoco: --ts = 0.0125 must be a whole number of MuJoCo steps of 0.001 s"),
], ids=["speed-interface", "other-floor", "ts"])
def test_simulate_on_mujoco_refuses_what_it_does_not_model(args, match, capsys, tmp_path):
    import re
    line = _error(capsys, "simulate", "--plant", "mujoco", *args, "--out", str(tmp_path / "x"))
    assert re.search(match, line), line
    assert not (tmp_path / "x").exists()


def test_reproduce_on_mujoco_writes_the_usual_outputs(tmp_path, monkeypatch, capsys):
    import ismc.experiments.reproduce as R

    real = R.configs
    monkeypatch.setattr(R, "configs", lambda scenario, **kw: real(scenario, t_end=3.0, transient_s=1.5,
                                                                 torque_limit=kw.get("torque_limit", "traction")))
    assert main(["reproduce", "--plant", "mujoco", "--workers", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    assert "ismc reproduce - scenario koala-lab" in capsys.readouterr().out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["plant"] == "mujoco" and metrics["command"].endswith("--plant mujoco")
    for run in ("pid", "ismc", "ismc_sign"):
        assert metrics[run]["status"] == "ok"
        assert (tmp_path / "results" / run / "arrays.npz").exists()
    assert "ismc_no_latency_max_error_after_transient_m" in metrics
    assert (tmp_path / "report.html").stat().st_size > 10_000
    assert list(tmp_path.glob("fig*.png"))
    line = _error(capsys, "reproduce", "--plant", "mujoco", "--workers", "0", "--out", str(tmp_path / "y"))
    assert "workers must be an integer in [1, 256], got 0" in line and not (tmp_path / "y").exists()
