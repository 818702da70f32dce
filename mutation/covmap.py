"""The map from source lines to the tests that run them, for the mutation run (docs/testing.md).

Built once per state of the sources (`build`), from one run of the whole unmutated suite
(`pytest -n 2 -m "not realtime"`) with `mutation/recorder.py` watching every test:

- a line of Python that runs in the interpreter is mapped to the tests that executed it
  (coverage.py, one dynamic context per test, child processes included);
- a line numba compiles (an @njit / @jitable / @overload function, or any line of a kernel
  template) is invisible to coverage. It is mapped to the tests that *call compiled code that
  contains it*: each test's calls from Python into numba dispatchers are recorded, and a
  dispatcher contains the code of its own file and of every ismc file that file imports,
  transitively (numba compiles a callee into its caller); a generated kernel contains exactly
  the files its name hashes (`ismc.simulation.kernel.specialize`: the templates and what they
  import, and the kernel's law with what it imports). This over-approximates (a function that
  imports a module need not call all of it) and never misses a call path through imports;
- a module-level line (a constant read by compiled code, an import) takes both.

The same run, with fixed NUMBA_CACHE_DIR and ISMC_KERNEL_DIR paths, leaves behind the warm
caches every mutant starts from (`mutation/test_command.py`). Failed or skipped tests of the
unmutated run are left out of every selection (they cannot kill a mutant honestly).
"""
from __future__ import annotations

import ast
import functools
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src"
PKG = SRC / "ismc"
HERE = Path(__file__).resolve().parent
if sys.path[:1] != [str(SRC)]:
    sys.path.insert(0, str(SRC))   # this checkout's ismc (the one being mutated), not an installed one

_COMPILING = re.compile(r"\b(njit|jit|jitable|register_jitable|overload|overload_method|generated_jit|vectorize)\b")


def sources_hash(bases=(PKG, ROOT / "mutation" / "recorder.py", ROOT / "mutation" / "site")) -> str:
    """Hash of every .py file under `bases` (default src/ismc and the recorder: the warm caches
    and the map are those of one state of the package, recorded by one state of the recorder;
    `tests_hash` says whether the tests changed since)."""
    h = hashlib.sha256()
    for base in bases:
        for f in (sorted(base.rglob("*.py")) if base.is_dir() else [base]):
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def tests_hash() -> str:
    return sources_hash((ROOT / "tests",))


def rel(path) -> str:
    """'src/ismc/...' for a file of the package (as cosmic-ray names module paths)."""
    p = Path(path).resolve()
    return str(p.relative_to(ROOT)) if ROOT in p.parents else str(p)


# ------------------------------------------------------------------- static import graph
def _module_file(name: str) -> Path | None:
    parts = name.split(".")
    if parts[0] != "ismc":
        return None
    base = SRC.joinpath(*parts)
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.exists():
            return cand.resolve()
    return None


@functools.lru_cache(maxsize=None)
def _imports(path: Path) -> frozenset[Path]:
    """The ismc files `path` imports (absolute or relative, `from pkg import mod` included).

    The same static walk as `ismc.simulation.kernel.specialize._imports`, written again on
    purpose: this runs while a mutant is in the tree, so it must not import the package."""
    package = ".".join(path.relative_to(SRC).with_suffix("").parts)
    if path.name != "__init__.py":
        package = package.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    # the modules named, not their parent packages: importing a.b.c runs a/__init__.py too, but
    # compiled code holds only what it names (as in ismc.simulation.kernel.specialize, whose
    # kernel hash follows the same rule)
    out = {f for f in map(_module_file, names) if f is not None}
    out.discard(path.resolve())
    return frozenset(out)


@functools.lru_cache(maxsize=None)
def _closure(path: Path) -> frozenset[Path]:
    return frozenset(closure(path))


def closure(path: Path) -> set[Path]:
    """`path` and every ismc file it imports, transitively."""
    seen, todo = set(), [Path(path).resolve()]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo.extend(_imports(f) - seen)
    return seen


def dependents(path: Path) -> set[Path]:
    """Every ismc file whose import closure holds `path` (itself included): the files whose
    compiled code may contain code of `path`, so whose numba cache a mutant of it invalidates."""
    path = Path(path).resolve()
    return {f.resolve() for f in PKG.rglob("*.py") if path in _closure(f.resolve())}


