"""Property-based tests (hypothesis) of what tests/test_fuzz.py does not reach: experiment files
of random structure and values, and signals at random moments of a command.

- An experiment file, whatever its tables, keys and values, either runs (exit 0) or is refused
  with exit code 2 and one line on stderr, never a traceback.
- SIGINT or SIGTERM at any moment of `ismc simulate` or `ismc batch` ends the command with one
  line and exit code 130 / 143 (or it had finished: exit 0), never a traceback; what it wrote is
  whole (a stored run has its config.json; a campaign reads back, its parts verified).
"""
from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ismc.cli import main
from test_campaign_store import same_tables  # noqa: E402

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# ------------------------------------------------------------------ experiment files

#: Keys a file's [config] may hold (dotted paths of SimulationConfig.to_dict()), and some it may not.
CONFIG_KEYS = ["ts", "seed", "max_error", "max_speed", "plant.robot.mass", "plant.robot.inertia",
               "plant.friction.coulomb_right", "plant.actuator.lag", "plant.actuator.torque_limit",
               "plant.sensors.encoder_ppr", "plant.link.delay_samples", "plant.link.command_latency",
               "controller.lookahead", "controller.law.gain", "controller.law.kp", "controller.law.pid.kp",
               "controller.law.name", "reference.period", "plant.nothere", "nothere", "controller.law.c1"]
scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-10**12, max_value=10**12),
    st.booleans(), st.text(alphabet="abcdefgh-_ .", max_size=8),
    st.sampled_from([0.0, -1.0, 1e308, 5e-324, 0.05, 3.6, "ismc", "pid", "koala-lab", "sat"]))
toml_values = st.one_of(scalars, st.lists(scalars, max_size=3))


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(_toml(x) for x in v) + "]"


@st.composite
def experiment_files(draw) -> str:
    kind = draw(st.sampled_from(["simulate", "campaign", "simulate", "campaign", "nonsense", ""]))
    lines = [f"kind = {_toml(kind)}", 'out = "o"']
    if draw(st.booleans()):
        lines += ["[start]", f"scenario = {_toml(draw(st.sampled_from(['koala-lab', 'ideal', 'koala-speed', 'mars'])))}",
                  f"controller = {_toml(draw(st.sampled_from(['ismc', 'pid', 'kanayama', 'nope'])))}"]
    keys = draw(st.lists(st.sampled_from(CONFIG_KEYS), unique=True, max_size=4))
    # a short horizon, so that a file that is valid runs in milliseconds
    lines += ["[config]", "t_end = 1.0", "transient_s = 0.5"]
    tables: dict[str, list[str]] = {}
    for key in keys:
        table, _, leaf = key.rpartition(".")
        tables.setdefault(table, []).append(f"{leaf} = {_toml(draw(toml_values))}")
    lines += tables.pop("", [])
    for table, body in tables.items():
        lines += [f"[config.{table}]", *body]
    if kind == "campaign" or draw(st.booleans()):
        lines += ["[campaign]", f"runs = {_toml(draw(st.sampled_from([2, 0, -1, 2.5, 'x', 3])))}",
                  f"seed = {_toml(draw(st.sampled_from([1, -1, 'a', 7])))}", "[campaign.vary]",
                  f"{draw(st.sampled_from(['mass', 'coulomb', 'law.gain', 'law.pid.kp', 'nothere']))} = "
                  f"{_toml(draw(st.lists(scalars, min_size=0, max_size=3)))}"]
    return "\n".join(lines) + "\n"


