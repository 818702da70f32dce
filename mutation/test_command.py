"""The test command cosmic-ray runs for one mutant (`make mutation`, docs/testing.md).

    python mutation/test_command.py SPEC.json

SPEC (written by `mutation/run.py` for each mutant) names the mutated file, its dependents (the
ismc files whose import closure holds it), the warm cache directory and the tests to run, in
order (`mutation/covmap.select`). Exit status 0 means the mutant survived. A mutated file that
does not parse is reported incompetent (`mutation-check: incompetent`, status 1) before any test.

The caches. Each mutant starts from a copy (hard links) of the warm caches the unmutated map
run left behind, at the same fixed paths (numba keys its cache directories on the source
file's directory), minus what the mutant can make stale:

- numba's disk cache of a function is keyed on the *content* of that function's own file
  (numba >= 0.59 stamps it with a sha256 of the file), so the mutated file's own entries are
  stale and recompiled anyway; but a function compiled in another file that calls or inlines
  a function of the mutated file keeps its cached machine code, mutant unseen. So the entries
  of every dependent file are left out of the copy: that code is compiled afresh, with the
  mutant in it;
- a generated kernel's file name hashes every source it compiles in
  (`ismc.simulation.kernel.specialize`): a mutant of any of them gives the kernel a new name, a
  new file and a fresh compile; the kernels of other sources (another law's) stay warm, as
  their code does not contain the mutated file.

Both copies are hard links: numba and `specialize` write their files to a temporary name and
rename it over the old one, so a test never writes into the warm files. After the tests, the
command prints whether the mutant's compiled code was really rebuilt (a fresh cache entry of a
dependent file or a kernel that is not in the warm set): `run.py` reports a survivor whose
line is compiled and whose code was not rebuilt as not executed, never as a survivor.

One thread (NUMBA_NUM_THREADS=1), one pytest process, `-x`: the first failing test kills the
mutant; ISMC_TEST_PRECOMPILE=0: the session does not compile the standard set (the mutant's
tests compile what they need).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _cache_subpath(py_file: str) -> str:
    """numba's cache directory name for a source file's functions (NUMBA_CACHE_DIR layout)."""
    from numba.core.caching import _CacheLocator

    return _CacheLocator.get_suitable_cache_subpath(py_file)


def stale_entries(dependents) -> dict[str, set[str]]:
    """{numba cache subdirectory: {file stems}} whose cache entries a mutant makes stale."""
    out: dict[str, set[str]] = {}
    for f in dependents:
        out.setdefault(_cache_subpath(f), set()).add(Path(f).stem + ".")
    return out


def prepare(warm: Path, work: Path, dependents) -> int:
    """work := warm by hard links, without the numba entries of `dependents`. Returns how many
    entries were left out."""
    shutil.rmtree(work, ignore_errors=True)
    stale = stale_entries(dependents)
    dropped = [0]

    def ignore(directory, names):
        prefixes = stale.get(Path(directory).name)
        if not prefixes or Path(directory).parent.name != "numba":
            return []
        skip = [n for n in names if n.startswith(tuple(prefixes))]
        dropped[0] += len(skip)
        return skip

    if warm.exists():
        shutil.copytree(warm, work, copy_function=os.link, ignore=ignore)
    else:
        work.mkdir(parents=True)
    return dropped[0]


def rebuilt(warm: Path, work: Path, dependents) -> bool:
    """Did the run compile code that holds the mutant: a numba index of a dependent file, or a
    generated kernel, that the warm caches did not have?"""
    stale = stale_entries(dependents)
    for sub, prefixes in stale.items():
        d = work / "numba" / sub
        if d.exists() and any(n.startswith(tuple(prefixes)) and n.endswith(".nbi") for n in os.listdir(d)):
            return True
    wk, ck = work / "kernels", warm / "kernels"
    new = {n for n in os.listdir(wk)} - ({n for n in os.listdir(ck)} if ck.exists() else set()) if wk.exists() else set()
    return any(n.startswith("ismc_kernel_") and n.endswith(".py") for n in new)


def parses(module: Path) -> str:
    """'' if the (mutated) file is Python, else why not: cosmic-ray's operators work on parso's
    tokens and can write a file that does not parse (a keyword-only marker `*` made `+`)."""
    try:
        compile(Path(module).read_bytes(), str(module), "exec", dont_inherit=True)
    except SyntaxError as err:
        return f"{err.msg}, line {err.lineno}"
    return ""


def main(argv: list[str]) -> int:
    spec = json.loads(Path(argv[0]).read_text())
    why = parses(ROOT / spec["module"]) if spec.get("module") else ""
    if why:   # not a mutant of the program: reported incompetent, in neither count
        print(f"mutation-check: incompetent: the mutant does not parse ({why})", flush=True)
        return 1
    if not spec["tests"]:
        print("no test runs this line", flush=True)
        return 0
    warm, work = Path(spec["warm"]), Path(spec["work"])
    prepare(warm, work, spec["dependents"])
    args = Path(argv[0]).with_suffix(".args")
    args.write_text("\n".join(spec["tests"]) + "\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(work / "numba"), ISMC_KERNEL_DIR=str(work / "kernels"),
               NUMBA_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1", ISMC_TEST_PRECOMPILE="0",
               PYTHONPATH=str(ROOT / "src"))
    for k in ("ISMC_MAP_OUT", "ISMC_MAP_TEST"):
        env.pop(k, None)
    rc = subprocess.call([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-p", "no:randomly",
                          "--no-header", f"@{args}"], cwd=ROOT, env=env)
    print(f"mutation-check: compiled code rebuilt: {'yes' if rebuilt(warm, work, spec['dependents']) else 'no'}",
          flush=True)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
