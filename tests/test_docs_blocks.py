"""The README's and the docs' code blocks run as written.

Every fenced block of README.md and docs/**/*.md has a language: ``python`` (executed, the
blocks of one file in order in one namespace, in a temporary directory), ``sh`` (each command
run: ``ismc ...`` through `ismc.cli.main`, the console script's own function, in a temporary
directory), ``console`` (the ``$ `` lines are commands), ``toml`` (an experiment file is run
with ``ismc run``; the entry-point snippet is checked against the example package), and
``text`` (outputs, synopses, diagrams: not run). A block without a language fails: a new block
must say what it is.

Commands and blocks too long for the suite (this file may add at most about a minute of
CPU to `make test`) are listed below, each with its reason and its cost; they are run as written
plus ``--check`` (`ismc.checkmode`: the command's own checks before any work, then exit 0 with
nothing computed or written), and with ``ISMC_DOCS_RUN_ALL=1`` they are run for real instead. Commands that
cannot run here at all (installing into the environment, ``make`` targets, a Dask cluster on
other machines) are listed with their reason. A command on a serial port runs as written: with
no robot on the machine it passes every check before the port and ends at opening it, which
the test asserts. Outputs the docs show that are deterministic (the README's table of
`ismc reproduce`) are compared with what the command prints.
"""
from __future__ import annotations

import ast
import contextlib
import io
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LANGS = {"python", "sh", "console", "toml", "text"}
RUN_ALL = os.environ.get("ISMC_DOCS_RUN_ALL") == "1"

