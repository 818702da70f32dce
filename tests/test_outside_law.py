"""A law from outside the package: the example package examples/ismc_sampled_pd, installed (its
entry point of the group ``ismc.laws``) or registered with `ismc.register_law`, runs in
simulate, batch (and its report), a gain campaign and StepController; a module that breaks the
protocol is refused at registration, one line per violation."""
from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from numba import njit

import ismc
from ismc import cli
from ismc.control import registry
from ismc.control.controller import make_controller
from ismc.errors import ParameterError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ismc_sampled_pd"
MODULE = "ismc_sampled_pd.law"


def _register():
    sys.path.insert(0, str(EXAMPLE / "src"))
    names = ismc.register_law(MODULE)
    return sys.modules[MODULE], names


def check_register_law_makes_it_a_law_everywhere(tmp_path: Path) -> None:
    """Run in a child process (see `test_an_outside_law_runs_everywhere_a_built_in_one_does`)."""
    import contextlib
    import io

    mod, names = _register()
    assert names == ("sampled-pd",) and registry.law_names()[-1] == "sampled-pd"
    assert ismc.register_law(mod) == names                       # again: a no-op
    law = registry.default_law("sampled-pd")
    assert registry.name_of(law) == "sampled-pd" and registry.module_of(law) is mod

    # simulate: stable gains (both poles at -2 1/s) track the eight on the ideal plant
    cfg = ismc.paper_experiment("sampled-pd", "ideal", t_end=10.0, transient_s=5.0)
    result = ismc.simulate(cfg)
    m = ismc.compute_metrics(result)
    assert result.status == "ok" and m["max_error_m"] >= 0.9 - 1e-12   # at least the start's 0.9 m
    assert m["max_error_after_transient_m"] < 0.1 * m["max_error_m"]
    assert SimulationConfigRoundTrip(cfg)

    # the command line: simulate, and a gain campaign over its kd with its report
    out_text = io.StringIO()
    with contextlib.redirect_stdout(out_text):
        assert cli.main(["simulate", "--controller", "sampled-pd", "--scenario", "ideal", "--t-end", "10"]) == 0
    assert "sampled-pd on eight, scenario ideal, 10 s" in out_text.getvalue()
    out = tmp_path / "mc"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(["batch", "--controller", "sampled-pd", "--scenario", "ideal", "--runs", "3",
                         "--vary", "law.kd=3:5", "--t-end", "10", "--out", str(out), "--no-progress"]) == 0
        assert cli.main(["report", str(out)]) == 0
    from ismc.experiments.campaign import read_campaign
    manifest, table = read_campaign(out)
    kd = table.column("law.kd").to_numpy()
    assert table.num_rows == 3 and np.all((3 <= kd) & (kd <= 5))
    assert manifest["parameters"]["law.kd"] == {"unit": "1/s", "doc": "field kd of the sampled-pd law"}
    assert (out / "_report" / "report.html").is_file()

    # ismc tune on its gain: each trial's kd within the searched range, the best one reported
    from ismc.experiments.tune import TRIALS_FILE
    import pyarrow.parquet as pq
    tuned = io.StringIO()
    with contextlib.redirect_stdout(tuned), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main(["tune", "--controller", "sampled-pd", "--scenario", "ideal", "--gain", "law.kd=3:5",
                         "--runs", "2", "--trials", "3", "--seed", "1", "--t-end", "10",
                         "--out", str(tmp_path / "tune")]) == 0
    assert tuned.getvalue().startswith("best of 3 trials (3 run now): law.kd = "), tuned.getvalue()
    trials = pq.read_table(tmp_path / "tune" / TRIALS_FILE)
    kd = trials.column("law.kd").to_numpy()
    assert trials.num_rows == 3 and np.all((3 <= kd) & (kd <= 5))


def check_step_controller_runs_the_outside_law_as_its_equations_say() -> None:
    """z_k = y_d'' - kp e_k - kd (e_k - e_{k-1}) / Ts, with e_{-1} = e_0; y_d'' from the PID
    with all gains 0 (its z is the feedforward alone). Run in a child process."""
    from ismc.control.controller import Controller
    from ismc.control.laws.pid import PID
    from ismc.references.trajectories import FigureEight
    from ismc.simulation.step import StepController

    ts = 0.05
    law = registry.default_law("sampled-pd")
    step = StepController(make_controller("sampled-pd"), FigureEight(), ts=ts)
    ff = StepController(Controller(law=PID(kp=0.0, ki=0.0, kd=0.0)), FigureEight(), ts=ts)
    m0, m1 = (0.0, 0.0, 0.0, 0.0, 0.0), (0.01, 0.002, 0.03, 0.2, 0.1)
    st = step.init(0.0, m0)
    _, st, info0 = step.update(0.0, m0, st)
    _, _, ff0 = ff.update(0.0, m0, ff.init(0.0, m0))
    np.testing.assert_allclose(info0["e"], [-0.9, 0.0], atol=1e-12)     # y(0) = (L, 0), y_d(0) = (1, 0)
    np.testing.assert_allclose(info0["z"], ff0["z"] - law.kp * info0["e"], rtol=0, atol=1e-12)  # no kick
    _, st, info1 = step.update(ts, m1, st)
    fst = ff.init(0.0, m0)
    _, fst, _ = ff.update(0.0, m0, fst)
    _, _, ff1 = ff.update(ts, m1, fst)
    want = ff1["z"] - law.kp * info1["e"] - law.kd * (info1["e"] - info0["e"]) / ts
    np.testing.assert_allclose(info1["z"], want, rtol=0, atol=1e-10)
    assert np.isnan(info1["s"]).all() and np.isnan(info1["gain"])


