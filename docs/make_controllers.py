"""docs/controllers.md, regenerated: `python docs/make_controllers.py [--out DIR]`.

Runs `ismc compare`'s default comparison (every registered law on the judging campaign of
issue 8: koala-lab, mass 2.52-5.04 kg, Coulomb 0-0.1 N m, lag 0-50 ms, command latency 0-20 ms,
1000 runs, seed 11), writes compare.json and compare.html to DIR (default out/compare, not
committed: the json holds every run), and writes docs/controllers.md: the table, the targets
checked against it, and one paragraph per law. Each paragraph starts with what the numbers say
(generated) and goes on with why (written in `WHY` below, from the law's design and from the
measurements; a law registered without a text here gets its module's first docstring line and
a note that its analysis is still to be written).
"""
from __future__ import annotations

import argparse
import importlib
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ismc.control import registry
from ismc.simulation.kernel.specialize import cold_cache_env
from ismc.experiments.compare import CompareSpec, run_comparison, table_rows, write_outputs

DOC = Path(__file__).parent / "controllers.md"
#: Laws outside the sliding-mode family (the divergence target is for the others).
NOT_SLIDING = {"pid", "kanayama", "backstepping"}
TARGET_P95_M = 0.010
TARGET_TV_RATIO = 2.0
TARGET_WALL_S = 180.0

WHY = {
    "pid": (
        "The paper's nominal law on the linearized output (kp = 9.17, ki = 0.72, kd = 10.59). Its "
        "error after the transient is almost exactly proportional to the Coulomb friction "
        "(correlation +1.00 over the campaign): the friction is a nearly constant deceleration "
        "along the eight (the wheels never reverse), and the integral action that would remove it "
        "acts through the slow root near -0.08 1/s (NOTES.md item 6), too slow to finish within "
        "80 s. Mass, lag and latency barely matter to it: it is the reference every robust law "
        "has to beat."),
    "ismc": (
        "The paper's ISMC with our boundary layer (c1 = 1, c2 = 1, M = 1 m/s^2, phi = 0.3 m/s). Where "
        "the matched disturbance stays under M it holds the ideal loop: the median run is near "
        "1 cm. Its p95 is the PID's because, above about 0.07 N m of Coulomb friction per wheel, "
        "the disturbance at the output exceeds M, the sliding mode is lost and the error climbs "
        "back to what the PID alone leaves (the median over the top fifth of friction is ~14 cm, "
        "over the bottom fifth 0.4 cm). Its torque total variation grows with the lag (median "
        "~3 N m under 10 ms of lag, ~90 N m over 40 ms): a lagged actuator turns the boundary "
        "layer's high gain into chatter."),
    "ismc-sign": (
        "The paper's literal sign() law. At Ts = 0.05 s the sampled sign() chatters on every run "
        "(a median torque total variation two orders of magnitude over the PID's, and ~900 N m on "
        "the nominal plant), and, with the same M = 1, it loses the sliding mode at the same "
        "friction level as the boundary-layer ISMC: it misses both targets, as NOTES.md item 8 "
        "predicts."),
    "ismc-reset": (
        "The paper's ISMC with the saturation-aware reset: mu is re-initialized so that s = 0 at the "
        "sample after every saturated one. On koala-lab it shortens the sliding variable's recovery "
        "after the saturated start from 8.8 s to 2.3 s (|s| peaks at 0.9 m/s instead of 5 m/s), but "
        "it does not move the after-transient error: what the campaign's p95 measures is the loss of "
        "the sliding mode under large friction (M = 1 is too small), which a reset cannot cure."),
    "super-twisting": (
        "Levant's super-twisting on the ISMC's sliding variable, gains from Levant's rule for the "
        "declared disturbance-rate bound (k1 = 2.19, k2 = 2.34). It is continuous in theory, but "
        "sampled at Ts = 0.05 s behind the torque lag and the latency, its square-root term has an "
        "unbounded gain near s = 0 and the loop delay turns it into a limit cycle: the command "
        "chatters (torque total variation two orders over the PID's on koala-lab) and the tracking "
        "is no better than the PID's. An implicit (discretized) super-twisting is the likely fix."),
    "adaptive-ismc": (
        "The ISMC with Plestan et al.'s adaptive gain: M grows while |s| is outside its band and "
        "decays inside, bounded in [1.30, 3.22] m/s^2 by the design rule (the upper bound is the "
        "largest loop gain the sampled loop admits with the paper's PID). It reaches about the top "
        "gain on the rough runs, so its p95 (~2.3 cm) is a sevenfold improvement on the ISMC's, but "
        "the admissible gain is capped by the paper's PID (kd = 10.6 1/s), which is already lightly "
        "damped at the corner of 2.52 kg, 50 ms of lag and 20 ms of latency: not enough to follow a "
        "2.6 m/s^2 friction force that turns with the heading to within 1 cm."),
    "discrete-ismc": (
        "A discrete-time integral sliding mode (Abidi, Xu & Yu 2007): a one-step-delayed disturbance "
        "estimate, low-passed (alpha = 0.04), cancelled at the next sample, with the sliding pole "
        "rho = 0.96 - both from the design rule. Its error band is O(Ts^2) (slope 1.99 in the test), "
        "it never diverges and its torque total variation stays close to the PID's. On the paper's "
        "PID it keeps that PID's slow root near -0.08 1/s: the saturated start's error is still "
        "decaying after 40 s, which is most of its p95 of ~1.7 cm."),
    "discrete-ismc-fast": (
        "The same discrete ISMC on a nominal loop designed for the declared bounds instead of the "
        "paper's PID: a triple real pole at -a, a = 2.557 1/s from the rule 'the fastest pole whose "
        "sampled loop keeps a damping of at least 0.05 at every corner of the bounds' "
        "(kp = 19.6, ki = 16.7, kd = 7.67). The faster nominal loop removes the slow tail that "
        "limits every law on the paper's PID, while the corner damping keeps lag and latency from "
        "making it ring; the sliding gains are the rule's, unchanged. It is the law that meets the "
        "targets: p95 under 1 cm, no divergence, and a torque total variation near the PID's."),
    "kanayama": (
        "Kanayama et al. 1990 on the posture of the output's zero dynamics, through an analytic "
        "velocity loop (kx = 2 1/s, ky = 64 1/m^2, ktheta = 16 1/m, kv = 10 1/s: three poles at "
        "-2 1/s at the eight's RMS speed of 0.25 m/s). It converges exactly on the nominal plant "
        "(no error after the transient), and it never diverges. On the campaign its error is "
        "again proportional to the friction (correlation +1.00): there is no integral action, so "
        "a constant deceleration d leaves an along-track error of d / (kv kx) = d / 20 1/s^2, "
        "which for 0.1 N m per wheel (1.33 m/s^2 at the nominal mass) is 6.6 cm, the median "
        "measured over the top fifth of friction. Lag and latency cost it little. Without an "
        "integrator it has nothing to wind up, so the saturated start costs it nothing but the "
        "time the 0.3 N m takes."),
    "backstepping": (
        "Fierro & Lewis 1997: the same kinematic law and velocity loop plus the Lyapunov cross "
        "terms (kc = 16 1/s^2 along the track, critically damping the (e_x, eps_v) pair at "
        "-6 1/s; kc_theta = 0.5 1/s^2 on the heading, the smallest round value that keeps the "
        "proof, since the heading cross term slows the lateral mode). The along-track position "
        "gain rises from kv kx = 20 to kv kx + kc = 36 1/s^2, so the friction-induced error "
        "falls by the ratio 20/36 (3.7 cm predicted and 3.65 cm measured over the top fifth of "
        "friction) and the whole distribution moves down by about that factor. Its p95 is about "
        "a quarter of the PID's and of the ISMC's, its worst run under 6 cm, with a torque total "
        "variation close to the PID's; but it is still a proportional law: it misses the 1 cm target for the "
        "same reason as Kanayama's, and only an integral or a switching term (the sliding-mode "
        "laws) removes a constant disturbance."),
}


