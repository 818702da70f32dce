"""What each test runs, for the mutation run's test selection (`mutation/covmap.py`).

Loaded as a pytest plugin (`-p recorder`, with mutation/ on the path) in the one unmutated run
that builds the map, and in every Python child process of it (`mutation/site/sitecustomize.py`,
for the tests that run the CLI or a worker in a subprocess). It records, per test (its node id):

- the Python lines of src/ismc it executes: coverage.py with the test's node id as the dynamic
  context (`Coverage.switch_context`; a child process takes the id from $ISMC_MAP_TEST);
- the numba functions it calls from Python: `numba.core.dispatcher.Dispatcher.__call__` is
  wrapped, so each call from the interpreter names the dispatcher's module and file (a call
  from compiled code does not pass through Python and is not recorded: what compiled code
  calls is compiled *into* its caller, and `covmap` counts it through the caller's file and the
  files that file imports). coverage.py cannot see inside compiled code, so this is how a line
  of an @njit function or of a kernel template is mapped to the tests that run it;
- its duration (setup + call + teardown) and whether it passed.
A fixture of module or session scope is set up once, for the first test that asks for it: the
numba functions its setup calls are given to every test that uses it. (Python lines are not:
coverage.py files them under the first test's context only, a limit of the map.)

Everything goes to $ISMC_MAP_OUT: coverage data files `.coverage.*` and `used.*.json`.
"""
from __future__ import annotations

import atexit
import json
import os
import sys
import time
import uuid
from pathlib import Path

import pytest

_SRC = str(Path(__file__).resolve().parent.parent / "src" / "ismc")
_USED: dict[str, set] = {}          # test id -> {(module, file)}
_CONTEXT = [os.environ.get("ISMC_MAP_TEST", "")]
# A fixture of module or session scope runs once, in the setup of the first test that asks for
# it: what it calls is recorded under that fixture too and given to every test that uses it (a
# test of a shared simulated run calls no kernel itself, yet its result is the kernel's)
_FIXTURES: list = []                # the shared fixtures being set up now
_SHARED: dict = {}                  # fixture id -> {(module, file)}
_COV = []


def _patch_dispatcher(module) -> None:
    """Wrap Dispatcher.__call__ (the interpreter's entry into compiled code) to record the callee."""
    from numba._dispatcher import Dispatcher as _CDispatcher

    base_call = _CDispatcher.__call__     # the C type's tp_call

    def __call__(self, *args, **kws):
        ctx = _CONTEXT[0]
        if ctx:
            f = self.py_func
            callee = (f.__module__, f.__code__.co_filename)
            _USED.setdefault(ctx, set()).add(callee)
            for fx in _FIXTURES:
                _SHARED.setdefault(fx, set()).add(callee)
        return base_call(self, *args, **kws)

    module.Dispatcher.__call__ = __call__


class _DispatcherHook:
    """A meta-path finder that patches numba's dispatcher module as soon as it is imported (a
    child process that never imports numba pays nothing)."""

    def find_spec(self, name, path=None, target=None):
        if name != "numba.core.dispatcher":
            return None
        sys.meta_path.remove(self)
        import importlib.util
        spec = importlib.util.find_spec(name)
        exec_module = spec.loader.exec_module

        def patched(module):
            exec_module(module)
            _patch_dispatcher(module)

        spec.loader.exec_module = patched
        return spec


def _start(out: Path) -> None:
    import coverage

    cov = coverage.Coverage(data_file=str(out / ".coverage"), data_suffix=True, source=[_SRC],
                            context=_CONTEXT[0] or None, config_file=False)
    cov.start()
    _COV.append(cov)
    if "numba.core.dispatcher" in sys.modules:
        _patch_dispatcher(sys.modules["numba.core.dispatcher"])
    else:
        sys.meta_path.insert(0, _DispatcherHook())
    atexit.register(_save, out)


def _save(out: Path) -> None:
    for cov in _COV:
        cov.stop()
        cov.save()
    _COV.clear()
    if _USED:
        (out / f"used.{os.getpid()}.{uuid.uuid4().hex[:8]}.json").write_text(
            json.dumps({k: sorted(v) for k, v in _USED.items()}))


def start_child() -> None:
    """In a child process of a mapped test (sitecustomize): record under the parent's test id."""
    out = os.environ.get("ISMC_MAP_OUT")
    if out and _CONTEXT[0]:
        _start(Path(out))


# ------------------------------------------------------------------------------ pytest plugin
_TIMES: dict[str, float] = {}
_OUTCOME: dict[str, str] = {}


def pytest_configure(config):
    out = os.environ.get("ISMC_MAP_OUT")
    if out and not _COV:
        Path(out).mkdir(parents=True, exist_ok=True)
        _start(Path(out))


def pytest_runtest_setup(item):
    _CONTEXT[0] = item.nodeid
    os.environ["ISMC_MAP_TEST"] = item.nodeid   # for the test's child processes
    if _COV:
        _COV[0].switch_context(item.nodeid)


def _fixture_id(fixturedef) -> str:
    return f"{fixturedef.baseid}::{fixturedef.argname}"


@pytest.hookimpl(hookwrapper=True)
def pytest_fixture_setup(fixturedef, request):
    if fixturedef.scope == "function":
        yield
        return
    fx = _fixture_id(fixturedef)
    _FIXTURES.append(fx)
    try:
        yield
    finally:
        _FIXTURES.remove(fx)


def pytest_runtest_teardown(item):
    for defs in item._fixtureinfo.name2fixturedefs.values():
        for fd in defs:
            calls = _SHARED.get(_fixture_id(fd)) if fd.scope != "function" else None
            if calls:
                _USED.setdefault(item.nodeid, set()).update(calls)


def pytest_runtest_logreport(report):
    _TIMES[report.nodeid] = _TIMES.get(report.nodeid, 0.0) + report.duration
    if report.failed or (report.when == "call" and report.skipped) or (report.when == "setup" and report.skipped):
        _OUTCOME[report.nodeid] = "failed" if report.failed else "skipped"
    elif report.when == "call":
        _OUTCOME.setdefault(report.nodeid, "passed")
    if report.when == "teardown":
        _CONTEXT[0] = ""
        if _COV:
            _COV[0].switch_context("")


def pytest_sessionfinish(session):
    out = os.environ.get("ISMC_MAP_OUT")
    if out and _TIMES:
        (Path(out) / f"tests.{os.getpid()}.{uuid.uuid4().hex[:8]}.json").write_text(
            json.dumps({k: [_TIMES[k], _OUTCOME.get(k, "failed")] for k in _TIMES}))
