"""Mutation testing of ismc's core numerics on a seeded random sample (`make mutation`).

    .venv/bin/python mutation/run.py --sample 120 --seed 20261216     # what `make mutation` runs

1. `cosmic-ray init` over TARGETS (every mutation cosmic-ray's core operators can make there),
   minus EXCLUDED_OPERATORS (mutants that are type errors on floats: docs/testing.md);
2. a random sample of that population, drawn with `random.Random(seed)` from the mutants sorted
   by (file, operator, occurrence), so the same seed, sources and cosmic-ray version give the
   same sample; the rest is marked skipped in the session;
3. a baseline: the test command on the unmutated sources must pass, and its time sets the
   per-mutant timeout (TIMEOUT_FACTOR times it);
4. each sampled mutant: cosmic-ray writes it into the source file, runs `mutation/test_command.py`
   (fresh numba cache and kernel directory, one thread, pytest -x on the focused tests), and
   restores the file;
5. the report: killed / survived / timeouts / incompetent, the score, the wall time, and every
   survivor with its diff, into SESSION/report.md (and on stdout).

The session (SESSION/session.sqlite) keeps each result as it comes: `--resume` continues an
interrupted run. The sources are checked byte for byte after the run (cosmic-ray restores each
mutated file; if anything is left mutated it is put back and the run fails).
"""
from __future__ import annotations

import argparse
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

TIMEOUT_FACTOR = 3.0     # a mutant may take this many times the baseline before it is stopped
MIN_TIMEOUT_S = 120.0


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


def _baseline(tmp: Path) -> float:
    env = dict(os.environ, ISMC_MUTATION_TMP=str(tmp))
    start = time.monotonic()
    proc = subprocess.run([sys.executable, str(ROOT / "mutation" / "test_command.py")], cwd=ROOT,
                          env=env, capture_output=True, text=True)
    took = time.monotonic() - start
    if proc.returncode != 0:
        sys.exit("mutation: the baseline (unmutated sources) fails, fix that first:\n" + proc.stdout[-4000:])
    print(f"mutation: baseline passes in {took:.1f} s", flush=True)
    return took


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


def _outcome(result) -> str:
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    if result.worker_outcome == WorkerOutcome.SKIPPED:
        return "skipped"
    if result.worker_outcome != WorkerOutcome.NORMAL or result.test_outcome == TestOutcome.INCOMPETENT:
        return "incompetent"
    if result.test_outcome == TestOutcome.SURVIVED:
        return "survived"
    return "timeout" if result.output == "timeout" else "killed"


def _execute(session: Path, timeout: float, retest_survivors: bool = False, where: str = "") -> None:
    """Run the pending mutants (or, with retest_survivors, the survivors again), in a fixed order."""
    from cosmic_ray.mutating import mutate_and_test
    from cosmic_ray.work_db import WorkDB, use_db

    times_path = session / "times.json"
    times = json.loads(times_path.read_text()) if times_path.exists() else {}
    os.environ["ISMC_MUTATION_TMP"] = str(session / "tmp")
    cmd = f"{sys.executable} {ROOT / 'mutation' / 'test_command.py'}"
    with use_db(session / "session.sqlite", WorkDB.Mode.open) as db:
        if retest_survivors:
            pending = sorted((w for w, r in db.completed_work_items
                              if _outcome(r) == "survived" and where in _where(w)), key=_key)
            total, done = len(pending), 0
        else:
            # in a seeded random order: the mutants done when a run is cut short are a random
            # sub-sample of the sample, not the first files of the list
            pending = sorted(db.pending_work_items, key=_key)
            random.Random(json.loads((session / "meta.json").read_text())["seed"]).shuffle(pending)
            total = len(pending) + sum(1 for _, r in db.completed_work_items if _outcome(r) != "skipped")
            done = total - len(pending)
        sys.path.insert(0, str(ROOT / "mutation"))
        from test_command import tests_for

        for item in pending:
            start = time.monotonic()
            tests = " ".join(tests_for(item.mutations[0].module_path))
            result = mutate_and_test(item.mutations, f"{cmd} {tests}", timeout)
            took = time.monotonic() - start
            db.set_result(item.job_id, result)
            times[item.job_id] = took
            times_path.write_text(json.dumps(times))
            shutil.rmtree(session / "tmp", ignore_errors=True)
            done += 1
            m = item.mutations[0]
            print(f"[{done}/{total}] {_outcome(result):<11} {took:6.1f} s  {_where(item)}  "
                  f"{m.operator_name.removeprefix('core/')}  {_diff_lines(result.diff)[:100]}", flush=True)