# ---- commands not run for real in the suite: run with --check (the command's checks before work);
# ISMC_DOCS_RUN_ALL=1 runs them. The costs: CPU seconds on the 2-core reference machine with
# warm kernel caches and 1 numba thread, measured for the 1000-run campaigns (4.6 s, 1.9-3.7 ms
# a run by the machine's load) and estimated from them for the others.
VALIDATE = {
    "ismc batch --runs 20000 --controller ismc --vary mass=3.0:4.5 --vary coulomb=0:0.1 --seed 7 --out out/mc":
        "20000 runs of 80 s: 40-75 s of CPU",
    "ismc batch --runs 20000 --controller ismc --vary mass=3.0:4.5 --seed 7 --out out/mc --engine dask --workers 4":
        "20000 runs on a local Dask cluster of 4 processes: 40-75 s of CPU, and the cluster's start",
    "ismc batch --runs 200000 --controller ismc --vary mass=3.0:4.5 --seed 7 --out out/mc --engine dask "
    "--scheduler tcp://SCHEDULER-HOST:8786":
        "needs a Dask scheduler at SCHEDULER-HOST (a placeholder for the user's machine) and 200000 runs",
    "ismc batch --controller ismc --vary law.gain=0.5:2 --vary law.pid.kp=5:10 --runs 1000 --out out/gains":
        "1000 runs, 4.6 s of CPU; the README's gain campaign (the same options, seed 7) runs for real",
    "ismc batch --controller adaptive-ismc --vary law.gain_max=2.5:4 --runs 1000 --out out/adaptive":
        "1000 runs of the adaptive ISMC, 5 s of CPU warm (30 s when its batch kernel compiles)",
    "ismc tune --controller ismc --gain law.gain=0.5:3 --gain law.pid.kp=6:12 --vary mass=3:4.5 "
    "--vary coulomb=0:0.06 --runs 100 --trials 40 --tv-max 5 --t-end 40 --out out/tune":
        "40 trials of 100 runs of 40 s: 4000 half-length runs and the optimizer, 5-10 s of CPU and more",
    "ismc reproduce --scenario koala-speed --speed-lead lead.toml":
        "the three runs and every figure, about 10 s of CPU; `ismc reproduce` (make demo) runs for real",
    "ismc drive --port /tmp/koala --robot koala --baud 38400 --controller ismc --t-end 20 --out out/rehearsal":
        "the emulator rehearsal: its block runs for real in test_the_emulator_rehearsal_runs_as_written "
        "(real time, marked realtime)",
    "ismc drive --port /tmp/koala25 --controller pid --t-end 20 --out out/rehearsal25":
        "the emulator rehearsal on a Koala 2.5: the same block, the same test",
}
VALIDATE_PY = {
    # (file, first line of the block): reason; `execute(plan)` becomes the plan (prepare: every
    # check, nothing written), the statements that read the outcome are left out
    ("README.md", "from ismc.experiments.campaign import CampaignSpec, prepare, execute"):
        "20000 runs: 40-75 s of CPU",
    ("docs/campaigns.md", "from ismc.experiments.campaign import CampaignSpec, DaskEngine, prepare, execute"):
        "20000 runs with time series: 40-75 s of CPU",
}
# ---- commands that cannot run here, with the reason (matched by their first words)
NOT_RUN = {
    "make demo": "builds .venv and runs `ismc reproduce`: the Makefile's recipe is checked, "
                 "`ismc reproduce` runs for real (test_make_demo_is_ismc_reproduce_and_prints_the_readme_table)",
    "make test": "the test suite itself",
    "make docs": "installs the docs extra and builds the site: `make docs` (mkdocs --strict) is its own check",
    "pip install ismc[tune]": "installs into the environment; the test extra has optuna, `ismc tune` is validated",
    "pip install examples/ismc_sampled_pd": "installs into the environment: installed here into a target "
                                            "directory instead (test_the_outside_law_commands_run_as_written)",
    "dask scheduler": "a Dask cluster on the user's machines",
    "dask worker tcp://SCHEDULER-HOST:8786": "a Dask cluster on the user's machines",
}
NOT_RUN_PY = {
    ("docs/campaigns.md", "import pandas as pd, polars as pl"):
        "pandas and polars are not dependencies of ismc (run when both are installed)",
    ("docs/benchmarks.md", "import functools"): "an excerpt of a measured patch, not a program",
    ("docs/benchmarks.md", "@functools.lru_cache(maxsize=64)"): "an excerpt of a measured patch, not a program",
    ("docs/benchmarks.md", "if not LATENCY or t0 >= t_switch:"): "an excerpt of the kernel's loop, not a program",
    ("docs/benchmarks.md", "@njit(**_JIT)"): "an excerpt of a measured patch, not a program",
}
# ---- the blocks that need what another block writes, and what makes it here
SETUP = {
    # docs/campaigns.md's readers (ismc verify, ismc report, ismc.io.dataset.read) read out/mc, the
    # 20000-run campaign of its Python example (validated above): here its spec with 200 runs
    # README.md's and docs/references.md's commands and files name examples/ paths relative to
    # the repository
    "README.md": f"import shutil; shutil.copytree({str(ROOT / 'examples')!r}, 'examples')\n",
    "docs/references.md": f"import shutil; shutil.copytree({str(ROOT / 'examples')!r}, 'examples')\n",
    "docs/campaigns.md": 'from ismc.experiments.campaign import CampaignSpec, prepare, execute\n'
                         'from ismc.experiments.scenarios import paper_experiment\n'
                         'execute(prepare(CampaignSpec.from_config(paper_experiment("ismc", t_end=80.0), '
                         '{"mass": (3.0, 4.5)}, runs=200, seed=7, record=3), "out/mc"))\n',
    # identify.md's commands read lead.toml, written by its first command (run, in order)
}
# The console block of campaigns.md shows `ismc verify` on a campaign with runs missing and a part
# set aside (a state the dataset tests make): its command runs, its output is not compared; the
# other outputs the docs show (sizes, free disk, timings) depend on the machine.
SERIAL_PORT = "/dev/ttyUSB0"
#: shell words of the emulator rehearsal (docs/hardware.md), which runs whole under bash
SHELL = ("until", "kill")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int          # 1-based line of the opening fence
    lang: str
    text: str          # dedented body

    @property
    def where(self) -> str:
        return f"{self.rel}:{self.line}"

    @property
    def rel(self) -> str:
        return self.path.relative_to(ROOT).as_posix()

    @property
    def first(self) -> str:
        return next(line.strip() for line in self.text.splitlines() if line.strip())


