"""The mutation run's machinery (mutation/covmap.py, mutation/test_command.py): what a mutant
makes stale, what is kept warm, which lines numba compiles, how tests are selected.

A mutant runs against caches warmed on the unmutated sources (docs/testing.md, "The warm
caches"); these tests check the rules that make that safe, on the real source tree: numba
compiles a callee into its caller, so every file whose import closure holds the mutated file
must lose its cache entries, and nothing else needs to. No numba compile here: the tests read
sources and move files.
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "mutation"))
covmap = pytest.importorskip("covmap")
import test_command  # noqa: E402  (mutation/test_command.py)

PKG = ROOT / "src" / "ismc"


def test_a_layer_mutant_makes_every_kernel_template_stale_and_no_law():
    dep = {p.relative_to(PKG).as_posix() for p in covmap.dependents(PKG / "models/layers/friction.py")}
    # the plant template calls friction_torque; every other template imports the plant (directly or not)
    assert {"models/layers/friction.py", "simulation/kernel/plant.py", "simulation/kernel/integrator.py",
            "simulation/kernel/loop.py"} <= dep
    # a law does not import the friction layer: its cached code cannot hold it
    assert "control/laws/pid.py" not in dep and "control/laws/ismc.py" not in dep


def test_a_law_mutant_makes_the_laws_built_on_it_stale():
    dep = {p.relative_to(PKG).as_posix() for p in covmap.dependents(PKG / "control/laws/pid.py")}
    assert {"control/laws/pid.py", "control/laws/ismc.py", "simulation/kernel/flags.py"} <= dep
    assert "models/layers/friction.py" not in dep


def test_the_kernel_hash_covers_every_file_its_code_can_reach():
    """A generated kernel keeps its warm cache only if its name changes with every source it
    compiles in: the files its name hashes must include the import closure of the templates and
    of its law (else a mutant there would run a stale kernel)."""
    from ismc.simulation.kernel import specialize

    laws_dir = PKG / "control" / "laws"

    def is_law(f):
        return f.parent == laws_dir and f.name not in ("__init__.py", "base.py")

    templates = set()
    for name in (*specialize.TEMPLATES, "flags"):
        templates |= covmap.closure(PKG / "simulation" / "kernel" / f"{name}.py")
    for law in ("ismc.control.laws.pid", "ismc.control.laws.adaptive_ismc", "ismc.control.laws.discrete_ismc"):
        hashed = {Path(f).resolve() for f in (*specialize._common_files(), *specialize._law_files(law))}
        own = covmap.closure(PKG / (law.removeprefix("ismc.").replace(".", "/") + ".py"))
        # the templates' reach, but their default law (flags.py binds the PID) is replaced in a
        # generated kernel by the kernel's own law: that one's reach instead
        reach = {f for f in templates if not is_law(f)} | own
        missing = sorted(p.relative_to(PKG).as_posix() for p in reach - hashed)
        assert not missing, (law, missing)


def test_line_kinds_tell_compiled_from_python_lines():
    pid = (PKG / "control/laws/pid.py").read_text().splitlines()
    kinds = covmap.line_kinds(PKG / "control/laws/pid.py")
    body = next(i for i, ln in enumerate(pid, 1) if ln.startswith("def integrate_sigma"))
    post = next(i for i, ln in enumerate(pid, 1) if "def __post_init__" in ln)
    assert kinds[body + 1] == "compiled"          # inside @njit
    assert kinds[post + 1] == "python"            # the Params check runs in the interpreter
    assert kinds[1] == "module"
    # a dataclass's field default runs when the class is defined, at import, not in a test: it is
    # a module-level line (the selection of every test that imports the file), not a 'python' one
    # no test's coverage context ever sees (the first full run's heading_noise default: 0 tests)
    sensors = (PKG / "models/layers/sensors.py").read_text().splitlines()
    default = next(i for i, ln in enumerate(sensors, 1) if ln.strip().startswith("heading_noise:"))
    method = next(i for i, ln in enumerate(sensors, 1) if ln.strip().startswith("def noisy"))
    skinds = covmap.line_kinds(PKG / "models/layers/sensors.py")
    assert skinds[default] == "module" and skinds[method + 1] == "python"
    # a def's header runs with the code around it (at import for a top-level function or a
    # method): its defaults and annotations are module-level lines, its body is not
    metrics = (PKG / "simulation/metrics.py").read_text().splitlines()
    header = next(i for i, ln in enumerate(metrics, 1) if ln.startswith("def compute_metrics("))
    mkinds = covmap.line_kinds(PKG / "simulation/metrics.py")
    assert mkinds[header] == "module" and mkinds[header + 1] == "python"
    si = (PKG / "models/layers/speed_interface.py").read_text().splitlines()
    method = next(i for i, ln in enumerate(si, 1) if ln.strip().startswith("def si_gains("))
    sikinds = covmap.line_kinds(PKG / "models/layers/speed_interface.py")
    assert sikinds[method] == "module" and sikinds[method + 1] == "python"
    # every line of a kernel template is compiled into the kernels
    loop = covmap.line_kinds(PKG / "simulation/kernel/loop.py")
    fold = next(i for i, ln in enumerate((PKG / "simulation/kernel/loop.py").read_text().splitlines(), 1)
                if ln.startswith("def fold_sample"))
    assert loop[fold + 2] == "compiled"


def test_prepare_leaves_out_exactly_the_stale_entries_and_links_the_rest(tmp_path):
    warm, work = tmp_path / "warm", tmp_path / "work"
    stale_file = PKG / "models/layers/friction.py"
    kept_file = PKG / "control/laws/pid.py"
    sub_stale = test_command._cache_subpath(str(stale_file))
    sub_kept = test_command._cache_subpath(str(kept_file))
    for sub, stem in ((sub_stale, "friction"), (sub_stale, "actuator"), (sub_kept, "pid")):
        d = warm / "numba" / sub
        d.mkdir(parents=True, exist_ok=True)
        (d / f"{stem}.friction_torque-34.py311.nbi").write_text(stem)
        (d / f"{stem}.friction_torque-34.py311.1.nbc").write_text(stem)
    (warm / "kernels").mkdir()
    (warm / "kernels" / "ismc_kernel_abc.py").write_text("# kernel")
    dropped = test_command.prepare(warm, work, [str(stale_file)])
    assert dropped == 2
    assert not list((work / "numba" / sub_stale).glob("friction.*"))
    assert len(list((work / "numba" / sub_stale).glob("actuator.*"))) == 2
    kept = work / "numba" / sub_kept / "pid.friction_torque-34.py311.nbi"
    assert os.stat(kept).st_ino == os.stat(warm / "numba" / sub_kept / kept.name).st_ino   # a hard link
    assert not test_command.rebuilt(warm, work, [str(stale_file)])
    # a fresh index of the stale file, or a kernel the warm set lacks, is a rebuild
    (work / "numba" / sub_stale / "friction.friction_torque-34.py311.nbi").write_text("new")
    assert test_command.rebuilt(warm, work, [str(stale_file)])
    os.remove(work / "numba" / sub_stale / "friction.friction_torque-34.py311.nbi")
    (work / "kernels" / "ismc_kernel_def.py").write_text("# the mutant's kernel")
    assert test_command.rebuilt(warm, work, [str(stale_file)])


def test_select_takes_the_tests_that_run_the_line_cheapest_and_most_direct_first():
    path = "src/ismc/control/laws/pid.py"
    lines = (PKG / "control/laws/pid.py").read_text().splitlines()
    post = next(i for i, ln in enumerate(lines, 1) if "def __post_init__" in ln) + 1
    body = next(i for i, ln in enumerate(lines, 1) if ln.startswith("def integrate_sigma")) + 1
    cmap = {"tests": {"slow": [5.0, "passed"], "fast": [0.1, "passed"], "broken": [0.1, "failed"],
                      "kernel": [0.2, "passed"], "other": [0.1, "passed"]},
            "py_lines": {path: {str(post): ["slow", "fast", "broken"]}},
            "compiled": {path: ["kernel", "slow"]},
            "direct": {path: ["slow"]},
            "kernels_used": {"kernel": ["ismc_kernel_x.py"]}}
    # a Python line: who executed it, passing ones only, fastest first
    assert covmap.select(cmap, path, post) == ["fast", "slow"]
    # a compiled line: who calls compiled code holding the file; a direct caller first, then
    # through imports (with its kernel's compile counted in its cost)
    assert covmap.select(cmap, path, body) == ["slow", "kernel"]


def test_the_killers_of_a_files_other_mutants_run_first_nearest_line_first():
    """The history-first order: same tests, in a new order; a killer outside the selection (it
    does not run this line) is not added, a test named twice is run once."""
    import run  # mutation/run.py
    sel = ["a", "b", "c", "d", "e"]
    kills = {"src/ismc/x.py": [(10, "d"), (50, "b"), (12, "zz"), (11, "d"), (90, "a")],
             "src/ismc/y.py": [(20, "e")]}
    assert run._killers_first(sel, "src/ismc/x.py", 20, kills) == ["d", "b", "a", "c", "e"]
    assert run._killers_first(sel, "src/ismc/x.py", 80, kills) == ["a", "b", "d", "c", "e"]
    # a retest runs the tests added with --map-add first (written for the survivors), then the rest
    assert run._added_first(["d", "b", "a", "c", "e"], {"e", "a"}) == ["a", "e", "d", "b", "c"]
    assert run._killers_first(sel, "src/ismc/z.py", 20, kills) == sel          # no history: as selected
    assert sorted(run._killers_first(sel, "src/ismc/y.py", 1, kills)) == sorted(sel)


def _record(tmp_path: Path, test: Path) -> Path:
    """Run one test file under the recorder (as the map's run does); returns its output folder."""
    import subprocess

    out = tmp_path / "raw"
    env = dict(os.environ, ISMC_MAP_OUT=str(out), ISMC_TEST_PRECOMPILE="0",
               PYTHONPATH=os.pathsep.join([str(ROOT / "mutation" / "site"), str(ROOT / "mutation"), str(ROOT / "src")]))
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "recorder", "-p", "no:cacheprovider",
                           "--rootdir", str(tmp_path), str(test)], cwd=tmp_path, env=env,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-2000:]
    return out