def _cm(x) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return "inf" if math.isinf(x) else f"{100 * x:.2f} cm"


def _first_line(name: str) -> str:
    doc = importlib.import_module(registry.module_named(name).__name__).__doc__ or ""
    return doc.strip().splitlines()[0] if doc.strip() else name


def cold_wall_s(out: str) -> float:
    """Wall time of `ismc compare` (the defaults) in a fresh process with empty numba and kernel
    cache directories, as on a fresh clone: every kernel compiled on the way [s]."""
    with tempfile.TemporaryDirectory() as tmp:
        env = cold_cache_env(tmp)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "ismc", "compare", "--out", os.path.join(tmp, "out"),
                        "--no-progress"], env=env, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def markdown(result: dict, cold: float | None = None) -> str:
    spec = result["spec"]
    rows = {(r["law"], r["kind"]): r for r in result["rows"]}
    laws = spec["laws"]
    header, cells = table_rows(result)
    table = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    table += ["| " + " | ".join(c) + " |" for c in cells]
    varied = ", ".join(f"{n} {lo:g}-{hi:g}" for n, (lo, hi) in spec["ranges"].items())
    wall = result["wall_s"]["total"]
    worst = max(wall, cold) if cold is not None else wall
    load = result["machine"]["load_average_1min_at_start"]
    cpus = result["machine"]["cpus"] or 1
    pid_tv = rows[("pid", "koala-lab")]["torque_total_variation"] if ("pid", "koala-lab") in rows else math.nan
    camp = {n: rows[(n, "campaign")] for n in laws}
    best = min(laws, key=lambda n: camp[n]["error_p95_m"])
    best_ratio = rows[(best, "koala-lab")]["torque_total_variation"] / pid_tv
    meets = [n for n in laws if camp[n]["error_p95_m"] <= TARGET_P95_M
             and rows[(n, "koala-lab")]["torque_total_variation"] <= TARGET_TV_RATIO * pid_tv]
    sliding = [n for n in laws if n not in NOT_SLIDING]
    diverging = [f"{n} ({camp[n]['diverged']})" for n in sliding if camp[n]["diverged"]]
    out = [
        "# Controllers: what each law achieves",
        "",
        "Regenerated by `python docs/make_controllers.py` (which runs `ismc compare` with its "
        "defaults); do not edit by hand. Every law ran the same "
        f"{spec['runs']} draws (seed {spec['seed']}) of {varied} on {spec['scenario']}, the paper's "
        f"{spec['reference']} from q(0) = (0, 0, 0) for {spec['t_end']:g} s at Ts = {spec['ts']:g} s. "
        f"Errors are the max of the output error |e| over t >= {spec['transient_s']:g} s; a run that "
        "did not end \"ok\" (diverged, runaway, non-finite) counts as an infinite error. Campaign rows: "
        "p50 / p95 / max over the runs, the number of runs not ok, and the medians of the torque "
        "total variation (both wheels, N m), the motor energy and the peak torque. The nominal "
        "(ideal plant) and koala-lab rows are single runs of each law.",
        "",
        *table,
        "",
        f"`ismc compare` took {wall:.0f} s of wall time and {result['cpu_s']:.0f} s of CPU for the "
        f"{len(laws)} laws on this machine ({result['machine']['cpus']} cores, 1-minute load average "
        f"{result['machine']['load_average_1min_at_start']:.1f} at the start: the wall time is the CPU "
        "time stretched by whatever else runs), in the process that regenerated this page "
        f"(ismc {result['provenance']['ismc']}, commit {result['provenance']['git_commit'][:12]}, "
        f"numba {result['provenance']['numba']})"
        + (f"; from empty numba and kernel caches, as on a fresh clone (a fresh process compiling "
           f"every kernel, the missing ones in parallel on all cores): {cold:.0f} s." if cold is not None
           else "."),
        "",
        "## The targets of issue 8",
        "",
        f"- Zero divergences for every sliding-mode law ({', '.join(sliding)}): "
        + ("met." if not diverging else f"missed: {', '.join(diverging)}."),
        f"- The best law's p95 <= 1.0 cm with a koala-lab torque TV <= 2x the PID's "
        f"({pid_tv:.3g} N m): the best p95 is {best}'s, {_cm(camp[best]['error_p95_m'])}, at "
        f"{best_ratio:.2f}x the PID's TV: " + ("met" if best in meets else "missed")
        + (f"; laws meeting both: {', '.join(meets)}." if meets else "; no law meets both."),
        f"- `ismc compare` on that campaign within {TARGET_WALL_S:.0f} s: {worst:.0f} s of wall time"
        + (" from empty caches" if cold is not None else "") + ", "
        + ("met" if worst <= TARGET_WALL_S else "missed") + (
            f" (on a shared machine: load average {load:.1f} on {cpus} cores at the start; the "
            f"comparison itself used {result['cpu_s']:.0f} s of CPU)." if load > cpus else "."),
        "",
        "## On a floor nobody measured",
        "",
        "The same laws on koala-lab-traction's campaign (mu 0.15-0.9, the middle wheels' load share "
        "0.33-0.5, mass and Coulomb friction as above), the controller told nothing of the floor, with "
        "traction control off and on: [traction.md, Campaign](traction.md#campaign), regenerated by "
        "`python docs/make_traction.py --only laws`.",
        "",
        "## Each law",
        "",
    ]
    for n in laws:
        c, nom, lab = camp[n], rows[(n, "nominal")], rows[(n, "koala-lab")]
        facts = (f"Campaign: p50 {_cm(c['error_p50_m'])}, p95 {_cm(c['error_p95_m'])}, max "
                 f"{_cm(c['error_max_m'])}, {c['diverged']} of {c['runs']} runs not ok; median torque "
                 f"TV {c['torque_total_variation']:.3g} N m. Nominal run {_cm(nom['error_max_m'])}; "
                 f"koala-lab run {_cm(lab['error_max_m'])} at a torque TV of "
                 f"{lab['torque_total_variation']:.3g} N m ({lab['torque_total_variation'] / pid_tv:.2f}x "
                 f"the PID's). p95 target (1 cm): "
                 + ("met." if c["error_p95_m"] <= TARGET_P95_M else "missed."))
        why = WHY.get(n) or (f"{_first_line(n)} (The analysis of why is still to be written in "
                             "docs/make_controllers.py: WHY.)")
        out += [f"### {n}", "", facts, "", why, ""]
    out += ["The per-run data and the distributions: `compare.json` and `compare.html` in the "
            "directory the script printed.", ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/compare", help="where compare.json and compare.html go")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the cold-cache timing (a second comparison in a fresh process, ~2.5 min)")
    args = ap.parse_args(argv)
    cold = None if args.no_cold else cold_wall_s(args.out)
    result = run_comparison(CompareSpec(), progress=lambda m: print(m, file=sys.stderr, flush=True),
                            command="python docs/make_controllers.py")
    paths = write_outputs(result, args.out)
    DOC.write_text(markdown(result, cold), encoding="utf-8")
    print(f"wrote {DOC}, {paths['json']} and {paths['html']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