@SETTINGS
@given(text=experiment_files())
def test_a_fuzzed_experiment_file_runs_or_is_refused_in_one_line(tmp_path_factory, capsys, text):
    d = tmp_path_factory.mktemp("exp")
    f = d / "e.toml"
    f.write_text(text)
    try:
        code = main(["run", str(f), "--out", str(d / "o")])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    assert code in (0, 2), (code, text, err)
    assert "Traceback" not in err, (text, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ismc run: error: "), (text, err)


# ------------------------------------------------------------------ signals at random moments

# the child blocks the signals, says it is ready and calls `main`, which unblocks them first: the
# random delay then lands the signal at a random moment of the command (its imports, compile, runs
# and writes), never in the interpreter's own start-up, which is not ismc's to handle
CHILD = ("import signal, sys\nfrom ismc.cli import main\n"
         "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})\n"
         "print('ready', flush=True)\nsys.exit(main(sys.argv[1:]))\n")


def _start(argv):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(delay=st.floats(min_value=0.0, max_value=2.5), sig=st.sampled_from([signal.SIGINT, signal.SIGTERM]),
       command=st.sampled_from(["simulate", "batch"]))
def test_a_signal_at_a_random_moment_ends_in_one_line_and_leaves_whole_outputs(tmp_path_factory, delay, sig,
                                                                               command):
    d = tmp_path_factory.mktemp("sig")
    out = d / "o"
    if command == "simulate":
        argv = ["simulate", "--controller", "ismc", "--out", str(out)]
    else:
        argv = ["batch", "--runs", "400", "--controller", "pid", "--vary", "mass=3:4", "--t-end", "20",
                "--seed", "3", "--chunk-size", "20", "--no-progress", "--out", str(out)]
    proc = _start(argv)
    time.sleep(delay)
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=300)
    code = {signal.SIGINT: 130, signal.SIGTERM: 143}[sig]
    # -sig: the signal came after `main` had returned, in the interpreter's own shutdown (CPython
    # restores the default handlers there); the command had finished, so its output is complete
    assert proc.returncode in (0, code, -sig), (proc.returncode, stderr)
    assert "Traceback" not in stderr, stderr
    if proc.returncode == -sig:
        if command == "simulate":
            assert (out / "config.json").exists(), stderr
        else:
            from ismc.io.dataset import read
            assert read(out).num_rows == 400, stderr
    if proc.returncode == code:
        assert f"stopped by {signal.Signals(sig).name}" in stderr.strip().splitlines()[-1], stderr
    if command == "simulate" and out.exists():  # a stored run is whole or absent
        assert (out / "config.json").exists() == (out / "arrays.npz").exists(), list(out.iterdir())
    if command == "batch" and (out / "_campaign.json").exists():  # what was stored reads back, verified
        from ismc.io.dataset import list_parts, read
        # a campaign stopped before its first chunk was stored has its plan and no part (a rerun
        # starts from run 0): there is nothing to read back
        if list_parts(out):
            table = read(out)
            assert table.num_rows <= 400 and len(set(table.column("run").to_pylist())) == table.num_rows


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_campaign_stopped_at_a_random_moment_resumes_to_the_uninterrupted_table(tmp_path, sig):
    """The store's promise under a signal: stopped part-way, the same command completes the
    campaign, and its table equals an uninterrupted campaign's bit for bit."""
    from ismc.io.dataset import read

    argv = ["batch", "--runs", "600", "--controller", "pid", "--vary", "mass=3:4", "--seed", "5",
            "--chunk-size", "10", "--no-progress"]
    whole = tmp_path / "whole"
    assert main([*argv, "--out", str(whole)]) == 0
    cut = tmp_path / "cut"
    proc = _start([*argv, "--out", str(cut)])
    deadline = time.monotonic() + 120
    while not list(cut.glob("*.parquet")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)  # the first chunk is stored: the campaign is under way
    proc.send_signal(sig)
    proc.communicate(timeout=300)
    # (-sig: it had finished and was in the interpreter's shutdown: the rerun below then computes nothing)
    assert proc.returncode in (0, {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], -sig)
    assert main([*argv, "--out", str(cut)]) == 0
    a, b = read(whole).sort_by("run"), read(cut).sort_by("run")
    # bit for bit, NaN (a PID has no sliding variable) equal to NaN: Table.equals says NaN != NaN
    assert a.num_rows == 600 and same_tables(a, b)