FENCE = re.compile(r"^(\s*)```(\S*)\s*$")


def blocks(path: Path) -> list[Block]:
    lines = path.read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m:
            j = i + 1
            while not re.match(r"^\s*```\s*$", lines[j]):
                j += 1
            out.append(Block(path, i + 1, m.group(2), textwrap.dedent("\n".join(lines[i + 1:j]))))
            i = j
        i += 1
    return out


ALL = [b for f in FILES for b in blocks(f)]


def commands(block: Block) -> list[list[str]]:
    """The argv of each command of a sh or console block (continuations joined, comments off)."""
    text = block.text
    if block.lang == "console":
        text = "\n".join(line[2:] for line in text.splitlines() if line.startswith("$ "))
    text = text.replace("\\\n", " ")
    return [argv for argv in (shlex.split(line, comments=True) for line in text.splitlines()) if argv]


def key(argv) -> str:
    return " ".join(argv)


def _listed(argv, table) -> str | None:
    text = key(argv)
    return next((reason for prefix, reason in table.items() if text == prefix or text.startswith(prefix + " ")), None)


def run_ismc(argv) -> tuple[int, str, str]:
    """`ismc ARGV` in this process (the console script calls `ismc.cli.main`): exit code, stdout, stderr."""
    from ismc.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exc:   # argparse's error(): exit 2 with one line
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def _check(argv) -> None:
    """`ismc ARGV --check`: the command's own checks before any work pass (exit 0, its one line)."""
    code, out, err = run_ismc([*argv[1:], "--check"])
    assert code == 0 and f"{key(argv[:2])} --check: every check passed" in out, (key(argv), out, err)


# ------------------------------------------------------------------------------ the inventory

def test_every_block_says_what_it_is():
    untagged = [b.where for b in ALL if b.lang not in LANGS]
    assert not untagged, f"blocks without a language in {sorted(LANGS)}: {untagged}"
    assert len(ALL) > 40 and {b.lang for b in ALL} == LANGS


def test_every_command_is_run_validated_or_listed_with_a_reason():
    """Each command of a sh/console block is an `ismc` command (run or validated) or is listed in
    NOT_RUN; and each entry of the lists is still in the docs (no stale entry)."""
    seen = set()
    for b in (b for b in ALL if b.lang in ("sh", "console")):
        for argv in commands(b):
            seen.add(key(argv))
            assert argv[0] == "ismc" or _listed(argv, NOT_RUN) or b.rel == "docs/hardware.md" and argv[0] in SHELL, \
                (b.where, argv)
    stale = [c for c in (*VALIDATE, *NOT_RUN) if not any(s == c or s.startswith(c + " ") for s in seen)]
    assert not stale, f"listed but in no block: {stale}"
    firsts = {(b.rel, b.first) for b in ALL if b.lang == "python"}
    assert not [k for k in (*VALIDATE_PY, *NOT_RUN_PY) if k not in firsts]


# ------------------------------------------------------------------------------ running them