def kernel_files(kernel_path: Path) -> set[Path]:
    """The sources a generated kernel compiles in (what its name hashes)."""
    from ismc.simulation.kernel import specialize

    m = re.search(r"^from (\S+) import init as law_init", Path(kernel_path).read_text(), re.M)
    law = m.group(1) if m else "ismc.control.laws.pid"
    return {Path(f).resolve() for f in (*specialize._common_files(), *specialize._law_files(law))}


# --------------------------------------------------------------- which lines numba compiles
def line_kinds(path: Path) -> dict[int, str]:
    """For each line of a source file: 'compiled' (inside a function numba compiles; every line
    of a kernel template), 'python' (inside a plain function or method) or 'module' (top level,
    a top-level class's own body and a plain function's or method's header included: a
    dataclass's field defaults and a def's defaults and annotations run at import)."""
    tree = ast.parse(Path(path).read_bytes())
    n = len(Path(path).read_text().splitlines())
    kinds = {i: "module" for i in range(1, n + 1)}
    template = Path(path).resolve().parent == (PKG / "simulation" / "kernel") and Path(path).stem in (
        "plant", "integrator", "sensors", "controller", "loop")

    def first(node):   # a def's or class's first line: its first decorator's
        return min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])

    def mark(node, kind):
        for i in range(first(node), node.end_lineno + 1):
            kinds[i] = kind

    def visit(body, inside):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                compiled = template or inside == "compiled" or any(
                    _COMPILING.search(ast.unparse(d)) for d in node.decorator_list)
                if isinstance(node, ast.ClassDef) and not compiled:
                    # a class body runs when the class is defined (at import, for a top-level
                    # class): its field defaults and constants keep the enclosing kind; only
                    # its methods' bodies run when called
                    visit(node.body, inside)
                    continue
                kind = "compiled" if compiled else "python"
                mark(node, kind)
                if not compiled:
                    # the header (decorators, the signature's defaults and annotations) runs when
                    # the def runs, with the enclosing code: at import for a top-level function or
                    # method (the full run's si_gains `*` -> `+`, a syntax error, got 0 tests)
                    sig = [n for n in ast.walk(node.args) if hasattr(n, "end_lineno")] + (
                        [node.returns] if node.returns else [])
                    for i in range(first(node), max([node.lineno] + [n.end_lineno for n in sig]) + 1):
                        kinds[i] = inside
                visit(node.body, kind)

    visit(tree.body, "module")
    return kinds


# ------------------------------------------------------------------------------ the build
def build(session: Path, log=print, tests: tuple[str, ...] = ()) -> Path:
    """Run the unmutated suite under the recorder; write SESSION/map-<hash>/map.json and leave
    the warm caches in SESSION/map-<hash>/warm. Returns the map directory (reused if present).
    `tests`: pytest arguments instead of the whole suite (for trying the machinery on a few
    files: a map of part of the suite selects from that part only)."""
    mdir = session / f"map-{sources_hash()}"
    if (mdir / "map.json").exists():
        log(f"mutation: coverage map and warm caches of these sources found in {mdir.name}")
        return mdir
    work = session / "work"           # the fixed cache paths every run uses (numba keys on paths)
    shutil.rmtree(work, ignore_errors=True)
    raw = mdir / "raw"
    shutil.rmtree(mdir, ignore_errors=True)
    raw.mkdir(parents=True)
    log("mutation: mapping the unmutated suite (coverage per test, compiled calls per test) and "
        "warming the caches: the one cold run of these sources")
    start = time.monotonic()
    proc = _record(raw, work, tests)
    took = time.monotonic() - start
    tail = proc.stdout.strip().splitlines()[-1:] or [""]
    log(f"mutation: suite mapped in {took / 60:.1f} min: {tail[0]}")
    (mdir / "map.json").write_text(json.dumps(_assemble(raw, mdir, took)))
    shutil.rmtree(mdir / "warm", ignore_errors=True)
    os.replace(work, mdir / "warm")
    shutil.rmtree(raw, ignore_errors=True)
    return mdir


