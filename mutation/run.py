"""Mutation testing of ismc's core numerics on a seeded random sample (`make mutation`).

    .venv/bin/python mutation/run.py --sample 120 --seed 20261216     # what `make mutation` runs

1. `cosmic-ray init` over TARGETS (every mutation cosmic-ray's core operators can make there),
   minus EXCLUDED_OPERATORS (mutants that are type errors on floats: docs/testing.md);
2. a random sample of that population, drawn with `random.Random(seed)` from the mutants sorted
   by (file, operator, occurrence), so the same seed, sources and cosmic-ray version give the
   same sample; the rest is marked skipped in the session;
3. the map (`mutation/covmap.py`), once per state of the sources and shared by every seed: the
   whole unmutated suite runs once under a recorder that notes, per test, the Python lines it
   executes (coverage.py) and the compiled functions it calls; the same run leaves the warm
   numba and kernel caches behind;
4. each sampled mutant: its tests are the passing tests that run its line (`covmap.select`),
   cheapest and most direct first; cosmic-ray writes the mutant into the source file, runs
   `mutation/test_command.py` (the warm caches minus every entry the mutant can make stale, one
   thread, pytest -x on those tests), and restores the file; the timeout is TIMEOUT_FACTOR times
   the tests' measured time (with what their kernels cost to compile) plus MIN_TIMEOUT_S;
5. the report: killed / survived / timeouts / incompetent, the score, the wall time, and every
   survivor with its diff, into SESSION/report.md (and on stdout).

Several seeds run one after the other (`--seed A --seed B`), each in its own session
(.mutation/seed-N/), on one map. The session (SESSION/session.sqlite) keeps each result as it comes: `--resume` continues an
interrupted run. The sources are checked byte for byte after the run (cosmic-ray restores each
mutated file; if anything is left mutated it is put back and the run fails).
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import random
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "mutation"))
import covmap  # noqa: E402  (puts this checkout's src/ first on sys.path)

#: The core numerics (issue 11 part 7). Left out, with the reason in docs/testing.md: the
#: traction layer (optional in the issue; its kernel is the slowest to compile) and the kernel
#: machinery that is not numerics (kernel/specialize.py, kernel/flags.py, kernel/__init__.py).
TARGETS = (
    "src/ismc/simulation/metrics.py",
    "src/ismc/references/trajectories.py",
    "src/ismc/control/laws/pid.py",
    "src/ismc/control/laws/ismc.py",
    "src/ismc/control/linearization.py",
    "src/ismc/control/command.py",
    "src/ismc/models/layers/actuator.py",
    "src/ismc/models/layers/disturbance.py",
    "src/ismc/models/layers/friction.py",
    "src/ismc/models/layers/link.py",
    "src/ismc/models/layers/sensors.py",
    "src/ismc/models/layers/speed_interface.py",
    "src/ismc/simulation/kernel/controller.py",
    "src/ismc/simulation/kernel/integrator.py",
    "src/ismc/simulation/kernel/loop.py",
    "src/ismc/simulation/kernel/plant.py",
    "src/ismc/simulation/kernel/sensors.py",
)

#: Operators whose mutants are type errors on the float numerics (a bitwise operator or ~ on a
#: float, which numba refuses to compile and Python refuses to run) or remove a decorator (an
#: @njit / @jitable function called from compiled code stops compiling): every one of them is
#: killed by the first test that compiles the function, so they say nothing about the tests.
EXCLUDED_OPERATORS = (
    r"core/ReplaceBinaryOperator_\w+_(RShift|LShift|BitOr|BitAnd|BitXor)$",
    r"core/ReplaceUnaryOperator_\w+_Invert$",
    r"core/RemoveDecorator$",
)

TIMEOUT_FACTOR = 3.0     # a mutant may take this many times its tests' expected time ...
MIN_TIMEOUT_S = 60.0     # ... plus this (a loaded machine, the process start-up)


def _config(session: Path, timeout: float) -> Path:
    cfg = session / "cosmic-ray.toml"
    paths = ", ".join(json.dumps(p) for p in TARGETS)
    cmd = f"{sys.executable} {ROOT / 'mutation' / 'test_command.py'}"
    cfg.write_text(f'[cosmic-ray]\nmodule-path = [{paths}]\ntimeout = {timeout:.1f}\n'
                   f'excluded-modules = []\ntest-command = {json.dumps(cmd)}\n\n'
                   f'[cosmic-ray.distributor]\nname = "local"\n')
    return cfg


def _sources() -> dict[str, bytes]:
    return {p: (ROOT / p).read_bytes() for p in TARGETS}


def _key(item) -> tuple:
    m = item.mutations[0]
    return (str(m.module_path), m.operator_name, m.occurrence)


def _init(session: Path, cfg: Path, n: int, seed: int) -> None:
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    db_path = session / "session.sqlite"
    if db_path.exists():
        db_path.unlink()
    subprocess.run([sys.executable, "-m", "cosmic_ray.cli", "init", str(cfg), str(db_path)],
                   cwd=ROOT, check=True)
    excluded = re.compile("|".join(f"(?:{e})" for e in EXCLUDED_OPERATORS))
    with use_db(db_path, WorkDB.Mode.open) as db:
        items = sorted(db.pending_work_items, key=_key)
        kept = [w for w in items if not excluded.match(w.mutations[0].operator_name)]
        dropped = [w for w in items if excluded.match(w.mutations[0].operator_name)]
        sample = random.Random(seed).sample(kept, min(n, len(kept)))
        chosen = {w.job_id for w in sample}
        db.set_multiple_results([w.job_id for w in dropped],
                                WorkResult(output="excluded operator", worker_outcome=WorkerOutcome.SKIPPED))
        db.set_multiple_results([w.job_id for w in kept if w.job_id not in chosen],
                                WorkResult(output="not in the sample", worker_outcome=WorkerOutcome.SKIPPED))
    meta = {"seed": seed, "sample": len(sample), "population": len(kept), "all_mutants": len(items),
            "excluded_operators": len(dropped)}
    (session / "meta.json").write_text(json.dumps(meta, indent=1))
    print(f"mutation: {len(items)} mutants in {len(TARGETS)} files, {len(dropped)} of excluded operators; "
          f"population {len(kept)}; sample {len(sample)} drawn with seed {seed}", flush=True)


def _where(item) -> str:
    m = item.mutations[0]
    return f"{Path(m.module_path).relative_to('src/ismc')}:{m.start_pos[0]}"


def _diff_lines(diff: str) -> str:
    lines = [ln for ln in (diff or "").splitlines()
             if ln[:1] in "+-" and not ln.startswith(("+++", "---"))]
    return " / ".join(ln[0] + " " + ln[1:].strip() for ln in lines)


def _killer(output: str) -> str:
    for ln in (output or "").splitlines():
        if ln.startswith(("FAILED ", "ERROR ")):
            return ln.split(" - ")[0].split(" ", 1)[1]
    return "timeout" if output == "timeout" else "?"


def _outcome(result, plan=None) -> str:
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    if result.worker_outcome == WorkerOutcome.SKIPPED:
        return "skipped"
    if (result.worker_outcome != WorkerOutcome.NORMAL or result.test_outcome == TestOutcome.INCOMPETENT
            or "mutation-check: incompetent" in (result.output or "")):
        return "incompetent"
    if result.test_outcome == TestOutcome.SURVIVED:
        return "survived"
    if result.output == "timeout":
        # stopped by --budget before its tests' expected time: not a kill, not a proven survivor
        return "unfinished" if plan and plan.get("capped") else "timeout"
    return "killed"


def _plan(cmap: dict, item) -> dict:
    """What one mutant runs: its tests in order, the files whose caches it makes stale, the
    expected time of the tests and of the kernels they compile (for the timeout)."""
    m = item.mutations[0]
    line = m.start_pos[0]
    tests = covmap.select(cmap, str(m.module_path), line)
    kind = covmap.line_kinds(ROOT / m.module_path).get(line, "module")
    kernels = set()
    for t in tests:
        kernels |= set(cmap.get("kernels_used", {}).get(t, ()))
    expected = sum(cmap["tests"][t][0] for t in tests) + covmap.COMPILE_S * len(kernels)
    return {"tests": tests, "kind": kind, "expected_s": expected,
            "dependents": sorted(str(f) for f in _dependents(str(m.module_path)))}


def _kills(root: Path) -> dict[str, list[tuple[int, str]]]:
    """{mutated file: [(line, test that killed that mutant)]} over every session under root (each
    seed's, and any copied there from another tree): the history `_killers_first` orders by."""
    from cosmic_ray.work_db import WorkDB, use_db

    out: dict[str, list[tuple[int, str]]] = {}
    for db_path in sorted(root.glob("seed-*/session.sqlite")):
        plans_path = db_path.parent / "plans.json"
        plans = json.loads(plans_path.read_text()) if plans_path.exists() else {}
        with use_db(db_path, WorkDB.Mode.open) as db:
            for w, r in db.completed_work_items:
                if _outcome(r, plans.get(w.job_id)) == "killed":
                    m = w.mutations[0]
                    out.setdefault(str(m.module_path), []).append((m.start_pos[0], _killer(r.output)))
    return out


def _added_first(tests: list[str], added: set[str]) -> list[str]:
    """The selection with the tests in `added` moved to the front, each group in its order."""
    return [t for t in tests if t in added] + [t for t in tests if t not in added]


def _killers_first(tests: list[str], module_path: str, line: int, kills: dict) -> list[str]:
    """The selection with the tests that killed other mutants of the same file moved to the
    front, the nearest line's first (the history-first order of PIT and Stryker): a mutant is
    most often killed by what killed its neighbours, and its kernels compile once either way.
    Only the order changes: the same tests run, so a mutant that survives still runs all of
    them; under --budget a kill is found before the budget runs out."""
    chosen = set(tests)
    front: list[str] = []
    for _, t in sorted(kills.get(module_path, ()), key=lambda lt: abs(lt[0] - line)):
        if t in chosen and t not in front:
            front.append(t)
    return front + [t for t in tests if t not in set(front)]


@functools.lru_cache(maxsize=None)
def _dependents(module_path: str):
    return covmap.dependents(ROOT / module_path)


def _execute(session: Path, mdir: Path, retest_survivors: bool = False, where: str = "",
             budget: float | None = None) -> None:
    """Run the pending mutants (or, with retest_survivors, the survivors again), in a fixed order."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_db import WorkDB, use_db

    cmap = json.loads((mdir / "map.json").read_text())
    times_path = session / "times.json"
    times = json.loads(times_path.read_text()) if times_path.exists() else {}
    plans_path = session / "plans.json"
    plans = json.loads(plans_path.read_text()) if plans_path.exists() else {}
    specs = session / "specs"
    specs.mkdir(exist_ok=True)
    with use_db(session / "session.sqlite", WorkDB.Mode.open) as db:
        if retest_survivors:
            pending = sorted((w for w, r in db.completed_work_items
                              if _outcome(r, plans.get(w.job_id)) in ("survived", "unfinished")
                              and where in _where(w)), key=_key)
            total, done = len(pending), 0
        else:
            # in a seeded random order: the mutants done when a run is cut short are a random
            # sub-sample of the sample, not the first files of the list
            pending = sorted(db.pending_work_items, key=_key)
            random.Random(json.loads((session / "meta.json").read_text())["seed"]).shuffle(pending)
            total = len(pending) + sum(1 for _, r in db.completed_work_items if _outcome(r) != "skipped")
            done = total - len(pending)
        kills = _kills(session.parent)
        # a retest runs the tests added to the map since the run (--map-add) first: they are the
        # ones written for the survivors
        added = {t for e in cmap.get("extended", ()) for t in e["tests"]} if retest_survivors else set()
        for item in pending:
            start = time.monotonic()
            plan = _plan(cmap, item)
            m = item.mutations[0]
            plan["tests"] = _added_first(_killers_first(plan["tests"], str(m.module_path), m.start_pos[0], kills),
                                         added)
            spec = specs / f"{item.job_id}.json"
            spec.write_text(json.dumps({"warm": str(mdir / "warm"), "work": str(session.parent / "work"),
                                        "module": str(m.module_path), **plan}))
            # with no test for its line, the command only checks that the mutant parses: a
            # survivor, without running anything
            cmd = f"{sys.executable} {ROOT / 'mutation' / 'test_command.py'} {spec}"
            natural = TIMEOUT_FACTOR * plan["expected_s"] + MIN_TIMEOUT_S
            timeout = min(natural, budget) if budget else natural
            result = mutate_and_test(item.mutations, cmd, timeout)
            took = time.monotonic() - start
            db.set_result(item.job_id, result)
            times[item.job_id] = took
            plans[item.job_id] = {"n_tests": len(plan["tests"]), "kind": plan["kind"],
                                  "expected_s": round(plan["expected_s"], 1), "uptime": os.getloadavg()[0],
                                  "capped": timeout < natural}
            times_path.write_text(json.dumps(times))
            plans_path.write_text(json.dumps(plans))
            done += 1
            if _outcome(result, plans[item.job_id]) == "killed":
                kills.setdefault(str(m.module_path), []).append((m.start_pos[0], _killer(result.output)))
            print(f"[{done}/{total}] {_outcome(result, plans[item.job_id]):<11} {took:6.1f} s  {len(plan['tests']):4d} tests  "
                  f"{_where(item)}  {m.operator_name.removeprefix('core/')}  {_diff_lines(result.diff)[:80]}",
                  flush=True)


def _note(outcome: str, result) -> str:
    """Why a survivor is not a plain survivor: no test runs its line, or its compiled code was
    never rebuilt (the line is compiled but no selected test compiled code holding it)."""
    out = result.output or ""
    if outcome != "survived":
        return ""
    if "no test runs this line" in out:
        return "no test runs this line"
    if "compiled code rebuilt: no" in out:
        return "compiled code not rebuilt"
    return ""


def report(session: Path) -> dict:
    """Counts, score and survivors of a session; writes SESSION/report.md, returns the numbers."""
    from cosmic_ray.work_db import WorkDB, use_db

    meta = json.loads((session / "meta.json").read_text())
    times = json.loads((session / "times.json").read_text()) if (session / "times.json").exists() else {}
    plans = json.loads((session / "plans.json").read_text()) if (session / "plans.json").exists() else {}
    with use_db(session / "session.sqlite", WorkDB.Mode.open) as db:
        rows = sorted(((_outcome(r, plans.get(w.job_id)), w, r) for w, r in db.completed_work_items
                       if _outcome(r) != "skipped"), key=lambda x: _key(x[1]))
    count = {k: sum(1 for o, _, _ in rows if o == k)
             for k in ("killed", "survived", "unfinished", "timeout", "incompetent")}
    judged = count["killed"] + count["survived"] + count["unfinished"]
    score = count["killed"] / judged if judged else float("nan")
    wall = sum(times.values())
    done = [times[w.job_id] for _, w, _ in rows if w.job_id in times]
    median = sorted(done)[len(done) // 2] if done else float("nan")
    lines = [f"# Mutation run: seed {meta['seed']}, {len(rows)} of {meta['sample']} sampled mutants done "
             f"(population {meta['population']})", "",
             f"- killed {count['killed']}, survived {count['survived']}, unfinished (stopped by --budget, "
             f"counted as not killed) {count['unfinished']}, timeouts {count['timeout']}, "
             f"incompetent {count['incompetent']}",
             f"- score = killed / (killed + survived + unfinished) = {count['killed']} / {judged} = "
             f"{100 * score:.1f} % "
             f"(timeouts and incompetent mutants are left out of both; counted as killed: "
             f"{100 * (count['killed'] + count['timeout']) / max(1, judged + count['timeout']):.1f} %)",
             f"- time in mutants: {wall / 60:.1f} min, {wall / max(1, len(done)):.1f} s per mutant "
             f"(median {median:.1f} s)", "",
             "| outcome | where | operator | mutation | tests | killed by | s | load |",
             "|---|---|---|---|---|---|---|---|"]
    for o, w, r in rows:
        m = w.mutations[0]
        killer = _killer(r.output) if o in ("killed", "timeout") else _note(o, r)
        diff = _diff_lines(r.diff).replace("|", "\\|")
        plan = plans.get(w.job_id, {})
        lines.append(f"| {o} | {_where(w)} | {m.operator_name.removeprefix('core/')} | `{diff}` | "
                     f"{plan.get('n_tests', '')} | {killer} | {times.get(w.job_id, float('nan')):.0f} | "
                     f"{plan.get('uptime', float('nan')):.1f} |")
    text = "\n".join(lines) + "\n"
    (session / "report.md").write_text(text)
    print("\n".join(lines[:6]))
    for o, w, r in rows:
        if o == "survived":
            print(f"  survived: {_where(w)}  {w.mutations[0].operator_name.removeprefix('core/')}  "
                  f"{_diff_lines(r.diff)}  {_note(o, r)}")
    return {**count, "score": score, "wall_s": wall, **meta}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sample", type=int, default=120, help="how many mutants to draw (default 120)")
    ap.add_argument("--seed", type=int, action="append",
                    help="seed of the draw; repeat for several samples, run one after the other "
                         "(default 20261216)")
    ap.add_argument("--root", type=Path, default=ROOT / ".mutation",
                    help="where the map, the warm caches and the sessions (seed-N/) live")
    ap.add_argument("--resume", action="store_true", help="continue the sessions' pending mutants")
    ap.add_argument("--retest-survivors", action="store_true",
                    help="run the sessions' surviving mutants again (after tests were added)")
    ap.add_argument("--where", default="", help="with --retest-survivors: only those at FILE:LINE containing this")
    ap.add_argument("--report", action="store_true", help="only print the sessions' reports")
    ap.add_argument("--map-tests", nargs="+", default=(), metavar="PYTEST_ARG",
                    help="map only these tests (pytest arguments) instead of the whole suite: for "
                         "trying the machinery; the selections are then from those tests only")
    ap.add_argument("--map-add", nargs="+", default=(), metavar="PYTEST_ARG",
                    help="add these tests (written since the map was built) to the map of these sources, "
                         "then go on (e.g. with --retest-survivors): no full remap")
    ap.add_argument("--budget", type=float, default=None,
                    help="stop a mutant after this many seconds (reported as unfinished, counted as not "
                         "killed); default: no budget, each mutant runs its whole selection")
    args = ap.parse_args(argv)
    seeds = args.seed or [20261216]
    if args.sample < 1:
        print(f"mutation: --sample must be at least 1, got {args.sample}", file=sys.stderr)
        return 2
    if args.budget is not None and not args.budget > 0:
        print(f"mutation: --budget must be > 0 s, got {args.budget}", file=sys.stderr)
        return 2
    try:
        import cosmic_ray  # noqa: F401
    except ImportError:
        sys.exit("mutation: cosmic-ray is not installed: `make mutation` installs it (pip install -e '.[mutation]')")
    root = args.root.resolve()
    sessions = [root / f"seed-{s}" for s in seeds]
    if args.report:
        for session in sessions:
            report(session)
        return 0
    root.mkdir(parents=True, exist_ok=True)
    before = _sources()
    started = time.monotonic()
    results = []
    try:
        mdir = covmap.build(root, log=lambda s: print(s, flush=True), tests=tuple(args.map_tests))
        if args.map_add:
            covmap.extend(root, tuple(args.map_add), log=lambda s: print(s, flush=True))
        cmap = json.loads((mdir / "map.json").read_text())
        failed = sorted(t for t, (_, o) in cmap["tests"].items() if o != "passed")
        print(f"mutation: map of {len(cmap['tests'])} tests ({len(failed)} not passing, left out of every "
              f"selection), built in {cmap['built_s'] / 60:.1f} min", flush=True)
        if cmap.get("tests_hash") != covmap.tests_hash():
            added = sum(len(e["tests"]) for e in cmap.get("extended", ()))
            print("mutation: the tests changed since the map was built: new tests are not selected "
                  f"unless added with --map-add ({added} added so far), or remove {mdir} to map again",
                  flush=True)
        for seed, session in zip(seeds, sessions):
            session.mkdir(parents=True, exist_ok=True)
            if not (args.resume or args.retest_survivors):
                _init(session, _config(session, 0.0), args.sample, seed)
            _execute(session, mdir, args.retest_survivors, args.where, args.budget)
            results.append(report(session))
    finally:
        changed = [p for p, text in _sources().items() if text != before[p]]
        for p in changed:
            (ROOT / p).write_bytes(before[p])
        if changed:
            sys.exit(f"mutation: {changed} were left mutated; their sources have been put back")
    print(f"mutation: wall time {(time.monotonic() - started) / 60:.1f} min; reports in "
          f"{', '.join(str(s / 'report.md') for s in sessions)}")
    return 0 if all(r["survived"] == 0 or r["score"] >= 0.9 for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
