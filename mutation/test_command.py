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
    "tests/test_traction.py",        # 8 s (the traction branches of the kernel templates)
)


#: Which of TESTS can see a mutant of each target (the rest cannot run its code, or only
#: through what the listed files already check): run.py passes these to the command per mutant,
#: so a killed mutant costs its first failing file and a survivor only its module's files.
#: Cheaper than the whole set for every mutant (163 s cold on the shared machine) and
#: conservative: a file left out can only miss a kill, so the score is a lower bound.
SELECTION = {
    "simulation/metrics.py": ("tests/test_mutation_gaps.py",),
    "references/trajectories.py": ("tests/test_references.py", "tests/test_mutation_gaps.py"),
    "control/linearization.py": ("tests/test_linearization.py", "tests/test_model.py",
                                 "tests/test_mutation_gaps.py", "tests/test_controllers.py"),
    "control/command.py": ("tests/test_mutation_gaps.py", "tests/test_layers.py", "tests/test_speed_path.py"),
    "control/laws/pid.py": ("tests/test_mutation_gaps.py", "tests/test_controllers.py"),
    "control/laws/ismc.py": ("tests/test_mutation_gaps.py", "tests/test_controllers.py"),
    "models/layers/": ("tests/test_mutation_gaps.py", "tests/test_layers.py", "tests/test_speed_path.py"),
    "simulation/kernel/integrator.py": ("tests/test_integrator.py", "tests/test_mutation_gaps.py",
                                        "tests/test_layers.py"),
    "simulation/kernel/": ("tests/test_mutation_gaps.py", "tests/test_integrator.py", "tests/test_layers.py",
                           "tests/test_speed_path.py", "tests/test_controllers.py", "tests/test_traction.py"),
}


def tests_for(module_path: str) -> tuple[str, ...]:
    """The test files for a mutant of module_path (a path under src/ismc/), in TESTS order."""
    rel = str(module_path).replace("\\", "/").split("src/ismc/", 1)[-1]
    for prefix, files in SELECTION.items():
        if rel == prefix or (prefix.endswith("/") and rel.startswith(prefix)):
            return tuple(t for t in TESTS if t in files)
    return TESTS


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