def _run_or_validate(block: Block, argv: list[str]) -> None:
    text = key(argv)
    if _listed(argv, NOT_RUN) or block.rel == "docs/hardware.md" and (argv[0] in SHELL or "&" in argv):
        return   # the rehearsal's shell lines: the block runs whole in its own (real-time) test
    if "sampled-pd" in argv:   # needs the example package installed: its own test below
        return
    if text in VALIDATE:
        if argv[1] != "batch":
            if RUN_ALL and not text.startswith("ismc drive --port /tmp/koala"):
                code, out, err = run_ismc(argv[1:])
                assert code == 0, (block.where, text, err[-2000:])
            else:   # the rehearsal runs for real in its own (real-time) test
                _check(argv)
            return
        # a campaign in a directory of its own, as on a fresh machine: the docs reuse out/mc for
        # campaigns of other specs, which would refuse one another
        with _fresh_dir():
            if not RUN_ALL:
                _check(argv)
                return
            code, out, err = run_ismc(argv[1:])
        assert code == 0, (block.where, text, err[-2000:])
        return
    code, out, err = run_ismc(argv[1:])
    if SERIAL_PORT in argv:   # no robot here: every check passed, the port could not be opened
        assert code == 2 and SERIAL_PORT in err and "Traceback" not in err, (block.where, err)
        assert len(err.strip().splitlines()) == 1 and "error: cannot" in err, (block.where, err)
        return
    assert code == 0, (block.where, text, err[-2000:])
    assert "nan" not in out.split(), (block.where, text, out)   # a metric window that is empty


@contextlib.contextmanager
def _fresh_dir():
    """Work in a new empty directory for the duration (then back where we were)."""
    import tempfile
    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="ismc-docs-") as tmp:
        os.chdir(tmp)
        try:
            yield Path(tmp)
        finally:
            os.chdir(here)


def _without_execute(source: str) -> str:
    """The block with `execute(plan, ...)` replaced by its plan and the statements that read
    what execute returned left out (see VALIDATE_PY)."""
    tree = ast.parse(source)
    names, body = set(), []
    for stmt in tree.body:
        if any(isinstance(n, ast.Name) and n.id in names for n in ast.walk(stmt)):
            continue
        for node in ast.walk(stmt):
            for field, value in ast.iter_fields(node):
                if isinstance(value, ast.Call) and getattr(value.func, "id", None) == "execute":
                    setattr(node, field, value.args[0])
        if isinstance(stmt, ast.Assign) and "execute(" in ast.get_source_segment(source, stmt):
            names |= {t.id for t in stmt.targets if isinstance(t, ast.Name)}
        body.append(stmt)
    return ast.unparse(ast.Module(body=body, type_ignores=[]))


def _run_python(block: Block, namespace: dict) -> None:
    code = block.text
    if (block.rel, block.first) in NOT_RUN_PY:
        compile(code, block.where, "exec")   # at least it is Python
        needs = {"docs/campaigns.md": ("pandas", "polars")}.get(block.rel, ())
        if not needs or not all(_importable(m) for m in needs):
            return
    elif (block.rel, block.first) in VALIDATE_PY:
        with _fresh_dir():
            exec(compile(code if RUN_ALL else _without_execute(code), block.where, "exec"), namespace)  # noqa: S102
        return
    elif SERIAL_PORT in code:   # no robot here: the block runs up to opening the port
        from ismc.hardware.protocol import KoalaProtocolError
        with pytest.raises(KoalaProtocolError, match=SERIAL_PORT) as info:
            exec(compile(code, block.where, "exec"), namespace)   # noqa: S102
        assert info.value.kind == "link"
        return
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, block.where, "exec"), namespace)   # noqa: S102 - the docs' own code
    assert "nan" not in out.getvalue().split(), (block.where, out.getvalue())