def test_the_map_run_records_python_lines_and_compiled_calls(tmp_path):
    """The recorder on a real (tiny) test: coverage of a Python line and the dispatcher called."""
    test = tmp_path / "test_tiny.py"
    test.write_text("from ismc.control.laws.pid import PID\n\n"
                    "def test_routh():\n    PID(kp=2.0, ki=3.0, kd=2.0)\n")
    out = _record(tmp_path, test)
    tests = {}
    for f in out.glob("tests.*.json"):
        tests.update(json.loads(f.read_text()))
    assert [v[1] for v in tests.values()] == ["passed"]

    coverage = pytest.importorskip("coverage")
    cov = coverage.Coverage(data_file=str(out / ".coverage"), config_file=False)
    cov.combine([str(out)], keep=True)
    data = cov.get_data()
    pid = str((PKG / "control/laws/pid.py").resolve())
    ctx = data.contexts_by_lineno(pid)
    check = next(i for i, ln in enumerate(Path(pid).read_text().splitlines(), 1) if "if self.ki > 0.0" in ln)
    assert any(c.endswith("test_routh") for c in ctx.get(check, ())), "the Routh check was not mapped"
    raise_line = check + 1
    assert not any(ctx.get(raise_line, ())), "a line the test does not run was mapped to it"


