"""The test command cosmic-ray runs for one mutant (`make mutation`, docs/testing.md).

Every mutant gets a fresh, empty numba cache (NUMBA_CACHE_DIR) and a fresh directory for the
generated kernels (ISMC_KERNEL_DIR). Both are needed: numba's on-disk cache of a function is
keyed on the source file of that function alone, so a function that inlines a mutated function
of another file (every kernel does) would otherwise be loaded from a cache compiled before the
mutation, and the mutant would never run. The generated kernels are named by a hash of every
source they compile in, so they would be regenerated anyway; a fresh directory keeps the runs
apart and lets the directory be removed afterwards.

One thread (NUMBA_NUM_THREADS=1), one pytest process, no xdist, `-x`: the first failing test
kills the mutant. Exit status 0 means the mutant survived.

Environment: ISMC_MUTATION_TMP, the parent of the per-mutant directories (default: the system
temporary directory; `mutation/run.py` points it into its session directory and removes what a
timed-out run, killed with its process group, could not remove itself).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The focused test set, fastest and most discriminating first (with -x the first failure ends
#: the run). Chosen by measuring which files kill mutants of the target modules and what each
#: costs with cold numba caches (docs/testing.md).
TESTS = (
    "tests/test_references.py",      # cold: 1.6 s
    "tests/test_model.py",           # 1.7 s
    "tests/test_linearization.py",   # 3.4 s
    "tests/test_mutation_gaps.py",   # 17 s (three kernels)
    "tests/test_integrator.py",      # 8 s
    "tests/test_layers.py",          # 43 s
    "tests/test_speed_path.py",      # 24 s
    "tests/test_controllers.py",     # 54 s
)


def main(argv: list[str]) -> int:
    tests = argv or list(TESTS)
    parent = os.environ.get("ISMC_MUTATION_TMP") or None
    if parent:
        Path(parent).mkdir(parents=True, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="ismc-mutant-", dir=parent)
    env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(tmp, "numba"),
               ISMC_KERNEL_DIR=os.path.join(tmp, "kernels"), NUMBA_NUM_THREADS="1",
               PYTHONDONTWRITEBYTECODE="1")
    try:
        rc = subprocess.call([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                              "--no-header", *tests], cwd=ROOT, env=env)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