def _record(raw: Path, work: Path, tests, precompile: bool = True) -> subprocess.CompletedProcess:
    """pytest on `tests` (all of them if empty) under the recorder, caches in `work`; precompile:
    the session first compiles the standard kernels (warming the caches for every mutant)."""
    env = dict(os.environ, ISMC_MAP_OUT=str(raw), NUMBA_CACHE_DIR=str(work / "numba"),
               ISMC_TEST_PRECOMPILE="1" if precompile else "0",
               ISMC_KERNEL_DIR=str(work / "kernels"), NUMBA_NUM_THREADS="1", PYTHONDONTWRITEBYTECODE="1",
               PYTHONPATH=os.pathsep.join([str(HERE / "site"), str(HERE), str(SRC)]))
    env.pop("ISMC_MAP_TEST", None)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "recorder", "-p", "no:cacheprovider",
                           "-n", os.environ.get("ISMC_MAP_WORKERS", "2"), "-m", "not realtime", *tests],
                          cwd=ROOT, env=env, capture_output=True, text=True)


def extend(session: Path, tests, log=print) -> Path:
    """Add `tests` (pytest arguments: the tests written since the map was built) to the map of
    these sources, without mapping the suite again: they run once under the recorder, with
    empty throwaway caches (their kernels compile cold: new tests are few), and their lines
    and calls are merged in. A test already in the map is mapped again (its entries replaced).
    The map's tests_hash is left as it was: it still says the tests changed since the full map,
    and `extended` lists what was added."""
    import tempfile

    mdir = session / f"map-{sources_hash()}"
    if not (mdir / "map.json").exists():
        raise SystemExit(f"mutation: no map of these sources in {session}: run without --map-add first")
    cmap = json.loads((mdir / "map.json").read_text())
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="ismc-map-add-") as tmp:
        raw, work = Path(tmp) / "raw", Path(tmp) / "work"
        raw.mkdir()
        proc = _record(raw, work, tests, precompile=False)
        tail = proc.stdout.strip().splitlines()[-1:] or [""]
        add = _assemble(raw, mdir, time.monotonic() - start)
    if not add["tests"]:
        raise SystemExit(f"mutation: --map-add {' '.join(tests)} ran no test: {tail[0]}")
    new = set(add["tests"])
    for key in ("compiled", "direct"):      # {file: [tests]}: the re-mapped tests' old entries go
        for f in set(cmap[key]) | set(add[key]):
            cmap[key][f] = sorted((set(cmap[key].get(f, ())) - new) | set(add[key].get(f, ())))
    for f in set(cmap["py_lines"]) | set(add["py_lines"]):
        old, more = cmap["py_lines"].get(f, {}), add["py_lines"].get(f, {})
        cmap["py_lines"][f] = {ln: sorted((set(old.get(ln, ())) - new) | set(more.get(ln, ())))
                               for ln in set(old) | set(more)}
    cmap["tests"].update(add["tests"])
    cmap["kernels_used"].update(add["kernels_used"])
    cmap.setdefault("extended", []).append({"tests": sorted(new), "took_s": round(time.monotonic() - start, 1)})
    tmp_map = mdir / "map.json.tmp"
    tmp_map.write_text(json.dumps(cmap))
    os.replace(tmp_map, mdir / "map.json")     # a run reading the map sees the old one or the new one
    log(f"mutation: map extended with {len(new)} tests in {time.monotonic() - start:.0f} s: {tail[0]}")
    return mdir