def _importable(name: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(name) is not None


DOC_FILES = sorted({b.rel for b in ALL if b.lang in ("python", "sh", "console", "toml")})


@pytest.mark.parametrize("rel", DOC_FILES)
def test_the_blocks_of_each_file_run_as_written(rel, tmp_path, monkeypatch):
    """Each file's python and command blocks, in the order they appear, in one temporary directory."""
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__docs__"}
    if rel in SETUP:
        exec(compile(SETUP[rel], f"SETUP[{rel}]", "exec"), {})   # noqa: S102
    for b in (b for b in ALL if b.rel == rel):
        if b.lang == "python":
            _run_python(b, namespace)
        elif b.lang in ("sh", "console"):
            for argv in commands(b):
                _run_or_validate(b, argv)
        elif b.lang == "toml" and b.text.startswith('kind = "emulate"'):
            # `ismc run` of an emulate file serves the emulator until a signal: here it is loaded
            # through every check `ismc run` makes before serving; it is served, stopped and its
            # output read in test_hardware_world (ismc run as a process)
            from ismc.experiments.experiment import load_experiment
            (tmp_path / "experiment.toml").write_text(b.text)
            assert load_experiment(tmp_path / "experiment.toml").kind == "emulate", b.where
        elif b.lang == "toml" and b.text.startswith("kind ="):
            (tmp_path / "experiment.toml").write_text(b.text)
            code, out, err = run_ismc(["run", "experiment.toml"])
            assert code == 0, (b.where, err)
            assert "nan" not in out.split(), (b.where, out)


def test_the_checked_commands_are_refused_when_wrong(tmp_path, monkeypatch):
    """--check refuses what the command refuses (so `_check` is not a test that cannot fail)."""
    monkeypatch.chdir(tmp_path)
    for argv, word in [(["batch", "--runs", "0", "--controller", "ismc", "--out", "out/x"], "--runs"),
                       (["tune", "--controller", "ismc", "--gain", "law.nosuch=1:2", "--out", "out/t"], "law"),
                       (["reproduce", "--t-end", "10", "--transient", "20"], "transient"),
                       (["simulate", "--t-end", "10", "--transient", "20"], "transient"),
                       (["drive", "--port", "/tmp/none", "--controller", "pid", "--speed-lead", "nosuch.toml"],
                        "speed-lead")]:
        code, out, err = run_ismc([*argv, "--check"])
        assert code == 2 and word in err and err.count("\n") == 1 and out == "", (argv, out, err)
    assert not list(tmp_path.iterdir())


def test_the_entry_point_snippet_is_the_example_package_s():
    snippet = next(b for b in ALL if b.lang == "toml" and b.first.startswith("[project.entry-points"))
    pyproject = (ROOT / "examples" / "ismc_sampled_pd" / "pyproject.toml").read_text(encoding="utf-8")
    assert snippet.text.strip() in pyproject


def test_make_demo_is_ismc_reproduce_and_prints_the_readme_table(tmp_path, monkeypatch):
    """`make demo` runs `ismc reproduce` (the Makefile's recipe); its printed table shows the
    README's numbers (PID 7.19, ISMC 0.59, ISMC-sign 2.91 cm after the transient)."""
    recipe = (ROOT / "Makefile").read_text(encoding="utf-8").split("\ndemo:", 1)[1].split("\n\n", 1)[0]
    assert recipe.strip().splitlines()[-1].strip() == "$(BIN)/ismc reproduce"
    row = re.search(r"^\| max error \| ([\d.]+) cm \| ([\d.]+) cm \| ([\d.]+) cm \|",
                    (ROOT / "README.md").read_text(encoding="utf-8"), re.M)
    assert row, "the README's table of ismc reproduce"
    monkeypatch.chdir(tmp_path)
    code, out, err = run_ismc(["reproduce"])
    assert code == 0, err
    printed = re.search(r"^max \|e\| t>=40s \[cm\]\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)", out, re.M)
    assert printed, out
    assert printed.groups() == row.groups(), (printed.groups(), row.groups())


#: why the outside law's two commands are validated, not run, by default
OUTSIDE_LAW_COST = ("the law's kernels are generated from the installed package's path, a new temporary "
                    "directory each time: both compile on every run, about 35 s of CPU; tests/test_outside_law.py "
                    "runs the same law's simulate and batch (registered in-process)")


def test_the_outside_law_commands_run_as_written(tmp_path):
    """README: `pip install examples/ismc_sampled_pd`, then its two commands. The package is
    installed into a target directory (not into the environment the suite runs in); the commands
    are checked (or, with ISMC_DOCS_RUN_ALL=1, run) as written in a fresh interpreter that has it
    on its path, where its entry point registers the law."""
    import shutil
    block = next(b for b in ALL if b.lang == "sh" and b.first == "pip install examples/ismc_sampled_pd")
    argvs = commands(block)
    assert argvs[0] == ["pip", "install", "examples/ismc_sampled_pd"]
    source = tmp_path / "src"   # a copy: setuptools writes build/ and *.egg-info into the tree it builds
    shutil.copytree(ROOT / argvs[0][2], source, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info"))
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                          "--target", str(tmp_path / "site"), str(source)], capture_output=True, text=True, timeout=300)
    assert pip.returncode == 0, pip.stderr[-2000:]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), os.environ.get("PYTHONPATH", "")])}
    work = tmp_path / "work"
    work.mkdir()
    for argv in argvs[1:]:
        assert argv[0] == "ismc"
        if RUN_ALL:
            proc = subprocess.run([sys.executable, "-m", "ismc", *argv[1:]], capture_output=True, text=True,
                                  env=env, cwd=work, timeout=600)
            assert proc.returncode == 0, (argv, proc.stderr[-2000:])
            assert "nan" not in proc.stdout.split(), proc.stdout
            continue
        # by default checked (OUTSIDE_LAW_COST): the real parser, which lists sampled-pd only
        # if the entry point is found, and the command's checks before any work (--check)
        check = [sys.executable, "-m", "ismc", *argv[1:], "--check"]
        proc = subprocess.run(check, capture_output=True, text=True, env=env, cwd=work, timeout=300)
        assert proc.returncode == 0 and "--check: every check passed" in proc.stdout, (argv, proc.stderr[-2000:])
    # without the package the same check refuses the law: the entry point is what registers it
    proc = subprocess.run(check, capture_output=True, text=True, cwd=work, timeout=300)
    assert proc.returncode == 2 and "invalid choice: 'sampled-pd'" in proc.stderr, proc.stderr[-2000:]


