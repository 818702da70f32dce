"""`--check` (ismc.checkmode): a command's refusals before its work, and nothing else.

It must (1) pass, with exit 0 and its one line, where the command would start its work, and
compile, compute and write nothing: checked in a fresh interpreter whose numba and kernel
caches are empty directories and stay free of files; (2) refuse exactly what the command
refuses, with the same line and exit code; (3) be reachable from every door: the CLI, an
experiment file (`ismc run FILE --check`) and the Python API (`check_run`, `check_experiment`).
"""
from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ismc.cli import main
from ismc.errors import ParameterError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _ismc(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


CHECKED = [
    ["simulate", "--controller", "adaptive-ismc", "--scenario", "koala-lab-traction", "--out", "o/sim"],
    ["simulate", "--plant", "mujoco", "--t-end", "10"],
    ["batch", "--runs", "20000", "--controller", "ismc", "--vary", "mass=3:4.5", "--out", "o/mc"],
    ["batch", "--runs", "2000", "--controller", "pid", "--out", "o/mc2", "--engine", "dask", "--workers", "4"],
    ["compare", "--runs", "50", "--out", "o/cmp"],
    ["tune", "--controller", "ismc", "--gain", "law.gain=0.5:3", "--runs", "10", "--trials", "5", "--out", "o/tune"],
    ["reproduce", "--out", "o/rep"],
    ["run", str(EXAMPLES / "campaign_mass_friction.toml"), "--out", "o/run"],
    ["run", str(EXAMPLES / "pid_circle_ideal.toml"), "--out", "o/run2"],
    ["drive", "--port", "/nonexistent/koala", "--controller", "ismc", "--t-end", "20", "--out", "o/drive"],
]


def test_a_passed_check_compiles_computes_and_writes_nothing(tmp_path):
    """Every command with --check, in one fresh interpreter, on empty caches: each says it passed;
    afterwards neither cache holds a file and the working directory is empty (no --out made)."""
    caches = {"NUMBA_CACHE_DIR": tmp_path / "numba", "ISMC_KERNEL_DIR": tmp_path / "kernels"}
    work = tmp_path / "work"
    for d in (*caches.values(), work):
        d.mkdir()
    script = ("import sys; from ismc.cli import main\n"
              f"for argv in {[[*a, '--check'] for a in CHECKED]!r}:\n"
              "    code = main(argv)\n"
              "    print('EXIT', code, flush=True)\n")
    env = {**os.environ, **{k: str(v) for k, v in caches.items()}}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=work, env=env,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.splitlines()
    assert [line for line in lines if line.startswith("EXIT")] == ["EXIT 0"] * len(CHECKED), proc.stdout
    passed = [line for line in lines if "--check: every check passed; it would " in line]
    assert [p.split(" --check")[0] for p in passed] == [f"ismc {a[0]}" for a in CHECKED], proc.stdout
    assert all(p.endswith("nothing was computed or written") for p in passed)
    assert "the port was not opened" in passed[-1] and "20000 of 20000 runs to compute" in passed[2]
    assert "on a local Dask cluster of 4 workers" in passed[3]
    assert "compiling" not in proc.stderr, proc.stderr
    files = [p for d in caches.values() for p in d.rglob("*") if p.is_file()]
    assert not files, files
    assert not list(work.iterdir())


REFUSED = [
    ["simulate", "--t-end", "1e308", "--ts", "1e308"],
    ["simulate", "--t-end", "10", "--transient", "20"],
    ["simulate", "--reference", "circle", "--radius", "0.05", "--period", "1"],   # infeasible
    ["simulate", "--t-end", "4000000"],                                              # the record's memory
    ["simulate", "--plant", "mujoco", "--scenario", "koala-lab-traction", "--traction-control", "on", "--mu", "0.4",
     "--t-end", "1"],
    ["batch", "--runs", "0", "--controller", "ismc", "--out", "o/x"],
    ["batch", "--runs", "10", "--controller", "ismc", "--vary", "nosuch=1:2", "--out", "o/x"],
    ["compare", "--controller", "pid,nosuch", "--out", "o/c"],
    ["tune", "--controller", "ismc", "--gain", "law.nosuch=1:2", "--out", "o/t"],
    ["reproduce", "--t-end", "10", "--transient", "20"],
    ["drive", "--port", "/tmp/none", "--controller", "pid", "--robot", "koala", "--baud", "9600"],
    ["drive", "--port", "/tmp/none", "--controller", "pid", "--timeout", "1e308"],
    ["run", str(EXAMPLES / "nosuch.toml")],
]


@pytest.mark.parametrize("argv", REFUSED, ids=lambda a: " ".join(a[:3]))
def test_check_refuses_what_the_command_refuses_in_the_same_line(argv, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    plain = _ismc(argv)
    checked = _ismc([*argv, "--check"])
    assert plain[0] == 2 and plain[1] == "" or argv[0] in ("simulate", "drive"), plain
    assert checked[0] == plain[0] and checked[2] == plain[2], (plain, checked)
    assert checked[2].count("\n") == 1 and "Traceback" not in checked[2], checked
    assert not list(tmp_path.iterdir())


def test_check_refuses_an_experiment_file_as_run_does(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('kind = "campaign"\nout = "o"\n[campaign]\nruns = 4\nrecord = 5\n')
    plain, checked = _ismc(["run", str(f)]), _ismc(["run", str(f), "--check"])
    assert plain[0] == checked[0] == 2 and plain[2] == checked[2]
    assert "campaign.record must be in [0, runs = 4]" in checked[2]


def test_the_python_api_checks_as_simulate_and_run_experiment_do(tmp_path):
    from ismc.experiments.experiment import check_experiment, load_experiment
    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.simulate import check_run, simulate

    huge = paper_experiment("pid", "ideal", t_end=4e6)   # 8e7 samples: a record of tens of GB
    for fn in (check_run, simulate):
        with pytest.raises(ParameterError, match=r"^record=True for 80000000 samples needs "):
            fn(huge)
    with pytest.raises(ParameterError, match="record must be True or False"):
        check_run(huge, record="yes")
    assert int(check_run(huge, record=False).n_samples[0]) == 80_000_000   # metrics only: fits
    packed = check_run(paper_experiment("pid", "ideal", t_end=1.0))
    assert int(packed.n_samples[0]) == 20
    exp = load_experiment(EXAMPLES / "campaign_mass_friction.toml", out=str(tmp_path / "c"))
    line = check_experiment(exp)
    assert line.startswith(f"run the campaign into {tmp_path / 'c'}: 6 of 6 runs to compute; needs about ")
    assert not (tmp_path / "c").exists()
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "stranger.txt").write_text("not a campaign's")
    with pytest.raises(ParameterError, match="holds files that are not an ismc campaign"):
        check_experiment(exp)
