"""How fast is ismc? One koala-lab ISMC run against its peers, batches, and start-up.

    .venv/bin/python benchmarks/bench_simulation.py            # the full table (a few minutes)
    .venv/bin/python benchmarks/bench_simulation.py --smoke    # every cheap code path, < 60 s

The subject is `paper_experiment("ismc", "koala-lab")`: the 80-s figure-eight, Ts = 0.05 s, RK4
substeps from `config.timing`. Every number comes from the config, so the benchmark follows the
scenario as it is tuned. The peers (benchmarks/peers.py) are written independently of ismc's code:

  (0)  ismc `simulate(cfg, record=True)`, warm;
  (a1) python-control 0.10: plant and controller as discrete `nlsys` (dt = Ts; the plant's update
       integrates the RK4 substeps of one sample), `interconnect`, one `input_output_response`;
  (a2) python-control: a continuous plant `nlsys`, one `input_output_response` per sample, the
       controller in Python between calls (python-control refuses to interconnect a continuous
       plant with a discrete controller; the benchmark checks and quotes its error);
  (b)  scipy `solve_ivp` (RK45) per sample, the controller in Python between calls;
  (c)  a plain Python loop, the same fixed-step RK4;
  (d)  the first hand-written numba kernel of that loop (array state, one flat parameter
       vector indexed in the loop: it shares the old kernel's shape, so it is NOT the floor).

Issue 7's targets compare `simulate(record=False)` with the lean hand-written kernels of
benchmarks/lean.py (scalar state and RK4 stages, parameters in locals, no branch for an unused
layer, metrics in scalars): (a) the ideal plant, (b) koala-lab, and its prange batch for the
10 000-run target. They must agree with `simulate` to 1e-8 m on the error trajectory and the
three error metrics before they are timed (in practice they are bit-identical).

Each peer must first agree with ismc on max_error_m, max_error_after_transient_m and
rms_error_after_transient_m; one that does not is reported as "disagrees" and is not timed.
Everything is measured in this one process, the repetitions alternating between variants.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import gc
import importlib.util
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

import lean as LN  # noqa: E402
import peers as P  # noqa: E402

BATCH_SIZES = (1, 100, 1000, 10000)
SMOKE_BATCH_SIZES = (1, 10)
LONG_VARIANT_S = 60.0  # a variant slower than this per repetition gets fewer repetitions

FIRST_RESULT_CODE = (
    "from ismc.experiments.scenarios import paper_experiment\n"
    "from ismc.simulation.simulate import simulate\n"
    "r = simulate(paper_experiment('ismc', 'koala-lab'))\n"
    "assert r.status == 'ok', r.status\n"
)


# --------------------------------------------------------------------------- bookkeeping

@dataclass
class Row:
    section: str
    case: str
    times: list = field(default_factory=list)
    ratio: str = ""
    note: str = ""
    target: str = ""
    verdict: str = ""
    cpu: list = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.times) if self.times else float("nan")


def fmt_s(x: float) -> str:
    if x != x:
        return "-"
    if x < 1e-3:
        return f"{x * 1e6:.1f} us"
    if x < 1.0:
        return f"{x * 1e3:.2f} ms"
    return f"{x:.2f} s"


def fmt_ratio(x: float) -> str:
    return f"{x:.3g}x" if x < 100 else f"{x:.0f}x"


def timed(fn):
    gc.collect()
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def round_robin(jobs: dict, reps: dict, rounds: int, echo) -> dict:
    """Time jobs[name]() reps[name] times each, alternating: round r runs every job that still
    has repetitions left, in an order rotated by r (so no job always goes first)."""
    names = list(jobs)
    times = {n: [] for n in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for n in order:
            if len(times[n]) < reps[n]:
                dt, _ = timed(jobs[n])
                times[n].append(dt)
        echo(f"  round {r + 1}/{rounds}: " + ", ".join(f"{n} {fmt_s(times[n][-1])}" for n in names
                                                       if len(times[n]) == r + 1))
    return times


# --------------------------------------------------------------------------- machine

def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def git_revision() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev or "?") + (" (uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "?"


def load_average() -> str:
    try:
        return "/".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def header_lines(smoke: bool) -> list[str]:
    import control
    import numba
    import scipy

    import ismc

    affinity = usable_cores()
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    return [
        f"ismc simulation benchmark{' (SMOKE: tiny horizon, 1 repetition; timings not meaningful)' if smoke else ''}",
        f"date      {now}",
        f"machine   {cpu_model()}; {os.cpu_count()} logical cores ({affinity} usable), "
        f"numba threads {numba.get_num_threads()}; {platform.platform()}; load average at start "
        f"{load_average()} (1/5/15 min)",
        f"software  Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"scipy {scipy.__version__}, control {control.__version__}; ismc {ismc.__version__} at git {git_revision()}",
    ]


# --------------------------------------------------------------------------- sections

def single_run_section(cfg, sp, rounds: int, echo):
    """Rows for (0), (0') and the peers, plus notes. Returns (rows, notes, all peers agree, result).
    The smoke run keeps every peer: on its 2-s horizon even (a1) takes only tens of ms."""
    from ismc.simulation.metrics import compute_metrics
    from ismc.simulation.simulate import simulate

    notes = []
    t_compile, res = timed(lambda: simulate(cfg, record=True))
    if res.status != "ok":
        raise SystemExit(f"ismc's run ended with status {res.status!r}: nothing to benchmark")
    ref = P.tracking_metrics(sp, P.ismc_trajectory(res))
    official = compute_metrics(res, transient_s=cfg.transient_s)
    for k in P.METRICS:
        a, b = ref[k], official[k]
        if not (a == b or abs(a - b) <= 1e-12 * abs(b) or (a != a and b != b)):
            raise SystemExit(f"the benchmark's metric {k} = {a!r} differs from ismc's compute_metrics "
                             f"{b!r}: fix P.tracking_metrics")
    notes.append("reference metrics (ismc): " + ", ".join(f"{k} = {ref[k]:.6g} m" for k in P.METRICS)
                 + f"; recomputed from the record, they equal ismc's compute_metrics.")
    # ismc's own integration error: the same run with twice the RK4 substeps
    fine = simulate(cfg.replace(max_step=0.5 * sp.ts / sp.substeps), record=True)
    sens = P.step_sensitivity(ref, P.tracking_metrics(sp, P.ismc_trajectory(fine)))
    rtol_a, atol_a = P.tolerance(False, sp, sens)
    rtol_f, _ = P.tolerance(True, sp)
    pulse = P.encoder_pulse(sp)
    notes.append(
        f"agreement tolerance, per metric: fixed-step RK4 variants (a1, c, d) |d| <= {rtol_f:g} x |ismc| "
        f"(same equations, same steps: they agree to rounding). Adaptive RK45 variants (a2, b; rtol "
        f"{P.SOLVE_IVP_RTOL:g}, atol {P.SOLVE_IVP_ATOL:g}) are nearer the exact solution than ismc's "
        f"RK4, so they may differ from it by ismc's own integration error, measured as the change of "
        f"each metric when ismc runs {2 * sp.substeps} substeps instead of {sp.substeps} ("
        + ", ".join(f"{sens[k] * 1e6:.1f}" for k in P.METRICS) + " um); and the encoders turn tiny "
        f"differences in the wheel angles into whole pulses ({pulse * 1e6:.0f} um of rim travel, "
        f"2 pi R / ppr) that the quantized odometry feeds back. So |d| <= 2 x that change + 2 pulses "
        f"+ {rtol_a:g} x |ismc| (here " + ", ".join(f"{atol_a[k] * 1e6:.0f}" for k in P.METRICS)
        + " um + relative part).")
    rows = []
    jobs = {"(0)": lambda: simulate(cfg, record=True), "(0')": lambda: simulate(cfg, record=False)}
    labels = {"(0)": "(0) ismc simulate(record=True), warm",
              "(0')": "(0') ismc simulate(record=False), warm"}
    status = {"(0)": "reference", "(0')": "metrics only, for information"}
    est = {"(0)": None, "(0')": None}
    all_ok = True
    for v in P.VARIANT_LIST:
        labels[v.key] = f"{v.key} {v.label}"
        t1, traj = timed(lambda: v.run(sp))
        m = P.tracking_metrics(sp, traj)
        rtol, atol = P.tolerance(v.fixed_step, sp, sens)
        ok, worst, worst_abs = P.compare(ref, m, rtol, atol)
        if v.fixed_step and np.array_equal(traj.x, res.state[:, :traj.x.shape[1]]):
            how = "agrees (bit-identical states)"
        else:
            how = f"agrees (max |d| {worst_abs * 1e6:.1f} um, {worst:.1e} rel.)"
        if not ok:
            all_ok = False
            status[v.key] = ("DISAGREES, not timed: " + ", ".join(f"{k} {m[k]:.6g}" for k in P.METRICS)
                             + f" (max |d| {worst_abs:.2g} m, {worst:.1e} rel.)")
            continue
        status[v.key] = how
        if v.key == "(d)":  # the first call compiled or loaded the kernel
            t1, _ = timed(lambda: v.run(sp))
        est[v.key] = t1
        jobs[v.key] = (lambda v=v: v.run(sp))
        echo(f"  {v.key} {status[v.key]} ({fmt_s(t1)} untimed check run)")
    est["(0)"] = statistics.median([timed(jobs["(0)"])[0] for _ in range(3)])
    reps = {}
    for k, e in est.items():
        if k not in jobs:
            continue
        if e is not None and e > LONG_VARIANT_S:
            reps[k] = max(1, min(rounds, int(3 * LONG_VARIANT_S / e)))
            notes.append(f"{labels[k]} takes {fmt_s(e)} per run: timed {reps[k]} time(s) only.")
        else:
            reps[k] = rounds
    times = round_robin(jobs, reps, rounds, echo)
    t0 = statistics.median(times["(0)"])
    n = sp.n_samples
    for key in ["(0)", "(0')"] + [v.key for v in P.VARIANT_LIST]:
        row = Row("one run", labels[key], times.get(key, []))
        if row.times:
            row.ratio = "1x" if key == "(0)" else fmt_ratio(row.median / t0)
            row.note = f"{fmt_s(row.median / n)}/sample; {status[key]}"
        else:
            row.note = status[key]
        rows.append(row)
    by = {r.case.split()[0]: r for r in rows}
    d, b = by["(d)"], by["(b)"]
    pcs = [by[k] for k in ("(a1)", "(a2)") if by[k].times]
    by["(0)"].target = "<= 2x (d)"
    by["(0)"].verdict = verdict(d.times and t0 <= 2.0 * d.median, d.times)
    if d.times:
        by["(0)"].target += f" ({t0 / d.median:.2f}x)"
    b.target = ">= 100x slower"
    b.verdict = verdict(b.times and b.median >= 100 * t0, b.times)
    for r in pcs:
        r.target = ">= 200x slower"
        r.verdict = verdict(r.median >= 200 * t0, True)
    notes.append(f"(0) first call in this process (numba cache load or compile): {fmt_s(t_compile)}.")
    if d.times:
        floor = [f"{r.case.split()[0]} {r.median / d.median:.0f}x" for r in (by["(a1)"], by["(a2)"], b)
                 if r.times]
        if floor:
            notes.append("the peers against (d) (median / (d)'s median): " + ", ".join(floor) + ".")
    notes += [f"{v.key}: {v.description}." for v in P.VARIANT_LIST]
    if by["(b)"].times:
        st = {}
        P.run_solve_ivp(sp, stats=st)
        notes.append(f"(b) RK45 needs {st['nfev'] / st['calls']:.1f} right-hand-side evaluations per "
                     f"sample (the RK4 variants: 4 x {sp.substeps} = {4 * sp.substeps}); its cost per "
                     f"sample is mostly solve_ivp's own per-call work.")
    return rows, notes, all_ok, res


TARGETS = (("ideal", "ideal", 1.2), ("koala-lab", "koala", 1.3))


def round_robin_cpu(jobs: dict, rounds: int, echo):
    """round_robin with each repetition timed twice: wall time (perf_counter) and this thread's
    CPU time (thread_time), which a machine shared with other work disturbs far less."""
    names = list(jobs)
    wall = {n: [] for n in names}
    cpu = {n: [] for n in names}
    for r in range(rounds):
        order = names[r % len(names):] + names[:r % len(names)]
        for n in order:
            gc.collect()
            c0 = time.thread_time()
            t0 = time.perf_counter()
            jobs[n]()
            wall[n].append(time.perf_counter() - t0)
            cpu[n].append(time.thread_time() - c0)
        echo(f"  round {r + 1}/{rounds}: " + ", ".join(f"{n} {fmt_s(wall[n][-1])}" for n in names))
    return wall, cpu


def targets_section(cfg_koala, rounds: int, inner: int, echo):
    """Issue 7's one-run targets: `simulate(record=False)` against the lean hand-written kernel of
    the same loop, (a) on the ideal plant and (b) on koala-lab, the four alternating in one
    round-robin. One repetition times `inner` consecutive calls (a 1-ms call timed alone is mostly
    timer and scheduler noise) and counts their mean. Returns (rows, notes, all agree, lean (b)'s
    median per run)."""
    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.simulate import simulate

    rows, notes, ok = [], [], True
    jobs, subjects = {}, {}
    for scenario, kind, _ in TARGETS:
        cfg = cfg_koala if kind == "koala" else paper_experiment(
            "ismc", "ideal", t_end=cfg_koala.end_time, transient_s=cfg_koala.transient_s)
        letter = "a" if kind == "ideal" else "b"
        try:
            lean = LN.Lean(cfg, kind)
        except LN.LeanUnsupported as exc:  # the scenario was tuned beyond the lean kernel's loop
            notes.append(f"lean ({letter}) not timed: {exc} (extend benchmarks/lean.py)")
            continue
        t_first, _ = timed(lean.run)
        res = simulate(cfg, record=True)
        try:
            agree = LN.check_agreement(lean, res)
        except AssertionError as exc:
            ok = False
            notes.append(f"lean ({'a' if kind == 'ideal' else 'b'}) DISAGREES with simulate, not timed: {exc}")
            continue
        notes.append(f"lean ({letter}) {scenario}: agrees with simulate ("
                     + ("bit-identical error trajectory and metrics" if agree["bit_identical"] else
                        f"max |d e_k| {agree['max_abs_error_diff_m']:.2g} m, error metrics "
                        f"{agree['max_metric_diff_m']:.2g} m") + f", <= {LN.AGREEMENT_M:g} m required); "
                     f"first call (numba compile or cache load) {fmt_s(t_first)}.")
        subjects[kind] = (scenario, cfg, letter)
        jobs[f"{kind}/ismc"] = (lambda cfg=cfg: [simulate(cfg, record=False) for _ in range(inner)])
        jobs[f"{kind}/lean"] = (lambda lean=lean: [lean.run() for _ in range(inner)])
    times, cpu = round_robin_cpu(jobs, rounds, echo)
    lean_b = None
    for scenario, kind, target in TARGETS:
        if kind not in subjects:
            continue
        _, cfg, letter = subjects[kind]
        ti = [x / inner for x in times[f"{kind}/ismc"]]
        tl = [x / inner for x in times[f"{kind}/lean"]]
        ri = Row("targets", f"{scenario}: ismc simulate(record=False)", ti)
        rl = Row("targets", f"{scenario}: lean hand kernel ({letter})", tl)
        ri.cpu = [x / inner for x in cpu[f"{kind}/ismc"]]
        rl.cpu = [x / inner for x in cpu[f"{kind}/lean"]]
        ratio = ri.median / rl.median
        cpu_ratio = statistics.median(ri.cpu) / statistics.median(rl.cpu)
        ri.ratio = fmt_ratio(ratio)
        rl.ratio = "1x"
        ri.target = f"<= {target:g}x ({letter})"
        ri.verdict = verdict(ratio <= target, True)
        n = cfg.n_samples
        ri.note = (f"{fmt_s(ri.median / n)}/sample; ratio = ismc median / lean ({letter}) median; CPU time "
                   f"{fmt_s(statistics.median(ri.cpu))}, ratio {cpu_ratio:.2f}x")
        rl.note = f"{fmt_s(rl.median / n)}/sample; the floor; CPU time {fmt_s(statistics.median(rl.cpu))}"
        rows += [ri, rl]
        if kind == "koala":
            lean_b = rl.median
    notes.append(f"targets: each repetition times {inner} consecutive calls and counts their mean; "
                 f"{rounds} repetitions per case, the four cases alternating (round-robin). The ideal "
                 f"run is paper_experiment('ismc', 'ideal') on the same horizon.")
    return rows, notes, ok, lean_b


def verdict(ok, measured) -> str:
    if not measured:
        return "n/a"
    return "pass" if ok else "FAIL"


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def batch_section(cfg, res, sizes, rounds: int, echo, floor_per_run=None):
    """ms per run and runs per second through ismc's batch engine, N identical runs."""
    notes = []
    try:
        from ismc.simulation.batch import simulate_batch

        def run(n):
            return np.asarray(simulate_batch([cfg] * n, record=None).metrics)
        api = "ismc.simulation.batch.simulate_batch(configs, record=None)"
    except ImportError:
        from ismc.simulation import layout as L
        from ismc.simulation.kernel import batch_kernel
        from ismc.simulation.metrics import N_METRICS
        from ismc.simulation.simulate import kernel_seed, pack

        def run(n):
            packs = [pack(c) for c in [cfg] * n]
            substeps, ticks = cfg.timing
            metrics = np.zeros((n, N_METRICS))
            batch_kernel(np.stack([p[0] for p in packs]), np.stack([p[1] for p in packs]),
                         packs[0][2], np.stack([p[3] for p in packs]), np.stack([p[4] for p in packs]),
                         cfg.n_samples, substeps, ticks,
                         np.array([kernel_seed(c.seed) for c in [cfg] * n], dtype=np.int64),
                         cfg.transient_s, cfg.max_error, np.full(n, -1, dtype=np.int64),
                         np.empty((1, 1, L.N_REC)), metrics, np.zeros(n, dtype=np.int64),
                         np.zeros(n, dtype=np.int64))
            return metrics
        api = "ismc.simulation.kernel.batch_kernel (fallback: simulate_batch not available)"
    from ismc.simulation.metrics import METRIC_NAMES

    single = np.array([res.kernel_metrics[k] for k in METRIC_NAMES])
    t_first, _ = timed(lambda: run(2))
    bad = []

    def job(n):
        def f():
            m = run(n)
            if not np.array_equal(m, np.broadcast_to(single, m.shape), equal_nan=True):
                bad.append(n)
        return f

    jobs = {n: job(n) for n in sizes}
    # the floor of the largest batch: the lean hand-written batch kernel (prange over runs), the
    # same configs, its parameter rows built from them inside the timing as ismc packs its own
    n_max = max(sizes)
    lean_bad = []
    try:
        lean_single = np.array(list(LN.Lean(cfg, "koala").run()[0].values()))
    except LN.LeanUnsupported as exc:
        lean_single = None
        notes.append(f"lean batch not timed: {exc}")
    if lean_single is not None:
        LN.run_batch(LN.batch_params([cfg] * 2))  # compile or load

        def lean_job():
            m, _, _ = LN.run_batch(LN.batch_params([cfg] * n_max))
            if not np.array_equal(m, np.broadcast_to(lean_single, m.shape), equal_nan=True):
                lean_bad.append(n_max)
        jobs["lean"] = lean_job
    # CPU time of the whole process (all threads) of the largest batches: with the wall time it
    # says how many cores the batch actually got on a shared machine
    proc_cpu = {n_max: [], "lean": []}

    def with_cpu(name, f):
        def g():
            c0 = time.process_time()
            f()
            proc_cpu[name].append(time.process_time() - c0)
        return g
    jobs[n_max] = with_cpu(n_max, jobs[n_max])
    if "lean" in jobs:
        jobs["lean"] = with_cpu("lean", jobs["lean"])
    one_thread = max(sizes) >= 1000
    if one_thread:  # how the batch scales with threads: the same N = 1000 on one numba thread
        import numba

        def serial():
            threads = numba.get_num_threads()
            numba.set_num_threads(1)
            try:
                job(1000)()
            finally:
                numba.set_num_threads(threads)
        jobs["1000/1"] = serial
    times = round_robin(jobs, {n: rounds for n in jobs}, rounds, echo)
    rows = []
    t_single = None
    for n in sizes:
        row = Row("batch", f"ismc batch, N = {n}", times[n])
        per = row.median / n
        t_single = per if n == 1 else t_single
        row.ratio = fmt_ratio(per / t_single) if t_single else ""
        row.note = f"{fmt_s(per)}/run, {1.0 / per:,.0f} runs/s"
        if n == 10000:
            if floor_per_run:
                cores = usable_cores()
                notes.append(f"perfect scaling of the lean kernel (b) for N = 10 000 here: 10 000 x "
                             f"{fmt_s(floor_per_run)} / {cores} usable core(s) = "
                             f"{fmt_s(10000 * floor_per_run / cores)}.")
            row.target = "<= 10 s"
            row.verdict = verdict(row.median <= 10.0, True)
        rows.append(row)
    if "lean" not in times:
        rows.append(Row("batch", f"lean hand batch kernel (b), N = {n_max} (the floor)", note="not timed"))
        return rows, notes, not bad
    lean_row = Row("batch", f"lean hand batch kernel (b), N = {n_max} (the floor)", times["lean"])
    per = lean_row.median / n_max
    lean_row.ratio = fmt_ratio(per / t_single) if t_single else ""
    ismc_max = statistics.median(times[n_max])
    lean_row.note = (f"{fmt_s(per)}/run, {1.0 / per:,.0f} runs/s; ismc's batch is "
                     f"{ismc_max / lean_row.median:.2f}x this; every run's metrics equal lean (b)'s single run"
                     + (" -- FAILED" if lean_bad else ""))
    cores_got = {k: statistics.median(proc_cpu[k]) / statistics.median(times[k]) for k in proc_cpu}
    notes.append(f"batch N = {n_max}: process CPU time (all threads) {fmt_s(statistics.median(proc_cpu[n_max]))} "
                 f"for ismc, {fmt_s(statistics.median(proc_cpu['lean']))} for the lean kernel, i.e. "
                 f"{cores_got[n_max]:.2f} and {cores_got['lean']:.2f} cores' worth of CPU on average out of "
                 f"{usable_cores()} (the rest went to other processes); at {usable_cores()} full cores the ismc "
                 f"batch would take about {fmt_s(statistics.median(proc_cpu[n_max]) / usable_cores())}, the lean one "
                 f"{fmt_s(statistics.median(proc_cpu['lean']) / usable_cores())}.")
    if n_max == 10000:
        lean_row.target = "<= 10 s"
        lean_row.verdict = verdict(lean_row.median <= 10.0, True)
    rows.append(lean_row)
    if one_thread:
        import numba

        row = Row("batch", "ismc batch, N = 1000, 1 numba thread", times["1000/1"])
        per = row.median / 1000
        row.ratio = fmt_ratio(per / t_single)
        par = statistics.median(times[1000]) / 1000
        row.note = (f"{fmt_s(per)}/run, {1.0 / per:,.0f} runs/s; {numba.get_num_threads()} threads "
                    f"are {per / par:.2f}x faster")
        rows.append(row)
    notes.append(f"batch: {api}; 'vs ismc' is ms/run against N = 1; every run's metrics were checked "
                 f"to equal the single run's bit for bit"
                 + (f" -- FAILED for N = {sorted(set(bad))}" if bad else "")
                 + f"; first batch call (compile or cache load) {fmt_s(t_first)}.")
    return rows, notes, not bad and not lean_bad


def subprocess_time(args, env_cache: str | None, cwd) -> tuple[float, str]:
    """(wall time [s] of a child process, '' or the reason it failed). env_cache: NUMBA_CACHE_DIR
    for the child (None: inherit this environment)."""
    env = dict(os.environ)
    if env_cache is not None:
        env["NUMBA_CACHE_DIR"] = env_cache
    t0 = time.perf_counter()
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode == 0:
        return dt, ""
    tail = (proc.stderr or proc.stdout).strip().splitlines()
    return dt, f"exit {proc.returncode}" + (f": {tail[-1]}" if tail else "")


def reproduce_available() -> tuple[bool, str]:
    cli = Path(sys.executable).with_name("ismc")
    if not cli.exists():
        return False, f"no {cli}"
    if importlib.util.find_spec("ismc.experiments.reproduce") is None:
        return False, "ismc.experiments.reproduce not present"
    helptext = subprocess.run([str(cli), "--help"], capture_output=True, text=True).stdout
    if "reproduce" not in helptext:
        return False, "the ismc CLI has no reproduce command"
    return True, str(cli)


def startup_section(rounds: int, smoke: bool, echo):
    """Fresh processes: the first result, and `ismc reproduce`, with a cold and a warm numba cache."""
    rows, notes = [], []
    py = sys.executable
    first = [py, "-c", FIRST_RESULT_CODE]
    base = [py, "-c", "import ismc.simulation.simulate"]
    tmp = Path(tempfile.mkdtemp(prefix="ismc-bench-"))
    try:
        if smoke:
            dt, err = subprocess_time(first, None, ROOT)
            rows.append(Row("start-up", "fresh process to first result, this environment's cache",
                            [dt], note=err or "warm (the cache this process filled)"))
            return rows, notes, not err
        interp = [subprocess_time([py, "-c", "pass"], None, ROOT)[0] for _ in range(3)]
        cold, warm, errs = [], [], []
        rep_ok, where = reproduce_available()
        rcold, rwarm = [], []
        for r in range(rounds):
            cache = str(tmp / f"cache{r}")
            dt, err = subprocess_time(first, cache, ROOT)
            cold.append(dt)
            errs += [err] if err else []
            dt, err = subprocess_time(first, cache, ROOT)
            warm.append(dt)
            errs += [err] if err else []
            echo(f"  round {r + 1}/{rounds}: first result cold {fmt_s(cold[-1])}, warm {fmt_s(warm[-1])}")
        if rep_ok:
            n_rep = rounds
            for r in range(n_rep):
                cache = str(tmp / f"rcache{r}")
                dt, err = subprocess_time([where, "reproduce", "--out", str(tmp / f"out{r}c")], cache, ROOT)
                rcold.append(dt)
                errs += [f"reproduce: {err}"] if err else []
                dt, err = subprocess_time([where, "reproduce", "--out", str(tmp / f"out{r}w")], cache, ROOT)
                rwarm.append(dt)
                errs += [f"reproduce: {err}"] if err else []
                echo(f"  round {r + 1}/{n_rep}: reproduce cold {fmt_s(rcold[-1])}, warm {fmt_s(rwarm[-1])}")
                if rcold[-1] > LONG_VARIANT_S and r + 1 >= 2:
                    notes.append(f"ismc reproduce is slow: timed {r + 1} round(s) only.")
                    break
        rows.append(Row("start-up", "fresh process to first result, cold numba cache", cold,
                        note="python -c 'simulate(paper cfg)', NUMBA_CACHE_DIR = a new empty dir"))
        rows.append(Row("start-up", "fresh process to first result, warm numba cache", warm,
                        note=f"the same dir again; bare interpreter start {fmt_s(statistics.median(interp))}"))
        if rep_ok:
            rows.append(Row("start-up", "ismc reproduce --out DIR, cold numba cache", rcold,
                            note="end to end (runs, stores, figures, report)", target="<= 60 s",
                            verdict=verdict(statistics.median(rcold) <= 60.0, True)))
            rows.append(Row("start-up", "ismc reproduce --out DIR, warm numba cache", rwarm,
                            note="the same cache dir again", target="<= 10 s",
                            verdict=verdict(statistics.median(rwarm) <= 10.0, True)))
        else:
            rows.append(Row("start-up", "ismc reproduce", note=f"not timed: {where}",
                            target="<= 10 s warm, 60 s cold", verdict="n/a"))
        notes.append("start-up: wall time of the child process seen from this one; 'cold' empties only "
                     "numba's cache (other caches, e.g. matplotlib's font list, stay as they are).")
        for e in sorted(set(errs)):
            notes.append(f"start-up subprocess failed: {e}")
        return rows, notes, not errs
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------- the table

def render(head: list[str], scenario: str, rows: list[Row], notes: list[str]) -> str:
    cols = ("case", "reps", "median", "min", "max", "ratio", "target", "", "notes")
    table = []
    for r in rows:
        t = r.times
        table.append((r.case, str(len(t)) if t else "-", fmt_s(r.median) if t else "-",
                      fmt_s(min(t)) if t else "-", fmt_s(max(t)) if t else "-", r.ratio, r.target,
                      r.verdict, r.note))
    widths = [max(len(c), *(len(x[i]) for x in table)) for i, c in enumerate(cols)]
    widths[-1] = 0
    def line(cells):
        out = []
        for i, (c, w) in enumerate(zip(cells, widths)):
            out.append(c.ljust(w) if i in (0, 6, 7, 8) else c.rjust(w))
        return "  ".join(out).rstrip()
    lines = head + [scenario, "", line(cols), line(["-" * w if w else "-----" for w in widths])]
    section = None
    for r, cells in zip(rows, table):
        if section is not None and r.section != section:
            lines.append("")
        section = r.section
        lines.append(line(cells))
    lines.append("")
    lines += [f"- {n}" for n in notes]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true",
                    help="CI version: 2-s horizon, 1 repetition, N in (1, 10), no cold subprocesses")
    ap.add_argument("--rounds", type=int, default=7, help="round-robin rounds for one run (default 7)")
    ap.add_argument("--batch-rounds", type=int, default=3, help="rounds for the batches (default 3)")
    ap.add_argument("--startup-rounds", type=int, default=3, help="rounds of fresh processes (default 3)")
    ap.add_argument("--target-rounds", type=int, default=15,
                    help="round-robin rounds for issue 7's one-run targets (default 15)")
    ap.add_argument("--target-calls", type=int, default=20,
                    help="consecutive calls timed per repetition of a target (default 20)")
    ap.add_argument("--quiet", action="store_true", help="print only the table")
    args = ap.parse_args(argv)
    echo = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))

    from ismc.experiments.scenarios import paper_experiment

    cfg = paper_experiment("ismc", "koala-lab")
    rounds, brounds, srounds, sizes = args.rounds, args.batch_rounds, args.startup_rounds, BATCH_SIZES
    trounds, inner = args.target_rounds, args.target_calls
    if args.smoke:
        cfg = cfg.replace(t_end=2.0, transient_s=1.0)
        rounds = brounds = srounds = trounds = inner = 1
        sizes = SMOKE_BATCH_SIZES
    try:
        sp = P.spec_from_config(cfg)
    except P.UnsupportedScenario as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    pl, law = cfg.plant, cfg.controller.law
    scenario = (
        f"subject   paper_experiment('ismc', 'koala-lab'){' with t_end = 2 s, transient_s = 1 s' if args.smoke else ''}: "
        f"{cfg.end_time:g} s eight, Ts = {cfg.ts:g} s, {sp.n_samples} samples x {sp.substeps} RK4 substeps; "
        f"ISMC {law.switching} (M = {law.gain:g}), controller limit {cfg.controller.torque_limit:g} N m; "
        f"plant: lag {pl.actuator.lag:g} s, limit {pl.actuator.torque_limit:g} N m, envelope "
        f"{pl.actuator.stall_torque:g} N m / {pl.actuator.no_load_speed:g} rad/s, Coulomb "
        f"{pl.friction.coulomb_right:g}/{pl.friction.coulomb_left:g} N m, {pl.sensors.encoder_ppr} ppr, "
        f"delay {pl.link.delay_samples} sample(s), command latency {sp.latency * 1e3:g} ms\n"
        f"method    round-robin: {rounds} round(s) for one run, {brounds} for batches, {srounds} for "
        f"start-up; median, min, max of wall time (time.perf_counter); 'ratio' = median / the lean kernel's median "
        f"(targets), / ismc's (0) median (one run), ms per run / N = 1's (batch)")
    head = header_lines(args.smoke)
    echo("\n".join(head))
    echo("one run: agreement checks, then timing")
    rows, notes, ok1, res = single_run_section(cfg, sp, rounds, echo)
    msg = P.mixed_timebase_error(sp)
    notes.append("python-control refuses a continuous plant with a discrete (dt = Ts) controller in one "
                 f"interconnect: {msg!r} (checked by this run), hence (a2)." if msg else
                 "python-control ACCEPTED a continuous plant with a discrete controller in one interconnect "
                 "(this benchmark assumed it refuses: revisit (a2)).")
    notes.append("targets: ismc within 2x of (d); (b) and (a1, a2) at least 100x and 200x slower than "
                 "ismc per sample (equal horizons, so per run is per sample); 10 000 runs in 10 s; "
                 "`ismc reproduce` in 10 s warm and 60 s cold.")
    echo("issue 7 targets: simulate(record=False) against the lean hand-written kernels")
    trows, tnotes, ok4, lean_b = targets_section(cfg, trounds, inner, echo)
    echo("batches")
    brows, bnotes, ok2 = batch_section(cfg, res, sizes, brounds, echo, lean_b)
    echo("start-up (fresh processes)")
    srows, snotes, ok3 = startup_section(srounds, args.smoke, echo)
    if args.smoke:  # a 2-s horizon says nothing about the targets
        for r in trows + rows + brows + srows:
            r.verdict = "-" if r.verdict else ""
    snotes.append(f"load average at the end: {load_average()} (1/5/15 min); the benchmark is only "
                  f"meaningful on an otherwise idle machine.")
    print(render(head, scenario, trows + rows + brows + srows, tnotes + notes + bnotes + snotes))
    print()
    print(targets_summary(trows, brows, args.smoke))
    return 0 if (ok1 and ok2 and ok3 and ok4) else 1