def test_a_tests_child_process_is_recorded_under_the_tests_id(tmp_path):
    """mutation/site/sitecustomize.py: a Python child of a mapped test (as the CLI tests run
    `ismc` in a subprocess) records the lines it runs under that test's id, and only there."""
    test = tmp_path / "test_child.py"
    test.write_text("import subprocess, sys\n\n"
                    "def test_in_a_child():\n"
                    "    subprocess.run([sys.executable, '-c', 'from ismc.control.laws.pid import PID; "
                    "PID(kp=2.0, ki=3.0, kd=2.0)'], check=True)\n\n"
                    "def test_not_there():\n    assert True\n")
    out = _record(tmp_path, test)
    coverage = pytest.importorskip("coverage")
    cov = coverage.Coverage(data_file=str(out / ".coverage"), config_file=False)
    cov.combine([str(out)], keep=True)
    pid = str((PKG / "control/laws/pid.py").resolve())
    check = next(i for i, ln in enumerate(Path(pid).read_text().splitlines(), 1) if "if self.ki > 0.0" in ln)
    ctx = cov.get_data().contexts_by_lineno(pid).get(check, ())
    assert any(c.endswith("test_in_a_child") for c in ctx), ctx
    assert not any(c.endswith("test_not_there") for c in ctx)