def report(session: Path) -> dict:
    """Counts, score and survivors of a session; writes SESSION/report.md, returns the numbers."""
    from cosmic_ray.work_db import WorkDB, use_db

    meta = json.loads((session / "meta.json").read_text())
    times = json.loads((session / "times.json").read_text()) if (session / "times.json").exists() else {}
    with use_db(session / "session.sqlite", WorkDB.Mode.open) as db:
        rows = sorted(((_outcome(r), w, r) for w, r in db.completed_work_items if _outcome(r) != "skipped"),
                      key=lambda x: _key(x[1]))
    count = {k: sum(1 for o, _, _ in rows if o == k) for k in ("killed", "survived", "timeout", "incompetent")}
    judged = count["killed"] + count["survived"]
    score = count["killed"] / judged if judged else float("nan")
    wall = sum(times.values())
    lines = [f"# Mutation run: seed {meta['seed']}, {len(rows)} of {meta['sample']} sampled mutants done "
             f"(population {meta['population']})", "",
             f"- killed {count['killed']}, survived {count['survived']}, timeouts {count['timeout']}, "
             f"incompetent {count['incompetent']}",
             f"- score = killed / (killed + survived) = {count['killed']} / {judged} = {100 * score:.1f} % "
             f"(timeouts and incompetent mutants are left out of both; counted as killed: "
             f"{100 * (count['killed'] + count['timeout']) / max(1, judged + count['timeout']):.1f} %)",
             f"- time in mutants: {wall / 60:.1f} min, {wall / max(1, len(times)):.1f} s per mutant", "",
             "| outcome | where | operator | mutation | killed by | s |", "|---|---|---|---|---|---|"]
    for o, w, r in rows:
        m = w.mutations[0]
        killer = _killer(r.output) if o in ("killed", "timeout") else ""
        diff = _diff_lines(r.diff).replace("|", "\\|")
        lines.append(f"| {o} | {_where(w)} | {m.operator_name.removeprefix('core/')} | `{diff}` | {killer} | "
                     f"{times.get(w.job_id, float('nan')):.0f} |")
    text = "\n".join(lines) + "\n"
    (session / "report.md").write_text(text)
    print("\n".join(lines[:6]))
    for o, w, r in rows:
        if o == "survived":
            print(f"  survived: {_where(w)}  {w.mutations[0].operator_name.removeprefix('core/')}  "
                  f"{_diff_lines(r.diff)}")
    return {**count, "score": score, "wall_s": wall, **meta}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sample", type=int, default=120, help="how many mutants to draw (default 120)")
    ap.add_argument("--seed", type=int, default=20261216, help="seed of the draw (default 20261216)")
    ap.add_argument("--session", type=Path, default=ROOT / ".mutation", help="session directory")
    ap.add_argument("--resume", action="store_true", help="continue the session's pending mutants")
    ap.add_argument("--retest-survivors", action="store_true",
                    help="run the session's surviving mutants again (after tests were added)")
    ap.add_argument("--where", default="", help="with --retest-survivors: only those at FILE:LINE containing this")
    ap.add_argument("--report", action="store_true", help="only print the session's report")
    args = ap.parse_args(argv)
    try:
        import cosmic_ray  # noqa: F401
    except ImportError:
        sys.exit("mutation: cosmic-ray is not installed: `make mutation` installs it (pip install -e '.[mutation]')")
    session = args.session.resolve()
    if args.report:
        report(session)
        return 0
    session.mkdir(parents=True, exist_ok=True)
    before = _sources()
    started = time.monotonic()
    if not (args.resume or args.retest_survivors):
        _init(session, _config(session, 0.0), args.sample, args.seed)
    meta_path = session / "meta.json"
    meta = json.loads(meta_path.read_text())
    if "baseline_s" in meta and (args.resume or args.retest_survivors):
        took = meta["baseline_s"]    # measured when the session began
    else:
        took = _baseline(session / "tmp")
        meta_path.write_text(json.dumps({**meta, "baseline_s": took}, indent=1))
    timeout = max(MIN_TIMEOUT_S, TIMEOUT_FACTOR * took)
    print(f"mutation: timeout {timeout:.0f} s per mutant", flush=True)
    try:
        _execute(session, timeout, args.retest_survivors, args.where)
    finally:
        changed = [p for p, text in _sources().items() if text != before[p]]
        for p in changed:
            (ROOT / p).write_bytes(before[p])
        if changed:
            sys.exit(f"mutation: {changed} were left mutated; their sources have been put back")
    numbers = report(session)
    print(f"mutation: wall time {(time.monotonic() - started) / 60:.1f} min; report in {session / 'report.md'}")
    return 0 if numbers["survived"] == 0 or numbers["score"] >= 0.9 else 1


if __name__ == "__main__":
    sys.exit(main())
