"""The suite's shared set-up: the standard kernels compiled once, ahead, on all cores.

Most tests need a compiled kernel (one per law and plant kind, 5-10 s each to compile, see
`ismc.simulation.ahead`). Compiled lazily, each would be compiled by whichever test needs it
first, on one core, and with pytest-xdist possibly by both workers at once. So the session
starts by compiling the standard set that numba's disk cache lacks, in parallel worker
processes (a warm cache costs a second: the kernels are found on disk), and every test then
loads them. Under xdist only the controlling process does this, before the workers start.
`ISMC_TEST_PRECOMPILE=0` skips it (the tests then compile what they need as they go).
"""
from __future__ import annotations

import os
import signal
import sys

import pytest


def pytest_configure(config):
    # A suite started as a background job (`make test &` without job control, nohup) has SIGINT
    # ignored, and its child processes inherit that, as `ismc` respects it. The tests that send
    # SIGINT to a command stand for one started from a terminal: give the children that.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    if os.environ.get("PYTEST_XDIST_WORKER") or os.environ.get("ISMC_TEST_PRECOMPILE", "1") == "0":
        return
    if getattr(session.config.option, "collectonly", False):
        return
    from ismc.simulation import ahead

    def say(line):
        print(f"ismc precompile: {line}", file=sys.stderr, flush=True)

    configs = ahead.standard_configs()
    ahead.precompile(configs, singles=configs, progress=say)
