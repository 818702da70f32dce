"""Ctrl-C and SIGTERM at any moment of simulate, run, compare and reproduce: one line, exit code
130 / 143, never a traceback, and a result directory either complete or marked incomplete
(never a metrics.json without its report). Real processes, real signals."""
from __future__ import annotations

import signal
import subprocess
import sys

import pytest

# the child blocks the signals, says it is ready and calls `main`, which unblocks them first:
# the signal lands at the first moment of the command (its imports, compilation and runs all
# still ahead), never in the interpreter's own start-up
CHILD = ("import signal, sys\nfrom ismc.cli import main\n"
         "signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})\n"
         "print('ready', flush=True)\nsys.exit(main(sys.argv[1:]))\n")


def start(*argv, cwd=None):
    proc = subprocess.Popen([sys.executable, "-c", CHILD, *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def ends_in_one_line(proc, sig, code):
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == code, (proc.returncode, stderr)
    assert "Traceback" not in stderr, stderr
    last = stderr.strip().splitlines()[-1]
    assert f"stopped by {signal.Signals(sig).name}" in last, stderr
    return stderr


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("command", ["simulate", "compare", "run"])
def test_a_signal_in_the_first_moments_is_one_line(tmp_path, command, sig, code):
    if command == "simulate":
        argv = ["simulate", "--t-end", "80", "--out", str(tmp_path / "r")]
    elif command == "compare":
        argv = ["compare", "--runs", "2", "--t-end", "2", "--out", str(tmp_path / "c")]
    else:
        f = tmp_path / "e.toml"
        f.write_text('kind = "simulate"\nout = "r"\n[start]\nscenario = "koala-lab"\n')
        argv = ["run", str(f)]
    proc = start(*argv, cwd=tmp_path)
    proc.send_signal(sig)
    ends_in_one_line(proc, sig, code)
    r = tmp_path / "r"
    if r.exists():  # a stored run is whole or absent: config.json is written last
        assert (r / "config.json").exists() == (r / "arrays.npz").exists() or not (r / "config.json").exists()


def test_an_ignored_sigint_stays_ignored(tmp_path):
    """A command started with SIGINT ignored (a background job without job control, nohup) keeps
    ignoring it, as Python does: the signal that would end it with 130 changes nothing, neither
    at its start nor during a campaign's runs (which install handlers of their own), and SIGTERM
    still ends it."""
    ignoring = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n" + CHILD

    def started(*argv):
        proc = subprocess.Popen([sys.executable, "-c", ignoring, *argv], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        return proc

    proc = started("simulate", "--t-end", "2", "--out", str(tmp_path / "r"))
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0 and "stopped" not in stderr, (proc.returncode, stderr)
    assert (tmp_path / "r" / "config.json").is_file()

    proc = started("batch", "--runs", "5000", "--controller", "pid", "--vary", "mass=3:4", "--t-end", "10",
                   "--out", str(tmp_path / "b"))
    while "runs to compute" not in (line := proc.stderr.readline()):  # the campaign's runs have begun
        assert line, proc.wait()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0 and "stopped" not in stderr, (proc.returncode, stderr)
    assert "stopped early: 0 of 5000 runs" in stdout, stdout

    proc = started("simulate", "--t-end", "2", "--out", str(tmp_path / "t"))
    proc.send_signal(signal.SIGTERM)
    ends_in_one_line(proc, signal.SIGTERM, 143)


def test_sigterm_during_reproduce_leaves_no_metrics_without_its_report(tmp_path):
    out = tmp_path / "rep"
    proc = start("reproduce", "--scenario", "ideal", "--out", str(out))
    line = proc.stderr.readline()  # the first progress line: the runs have started
    assert line.startswith("[1/"), line
    proc.send_signal(signal.SIGTERM)
    ends_in_one_line(proc, signal.SIGTERM, 143)
    assert (out / "INCOMPLETE").is_file()  # stopped before the end: said so in the directory
    assert not (out / "metrics.json").exists() or (out / "report.html").exists()


def test_ctrl_c_during_compare_is_one_line_and_leaves_no_json_without_its_page(tmp_path):
    out = tmp_path / "cmp"
    proc = start("compare", "--runs", "2", "--t-end", "2", "--out", str(out))
    line = proc.stderr.readline()  # its first progress line: the runs (and their compilation) follow
    assert line.startswith("ismc compare: "), line
    proc.send_signal(signal.SIGINT)
    ends_in_one_line(proc, signal.SIGINT, 130)
    assert not (out / "compare.json").exists() or (out / "compare.html").exists()



# The child runs `main` with its handlers in place and the signal raised from a place that cannot
# pass an exception on: inside llvmlite's ctypes callback (numba's object-cache hook, called by
# every compile), inside a weakref callback (the import system's module locks use them), or inside
# a finalizer (llvmlite's ObjectRef.__del__). Signals at random moments landed in all three: the
# handler raised there, Python printed "Exception ignored ..." and the command went on to exit 0,
# as if no signal had come. Or inside llvmlite's ExecutionEngine.add_module, between the C call
# that gives the engine a module and the line that marks it owned: the module was freed twice and
# the interpreter died of SIGSEGV at exit, after the stop line. And code run by `exec` of a string (numba's compile runs some): a
# KeyboardInterrupt leaving it sets CPython's flag of an unhandled interrupt, which made the
# interpreter kill itself by SIGINT after `main` returned 130.
UNRAISABLE = """\
import atexit, signal, sys, weakref
import numba
from numba.core import codegen
from ismc import cli

sig = getattr(signal, sys.argv[1])
hook = codegen.JITCodeLibrary._object_compiled_hook.__func__

def signalling_hook(cls, ll_module, buf):
    signal.raise_signal(sig)  # its handler runs here, inside the ctypes callback
    return hook(cls, ll_module, buf)

class Thing:
    pass

class SignallingAddModule:  # llvmlite's C function that hands a module to the engine, then a signal
    def __init__(self, cfn):
        self.cfn = cfn
    def __call__(self, engine, module):
        self.cfn(engine, module)
        if not atexit_registered:
            atexit_registered.append(True)
            atexit.register(lambda: print("the engine's module is marked owned:", module._owned))
            signal.raise_signal(sig)  # its handler runs here, before add_module marks the module owned

atexit_registered = []

class Finalized:
    def __del__(self):
        signal.raise_signal(sig)  # its handler runs here, inside the finalizer

def signal_in(where):
    if where == "ctypes":
        codegen.JITCodeLibrary._object_compiled_hook = classmethod(signalling_hook)
        numba.njit(lambda x: x + 1)(1)
    elif where == "add_module":
        from llvmlite.binding import ffi
        ffi.lib._fntab["LLVMPY_AddModule"] = SignallingAddModule(ffi.lib.LLVMPY_AddModule)
        numba.njit(lambda x: x + 1)(1)
    elif where == "exec":  # code run by exec of a string, as numba's compile does
        exec("signal.raise_signal(sig)")
    elif where == "__del__":  # as llvmlite's ObjectRef.__del__, which a compile runs
        thing = Finalized()
        del thing
    else:
        thing = Thing()
        ref = weakref.ref(thing, lambda _: signal.raise_signal(sig))
        del thing  # the callback runs here
    print("went on", flush=True)
    return 0

cli._dispatch = lambda argv: signal_in(sys.argv[2])
sys.exit(cli.main(["simulate"]))
"""


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
@pytest.mark.parametrize("where", ["ctypes", "add_module", "weakref", "__del__", "exec"])
def test_a_signal_inside_a_callback_ends_the_command_once_out_of_it(tmp_path, where, sig, code):
    # run with -m, as `python -m ismc`: only there does CPython check its flag after the exit code
    (tmp_path / "child.py").write_text(UNRAISABLE)
    proc = subprocess.run([sys.executable, "-m", "child", signal.Signals(sig).name, where],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    # stopped before the next statement; llvmlite's add_module went to its end
    assert proc.stdout == ("the engine's module is marked owned: True\n" if where == "add_module" else ""), proc.stdout
    assert proc.stderr.count("\n") == 1 and "Exception ignored" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith(f"ismc simulate: stopped by {signal.Signals(sig).name};"), proc.stderr