@pytest.mark.realtime
def test_the_emulator_rehearsal_runs_as_written(tmp_path):
    """docs/hardware.md: an emulated pre-2.5 Koala in the background, a 20-s drive on it, the
    emulator stopped, then the same on an emulated Koala 2.5: the block itself, run by bash with
    the environment's `ismc` on the PATH."""
    block = next(b for b in ALL if b.rel == "docs/hardware.md" and b.first.startswith("ismc koala-emulator"))
    links = [Path(shlex.split(line, comments=True)[3]) for line in block.text.splitlines()
             if line.startswith("ismc koala-emulator")]
    assert len(links) == 2, links
    for link in links:
        if link.exists() or link.is_symlink():
            pytest.fail(f"{link} exists: another emulator is running (the block's own path)")
    env = {**os.environ, "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]])}
    # a session of its own, so that whatever the block leaves behind (the emulator, if the drive
    # failed before `kill %1`) is ended with it; output to files, which an orphan cannot hold open
    with open(tmp_path / "stdout", "w+") as out, open(tmp_path / "stderr", "w+") as err:
        proc = subprocess.Popen(["bash", "-e", "-c", block.text], stdout=out, stderr=err, text=True,
                                cwd=tmp_path, env=env, start_new_session=True)
        try:
            proc.wait(timeout=180)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, 15)
            proc.wait()
        out.seek(0), err.seek(0)
        stdout, stderr = out.read(), err.read()
    assert proc.returncode == 0, stdout[-1000:] + stderr[-2000:]
    assert stdout.count("400/400 samples") == 2, stdout
    for out in ("rehearsal", "rehearsal25"):
        assert f"wrote out/{out}" in stdout and (tmp_path / "out" / out / "config.json").exists(), stdout