def test_an_outside_law_runs_everywhere_a_built_in_one_does(tmp_path):
    """register_law, then simulate, batch, a gain campaign, its report, ismc tune and StepController.

    In a child process with its own numba and kernel caches: a process that compiles kernels
    of an outside law and of a built-in one can leave, in the built-in one's numba cache, types
    that name the outside module (numba pickles the unions it typed), and a later process without
    that module on its path could not load them. The suite's shared caches stay clean."""
    from ismc.simulation.kernel.specialize import cold_cache_env

    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            "from pathlib import Path; import test_outside_law as t; "
            f"t.check_register_law_makes_it_a_law_everywhere(Path({str(tmp_path)!r})); "
            "t.check_step_controller_runs_the_outside_law_as_its_equations_say(); print('checked')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=cold_cache_env(tmp_path / "caches"), cwd=tmp_path, timeout=1200)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("checked"), proc.stderr[-4000:]


def SimulationConfigRoundTrip(cfg) -> bool:  # noqa: N802 - reads as a check
    """A config of the outside law survives to_dict / from_dict (campaign specs, experiment files)."""
    from ismc.simulation.config import SimulationConfig
    return SimulationConfig.from_dict(cfg.to_dict()) == cfg


def test_the_installed_package_registers_through_its_entry_point(tmp_path):
    """pip-installed into a target directory: a fresh interpreter with it on sys.path finds the
    law by the entry point alone (no register_law) and simulates it from the command line."""
    import shutil
    source = tmp_path / "src"   # a copy: setuptools writes build/ and *.egg-info into the tree it builds
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    target = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                          "--no-build-isolation", "--target", str(target), str(source)],
                         capture_output=True, text=True, timeout=300)
    assert pip.returncode == 0, pip.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run([sys.executable, "-m", "ismc", "simulate", "--controller", "sampled-pd",
                           "--scenario", "ideal", "--t-end", "4"], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.splitlines()[1] == "sampled-pd on eight, scenario ideal, 4 s, Ts = 0.05 s: ok"


# --------------------------------------------------------------------------- refusals

@njit
def _init(cp, t, m, r):
    return (0.0,)


def _module(name="ismc_no_such_law", **attrs) -> types.ModuleType:
    from ismc.control.laws import pid
    mod = types.ModuleType(name)
    base = {"Params": pid.PID, "State": pid.State, "NAMES": {"my-law": pid.PID},
            "init": pid.init, "update": pid.update, "commit": pid.commit}
    for k, v in {**base, **attrs}.items():
        if v is not None:
            setattr(mod, k, v)
    return mod


@pytest.mark.parametrize("attrs, line", [
    ({"Params": None}, "ismc_no_such_law: no Params (the frozen dataclass of the law's gains)"),
    ({"State": None}, "ismc_no_such_law: no State (a typing.NamedTuple of floats, the law's memory)"),
    ({"NAMES": None}, "ismc_no_such_law: no NAMES"),
    ({"init": None}, "ismc_no_such_law: no init (a numba.njit function of 4 arguments)"),
    ({"update": None}, "ismc_no_such_law: no update (a numba.njit function of 5 arguments)"),
    ({"commit": None}, "ismc_no_such_law: no commit (a numba.njit function of 8 arguments)"),
    ({"update": _init}, "ismc_no_such_law: update must take 5 positional arguments (cp, st, t, m, r), "
                        "got update(cp, t, m, r)"),
    ({"NAMES": {"pid": None}}, "ismc_no_such_law: law name 'pid' is taken by the built-in law ismc.control.laws.pid"),
    ({"NAMES": {}}, "ismc_no_such_law: NAMES must be a non-empty dict"),
    ({"OUTPUT": "torque"}, "ismc_no_such_law: OUTPUT must be one of acceleration, velocity, got 'torque'"),
    ({"COMMANDS": ("thrust",)}, "ismc_no_such_law: COMMANDS must be a non-empty tuple within ('torque', 'speed')"),
])
def test_a_module_that_breaks_the_protocol_is_refused_line_by_line(attrs, line):
    before = registry.law_names()
    with pytest.raises(registry.LawProtocolError) as info:
        ismc.register_law(_module(**attrs))
    lines = str(info.value).splitlines()
    assert line in "\n".join(lines), lines
    assert any(x.startswith(line) for x in lines), lines
    # and it is not importable by its name: one more line, about that
    assert lines[-1] == ("ismc_no_such_law: must be importable by its name (the compiled kernel imports "
                         "it); put it in a package or on sys.path")
    assert registry.law_names() == before


def test_every_violation_gets_its_own_line_and_bad_names_are_one_line():
    with pytest.raises(registry.LawProtocolError) as info:
        ismc.register_law(_module(Params=None, init=None, NAMES={"ismc": None}))
    lines = str(info.value).splitlines()
    assert len(lines) == 5, lines   # Params, init, the taken name, its factory, importability
    with pytest.raises(ParameterError, match=r"^register_law: cannot import 'no_such_package.law'"):
        ismc.register_law("no_such_package.law")
    with pytest.raises(ParameterError, match=r"controller must be one of pid, .*; got 'ismcc' \(did you mean 'ismc'\?\)"):
        registry.module_named("ismcc")