def _assemble(raw: Path, mdir: Path, took: float) -> dict:
    import coverage

    tests: dict[str, list] = {}
    for f in raw.glob("tests.*.json"):
        tests.update(json.loads(f.read_text()))
    used: dict[str, set] = {}
    for f in raw.glob("used.*.json"):
        for k, v in json.loads(f.read_text()).items():
            used.setdefault(k, set()).update(tuple(x) for x in v)
    combiner = coverage.Coverage(data_file=str(raw / ".coverage"), config_file=False)
    combiner.combine([str(raw)], keep=True)
    combiner.save()
    data = combiner.get_data()
    data.read()
    py_lines: dict[str, dict[str, list[str]]] = {}
    for mf in data.measured_files():
        r = rel(mf)
        if not r.startswith("src/ismc/"):
            continue
        by = data.contexts_by_lineno(mf)
        py_lines[r] = {str(ln): sorted(c for c in ctx if c) for ln, ctx in by.items() if any(ctx)}
    # compiled: which tests call (from Python) a dispatcher whose compiled code holds each file
    files_of: dict[str, set[Path]] = {}
    compiled: dict[str, set[str]] = {}
    direct: dict[str, set[str]] = {}
    for test, calls in used.items():
        for _module, filename in calls:
            if filename not in files_of:
                p = Path(filename)
                if p.name.startswith("ismc_kernel_") and not p.exists():
                    p = mdir / "warm" / "kernels" / p.name     # moved there after the run
                if p.name.startswith("ismc_kernel_") and p.exists():
                    files_of[filename] = kernel_files(p)
                elif p.exists() and PKG in p.resolve().parents:
                    files_of[filename] = closure(p)
                else:
                    files_of[filename] = set()
            for f in files_of[filename]:
                compiled.setdefault(rel(f), set()).add(test)
            p = Path(filename)
            if p.exists() and PKG in p.resolve().parents:
                direct.setdefault(rel(p), set()).add(test)
    return {"built_s": took, "tests_hash": tests_hash(), "tests": tests, "py_lines": py_lines,
            "compiled": {k: sorted(v) for k, v in compiled.items()},
            "direct": {k: sorted(v) for k, v in direct.items()},
            "kernels_used": {t: sorted({Path(f).name for _, f in calls if Path(f).name.startswith("ismc_kernel_")})
                             for t, calls in used.items()}}


# ------------------------------------------------------------------------------ selection
COMPILE_S = 9.0    # what compiling one kernel costs (measured: docs/testing.md), for the ordering


def select(cmap: dict, module_path: str, line: int, affected_kernels=lambda t: 0) -> list[str]:
    """The passing tests that run line `line` of `module_path` (src/ismc/...), cheapest and most
    direct first: tests that execute the line itself, or call a compiled function defined in
    its file, before tests that reach it only through an import; within each, by their measured
    time plus COMPILE_S for each kernel the mutant renames that they would be the first to need."""
    module_path = rel(ROOT / module_path)
    kind = line_kinds(ROOT / module_path).get(line, "module")
    ok = {t for t, (_, outcome) in cmap["tests"].items() if outcome == "passed"}
    lines = cmap["py_lines"].get(module_path, {})
    chosen: set[str] = set()
    first: set[str] = set()
    if kind in ("python", "module"):
        if kind == "python":
            hit = set(lines.get(str(line), ()))
        else:   # a module-level line runs at import: every test that ran any line of the file
            hit = {t for ts in lines.values() for t in ts}
        chosen |= hit
        first |= hit
    if kind in ("compiled", "module"):
        chosen |= set(cmap["compiled"].get(module_path, ()))
        first |= set(cmap["direct"].get(module_path, ()))
        if kind == "compiled":   # a @jitable line also runs in Python: coverage saw who ran it
            first |= set(lines.get(str(line), ()))
            chosen |= set(lines.get(str(line), ()))
    chosen &= ok
    return _order(cmap, sorted(chosen & first)) + _order(cmap, sorted(chosen - first))


def _order(cmap: dict, tests: list[str]) -> list[str]:
    """Greedy: always the test whose time plus COMPILE_S per kernel not yet compiled by an
    earlier test is the least (a heap; a test's cost only falls as kernels get paid)."""
    import heapq

    uses = {t: frozenset(cmap.get("kernels_used", {}).get(t, ())) for t in tests}
    by_kernel: dict[str, list[str]] = {}
    for t, ks in uses.items():
        for k in ks:
            by_kernel.setdefault(k, []).append(t)
    paid: set[str] = set()

    def cost(t):
        return cmap["tests"][t][0] + COMPILE_S * len(uses[t] - paid)

    heap = [(cost(t), t) for t in tests]
    heapq.heapify(heap)
    order, done = [], set()
    while heap:
        c, t = heapq.heappop(heap)
        if t in done or c != cost(t):
            continue
        done.add(t)
        order.append(t)
        for k in uses[t] - paid:
            paid.add(k)
            for other in by_kernel[k]:
                if other not in done:
                    heapq.heappush(heap, (cost(other), other))
    return order
