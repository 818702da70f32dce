"""A trial of signals at random moments of cold-cache commands (docs/testing.md, "A signal at any
moment"): `python tests/signal_trial.py --runs 50 --seed 7`.

Each run starts `ismc simulate` with empty numba and kernel caches (so most of its first seconds
are a compile), sends SIGINT or SIGTERM at a uniformly drawn moment after `main` has started
(the child blocks the signals until `main` unblocks them, as in test_signals.py: before that
moment Python's own start-up has them), and counts the run good if it exited 130 / 143 (or 0: the
command had ended) with no traceback and no "Exception ignored" on stderr. One run at a time, about 6 s each. Not part of the suite: it is a trial of timing, and
the tests in test_signals.py put the signal in each of the places it found, deterministically.
"""
from __future__ import annotations

import argparse
import collections
import random
import signal
import subprocess
import sys
import tempfile
from pathlib import Path


def trial(runs: int, seed: int, max_delay: float) -> int:
    from ismc.simulation.kernel.specialize import cold_cache_env
    from test_signals import CHILD

    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:  # started in the background: see conftest.py
        signal.signal(signal.SIGINT, signal.default_int_handler)
    rng = random.Random(seed)
    outcomes: collections.Counter = collections.Counter()
    bad = 0
    for i in range(runs):
        with tempfile.TemporaryDirectory() as d:
            # run with -m, as `python -m ismc`: the way out where CPython checks its interrupt flag
            Path(d, "child.py").write_text(CHILD)
            proc = subprocess.Popen([sys.executable, "-m", "child", "simulate", "--t-end", "2", "--out", f"{d}/r"],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env=cold_cache_env(d), cwd=d)
            assert proc.stdout.readline().strip() == "ready"
            delay = rng.uniform(0.2, max_delay)
            sig = rng.choice([signal.SIGINT, signal.SIGTERM])
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(sig)
            _, err = proc.communicate(timeout=300)
        good = proc.returncode in (0, 130, 143) and "Traceback" not in err and "Exception ignored" not in err
        outcomes[(signal.Signals(sig).name, proc.returncode, good)] += 1
        if not good:
            bad += 1
            print(f"run {i}: {signal.Signals(sig).name} after {delay:.2f} s, exit {proc.returncode}\n{err[-8000:]}",
                  flush=True)
    print("signal   exit  good  runs")
    for (name, code, good), n in sorted(outcomes.items()):
        print(f"{name:8} {code:4}  {'yes' if good else 'NO':4}  {n:4}")
    print(f"{runs} runs, {bad} bad")
    return 1 if bad else 0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--max-delay", type=float, default=9.0, help="latest moment of the signal [s]")
    a = ap.parse_args()
    sys.exit(trial(a.runs, a.seed, a.max_delay))