def test_a_shared_fixtures_compiled_calls_go_to_every_test_that_uses_it(tmp_path):
    """A module-scoped fixture runs once, in the first test's setup: the compiled function it
    calls is recorded for both tests that use it, and not for a test that does not (the full
    run's noise tests share one simulated run and were in no kernel's selection)."""
    test = tmp_path / "test_shared.py"
    test.write_text(
        "import numpy as np\nimport pytest\n"
        "from ismc.control.controller import Controller\nfrom ismc.control.laws import pid\n"
        "from ismc.simulation.packing import controller_record\n\n"
        "@pytest.fixture(scope='module')\ndef shared():\n"
        "    return pid.init(controller_record(Controller(), 0.05)[()], 0.0, np.zeros(5), np.zeros(6))\n\n"
        "def test_first(shared):\n    assert tuple(shared) == (0.0, 0.0)\n\n"
        "def test_second(shared):\n    assert tuple(shared) == (0.0, 0.0)\n\n"
        "def test_alone():\n    assert True\n")
    out = _record(tmp_path, test)
    used = {}
    for f in out.glob("used.*.json"):
        used.update(json.loads(f.read_text()))
    pid_file = str((PKG / "control/laws/pid.py").resolve())
    calls = {t.rsplit("::", 1)[1]: {Path(f).resolve().as_posix() for _, f in v} for t, v in used.items()}
    assert pid_file in calls["test_first"] and pid_file in calls["test_second"], calls
    assert "test_alone" not in calls


def test_map_add_merges_new_tests_into_the_map_and_keeps_the_rest(tmp_path):
    """`--map-add`: a test written after the map runs once under the recorder and joins the
    selections of the lines it runs; the map's other entries stay; a second add of the same test
    replaces its entries rather than doubling them."""
    pid = "src/ismc/control/laws/pid.py"
    lines = (PKG / "control/laws/pid.py").read_text().splitlines()
    check = next(i for i, ln in enumerate(lines, 1) if "if self.ki > 0.0" in ln)
    mdir = tmp_path / f"map-{covmap.sources_hash()}"
    mdir.mkdir()
    old = {"built_s": 1.0, "tests_hash": "x", "tests": {"old": [0.5, "passed"]},
           "py_lines": {pid: {str(check): ["old"], "1": ["old"]}}, "compiled": {pid: ["old"]},
           "direct": {}, "kernels_used": {"old": []}}
    (mdir / "map.json").write_text(json.dumps(old))
    new = "tests/test_mutation_gaps.py::test_the_routh_hurwitz_check_of_the_pid_is_kd_kp_above_ki"
    for _ in range(2):
        covmap.extend(tmp_path, (new,), log=lambda s: None)
    cmap = json.loads((mdir / "map.json").read_text())
    assert cmap["tests"]["old"] == [0.5, "passed"] and cmap["tests"][new][1] == "passed"
    assert cmap["py_lines"][pid][str(check)] == sorted(["old", new])
    assert cmap["py_lines"][pid]["1"] == ["old"]          # a line the new test does not run
    assert cmap["compiled"][pid] == ["old"]                # the Routh check is Python: no compiled call
    assert covmap.select(cmap, pid, check)[:2] == sorted(["old", new], key=lambda t: cmap["tests"][t][0])
    assert [e["tests"] for e in cmap["extended"]] == [[new], [new]] and cmap["tests_hash"] == "x"


def test_a_mutant_that_does_not_parse_is_incompetent_and_runs_no_test(tmp_path, capsys):
    """cosmic-ray can write a file that is not Python (the keyword-only `*` of a signature as
    `+`): the command says so and fails without running a test, and the run counts the mutant
    incompetent (in neither the killed nor the survived count), not killed."""
    bad, good = tmp_path / "bad.py", tmp_path / "good.py"
    bad.write_text("def f(self, +, a: float) -> float:\n    return a\n")
    good.write_text("def f(self, *, a: float) -> float:\n    return a\n")
    spec, outputs = tmp_path / "spec.json", {}
    for module, rc, said in ((bad, 1, "mutation-check: incompetent: the mutant does not parse"),
                             (good, 0, "no test runs this line")):
        spec.write_text(json.dumps({"warm": str(tmp_path / "warm"), "work": str(tmp_path / "work"),
                                    "module": str(module), "dependents": [], "tests": []}))
        assert test_command.main([str(spec)]) == rc
        out = capsys.readouterr().out
        assert said in out
        outputs[rc] = out
    assert not (tmp_path / "work").exists()    # nothing prepared, nothing run
    wi = pytest.importorskip("cosmic_ray.work_item")   # the `mutation` extra: run.py's classification
    import run  # mutation/run.py

    def outcome(out, test_outcome):
        return run._outcome(wi.WorkResult(worker_outcome=wi.WorkerOutcome.NORMAL, output=out,
                                          test_outcome=test_outcome))

    assert outcome(outputs[1], wi.TestOutcome.KILLED) == "incompetent"
    assert outcome(outputs[0], wi.TestOutcome.SURVIVED) == "survived"
    assert outcome("FAILED tests/test_x.py::test_y - assert 1 == 2", wi.TestOutcome.KILLED) == "killed"