def targets_summary(trows, brows, smoke: bool) -> str:
    """Issue 7's table: each measured ratio or time beside its target, PASS/FAIL, and the floor."""
    by = {r.case: r for r in trows + brows}
    lines = ["issue 7 targets (ratios of medians in this process)" + (" -- SMOKE: not meaningful" if smoke else ""),
             "", f"{'target':<52} {'measured':>10}  {'floor (lean)':>14}  verdict  {'CPU-time ratio':>14}"]
    for scenario, kind, target in TARGETS:
        letter = "a" if kind == "ideal" else "b"
        ri = by.get(f"{scenario}: ismc simulate(record=False)")
        rl = by.get(f"{scenario}: lean hand kernel ({letter})")
        label = f"{scenario}: simulate(record=False) <= {target:g}x lean ({letter})"
        if ri is None or rl is None or not ri.times:
            lines.append(f"{label:<52} {'-':>10}  {'-':>14}  n/a")
            continue
        cr = statistics.median(ri.cpu) / statistics.median(rl.cpu) if ri.cpu and rl.cpu else float("nan")
        lines.append(f"{label:<52} {ri.median / rl.median:>9.2f}x  {fmt_s(rl.median):>14}  "
                     f"{'-' if smoke else ri.verdict.upper():<7}  {cr:>13.2f}x")
    big = [r for r in brows if r.case.startswith("ismc batch, N = ") and r.case.endswith("0000")]
    floor = [r for r in brows if r.case.startswith("lean hand batch kernel")]
    label = "koala-lab: simulate_batch of 10 000 runs <= 10 s"
    if big:
        lines.append(f"{label:<52} {fmt_s(big[0].median):>10}  {fmt_s(floor[0].median) if floor else '-':>14}  "
                     f"{'-' if smoke else big[0].verdict.upper()}")
    else:
        lines.append(f"{label:<52} {'-':>10}  {fmt_s(floor[0].median) if floor else '-':>14}  "
                     f"n/a (N = {floor[0].case.split('N = ')[1].split()[0] if floor else '?'} in this run)")
    lines += ["", "measured: ratio of wall-time medians (the target's measure), or the median wall time; "
              "floor: the lean kernel's median wall time; CPU-time ratio: the same ratio on this thread's "
              "CPU time (time.thread_time), nearly immune to other processes on a shared machine."]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
