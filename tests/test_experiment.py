"""Experiment files: `ismc run FILE` runs every example, stores the resolved experiment, which
runs again bit for bit; every bad file is one line naming the file, the line and the key."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ismc.cli import main
from ismc.errors import ParameterError
from ismc.experiments.experiment import experiment_file, load_experiment
from ismc.experiments.scenarios import paper_experiment
from ismc.io.tomlfile import key_line

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.toml"))


def _same_results(a: Path, b: Path, kind: str) -> None:
    if kind == "simulate":
        ra, rb = np.load(a / "arrays.npz"), np.load(b / "arrays.npz")
        assert np.array_equal(ra["record"], rb["record"], equal_nan=True)
    elif kind == "campaign":
        ta, tb = pq.read_table(a), pq.read_table(b)
        assert ta.num_rows > 0 and ta.column_names == tb.column_names
        for name in ta.column_names:  # bit for bit; NaN (a metric window not reached) equals NaN
            ca, cb = ta.column(name).to_numpy(zero_copy_only=False), tb.column(name).to_numpy(zero_copy_only=False)
            if ca.dtype.kind == "f":
                assert np.array_equal(ca.view(np.int64), cb.view(np.int64)), name
            else:
                assert np.array_equal(ca, cb), name
    elif kind == "tune":  # the same proposals (a seeded sampler) scored on the same draws
        ta, tb = pq.read_table(a / "trials.parquet"), pq.read_table(b / "trials.parquet")
        assert ta.num_rows > 0 and ta.equals(tb)
    elif kind == "compare":
        import json
        ja, jb = json.loads((a / "compare.json").read_text()), json.loads((b / "compare.json").read_text())
        assert ja["rows"] == jb["rows"] and ja["spec"] == jb["spec"] and ja["rows"]
    else:
        runs = sorted(p.name for p in (a / "results").iterdir())
        assert runs == sorted(p.name for p in (b / "results").iterdir()) and runs
        for r in runs:
            ra, rb = np.load(a / "results" / r / "arrays.npz"), np.load(b / "results" / r / "arrays.npz")
            assert np.array_equal(ra["record"], rb["record"], equal_nan=True), r


def test_there_are_examples_of_each_kind():
    kinds = {load_experiment(f).kind for f in EXAMPLES}
    assert {"simulate", "campaign", "reproduce", "compare"} <= kinds


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_runs_and_its_resolved_experiment_reruns_bit_for_bit(path, tmp_path, capsys):
    first, second = tmp_path / "first", tmp_path / "second"
    assert main(["run", str(path), "--out", str(first), "--no-progress"]) == 0
    stored = first / experiment_file(load_experiment(path).kind)
    assert stored.is_file()
    exp = load_experiment(stored)
    assert exp.out == str(first) and exp.kind == load_experiment(path).kind
    assert main(["run", str(first), "--out", str(second), "--no-progress"]) == 0  # DIR: its file
    _same_results(first, second, exp.kind)
    # the resolved file is complete: resolving it again gives the same data
    assert load_experiment(second / stored.name, out=str(first)).data == exp.data
    capsys.readouterr()


def test_the_file_sets_any_field_and_the_config_equals_the_api_one(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text('kind = "simulate"\nout = "x"\n[start]\nscenario = "koala-lab"\ncontroller = "pid"\n'
                 '[config]\nt_end = 2.0\n[config.controller.law]\nkp = 5.0\n'
                 '[config.plant.disturbance]\nkind = "sine"\namplitude_right = 0.01\n')
    import dataclasses
    cfg = load_experiment(f).config
    base = paper_experiment("pid", "koala-lab", t_end=2.0, transient_s=1.0)  # no transient_s: half the 2-s run
    want = base.replace(controller=dataclasses.replace(base.controller, law=dataclasses.replace(base.controller.law, kp=5.0)),
                        plant=dataclasses.replace(base.plant, disturbance=dataclasses.replace(
                            base.plant.disturbance, kind="sine", amplitude_right=0.01)))
    assert cfg == want


def test_switching_the_law_by_name_starts_from_its_defaults(tmp_path):
    f = tmp_path / "e.toml"
    f.write_text('kind = "simulate"\nout = "x"\n[start]\ncontroller = "ismc"\n'
                 '[config.controller.law]\nname = "pid"\nkd = 7.0\n')
    law = load_experiment(f).config.controller.law
    assert type(law).__name__ == "PID" and law.kd == 7.0 and law.kp == 9.17


BAD = [
    # (file text, regex of the one-line message after "FILE:")
    ('kind = "simulate"\nout = "x"\n[config.plant.robot]\nmass = -1.0\n',
     r"^:4: config\.plant\.robot\.mass must be in \(0, inf\), got -1$"),
    ('kind = "simulate"\nout = "x"\n[config.plant.robot]\nmass = "3.6"\n',
     r"^:4: config\.plant\.robot\.mass must be a number in \(0, inf\), got '3\.6'$"),
    ('kind = "simulate"\nout = "x"\n\n[config]\nt_end = 2.0\nmas = 3\n',
     r"^:6: config\.mas is not a field of SimulationConfig"),
    ('kind = "simulate"\nout = "x"\n[config.controller.law]\nname = "lqr"\n',
     r"^:4: config\.controller\.law\.name must be one of pid, ismc, ismc-sign, .*; got 'lqr'$"),
    ('kind = "simulate"\nout = "x"\n[config.controller.law]\ngain = 2.0\n[start]\ncontroller = "pid"\n',
     r"^:4: config\.controller\.law\.gain is not a field of PID"),
    ('kind = "simulate"\nout = "x"\n[config.plant.speed_interface]\nenabled = "no"\n',
     r"^:4: config\.plant\.speed_interface\.enabled must be true or false, got 'no'$"),
    ('kind = "simulate"\nout = "x"\n[config.controller]\nlookahead = -0.1\n',
     r"^:4: config\.controller\.lookahead must be in \(0, inf\) m"),
    ('kind = "simulate"\nout = "x"\n[config.controller.law.pid]\nkp = -9.17\n',
     r"^:4: config\.controller\.law\.pid\.kp must be in \[0, inf\), got -9\.17$"),
    ('kind = "simulate"\nout = "x"\n[config]\nreference = {radius = 2.0}\n',
     r"^:4: config\.reference\.radius is not a field of FigureEight"),
    ('kind = "simulate"\nout = "x"\n[config]\nmax_step = 1e-9\n',
     r"^:4: config\.max_step .*at most 10000"),
    ('kind = "simulate"\nout = "x"\n[config]\nt_end = 1e308\n',
     r"^:4: config\.t_end = 1e\+308 is inf samples"),
    ('kind = "simulate"\nout = "x"\n[config]\nt_end = 1.02\n',
     r"^:4: config\.t_end = 1\.02 must be a whole number"),
    ('kind = "simulate"\nout = "x"\n[config]\ninitial_pose = [0.0, 0.0]\n',
     r"^:4: config\.initial_pose must be 3 finite numbers"),
    ('kind = "simulate"\nout = "x"\n[config.plant.link]\ncommand_latency = 0.06\n',
     r"^:4: config\.plant\.link\.command_latency must be in \[0, Ts\)"),
    ('kind = "simulat"\nout = "x"\n', r"^:1: kind must be one of simulate, campaign, reproduce, compare, tune, emulate; got 'simulat'$"),
    ('kind = "simulate"\n', r"^: out must be the result directory"),
    ('kind = "simulate"\nout = "x"\nseed = 3\n', r"^:3: seed is not a key of an experiment"),
    ('kind = "reproduce"\nout = "x"\n[config]\nt_end = 2.0\n', r"^:3: config is not used by kind = 'reproduce'"),
    ('kind = "simulate"\nout = "x"\n[start]\nscenario = "mars"\n', r"^:4: start\.scenario must be one of ideal, koala-lab, koala-lab-traction, koala-lab-slippery, koala-speed; got 'mars'$"),
    ('kind = "simulate"\nout = "x"\n[start]\ncontroller = "foo"\n', r"^:4: start\.controller must be one of pid, ismc"),
    ('kind = "campaign"\nout = "x"\n[campaign]\nruns = 0\n', r"^:4: campaign\.runs must be an integer in \[1, "),
    ('kind = "campaign"\nout = "x"\n[campaign]\nruns = true\n', r"^:4: campaign\.runs must be an integer in \[1, .*got True$"),
    ('kind = "campaign"\nout = "x"\n[campaign]\nruns = 4\nrecord = 5\n', r"^:5: campaign\.record must be in \[0, runs = 4\]"),
    ('kind = "campaign"\nout = "x"\n[campaign.vary]\nlookahead = [-0.1, 0.1]\n',
     r"^:4: range of lookahead \[-0\.1, 0\.1\] is not allowed: Controller\.lookahead"),
    ('kind = "campaign"\nout = "x"\n[campaign.vary]\nmas = [3.0, 4.0]\n', r"^:4: unknown parameter 'mas'"),
    ('kind = "campaign"\nout = "x"\n[campaign.vary]\nmass = [3.0]\n', r"^:4: campaign\.vary\.mass must be 2 finite numbers"),
    ('kind = "reproduce"\nout = "x"\n[reproduce]\nt_end = 1.01\n', r"^:4: reproduce.t_end = 1\.01 must be a whole number"),
    ('kind = "simulate"\nout = "x"\n[config\n', r"^:3: not valid TOML"),
]


@pytest.mark.parametrize("text, match", BAD, ids=[str(i) for i in range(len(BAD))])
def test_a_bad_file_is_one_line_naming_the_line_and_the_key(text, match, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_experiment(f)
    msg = str(info.value)
    assert msg.startswith(str(f)) and "\n" not in msg, msg
    import re
    assert re.search(match, msg[len(str(f)):]), msg


def test_the_cli_refuses_a_bad_file_with_exit_2_and_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('kind = "simulate"\nout = "x"\n[config.plant.robot]\nmass = 0.0\n')
    for args in ([str(f)], [str(tmp_path / "missing.toml")], [str(tmp_path)], [str(f), "--out", ""],
                 [str(f), "--out", str(f)]):
        proc = subprocess.run([sys.executable, "-m", "ismc.cli", "run", *args], capture_output=True, text=True,
                              timeout=120, cwd=tmp_path)
        assert proc.returncode == 2 and proc.stdout == "", proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert ":4: config.plant.robot.mass must be in (0, inf), got 0" in subprocess.run(
        [sys.executable, "-m", "ismc.cli", "run", str(f)], capture_output=True, text=True, timeout=120).stderr


def test_an_output_that_is_a_file_is_refused_before_any_work(tmp_path):
    (tmp_path / "taken").write_text("")
    f = tmp_path / "e.toml"
    f.write_text('kind = "simulate"\nout = "taken"\n')
    proc = subprocess.run([sys.executable, "-m", "ismc.cli", "run", str(f)], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and "e.toml:2: out 'taken' is a file" in proc.stderr, proc.stderr


@pytest.mark.parametrize("path, line", [
    (("kind",), 1), (("config", "plant", "robot", "mass"), 5), (("config", "plant", "robot"), 4),
    (("config", "plant", "robot", "inertia"), 4), (("config", "ts"), 3), (("config", "seed"), 2),
    (("campaign", "vary", "mass"), 7), (("nothing",), None)])
def test_key_line_finds_keys_tables_and_dotted_keys(path, line):
    text = ('kind = "x"  # comment\n[config]\nts = 0.05\n[config.plant.robot]\nmass = 3.0\n'
            '[campaign]\nvary.mass = [1, 2]\n')
    assert key_line(text, path) == line
