"""`ismc batch`: a Monte Carlo campaign around the paper's experiment, stored as it runs.

    ismc batch --runs 20000 --controller ismc --scenario koala-lab \\
        --vary mass=3.0:4.5 --vary coulomb=0:0.1 --seed 1 --out runs/mass-coulomb

builds a `CampaignSpec` (base `paper_experiment(controller, scenario)`, reference replaced by
--reference, length by --t-end), checks it and --out before any work (`campaign.prepare`:
one line on stderr and exit code 2 for a bad --vary, a directory holding another campaign or
foreign files without --overwrite, or a campaign that will not fit in memory or disk), prints
the size estimate, and runs it (`campaign.execute`) under a progress bar on stderr. DIR holds a
Parquet dataset (`ismc.io.dataset`): one part per finished chunk, one row per run (run, seed,
each varied parameter, every metric, status, samples_done), `_records/` with the time series of
runs 0..K-1 (--record K), and the manifest `_campaign.json` (spec, fingerprint, sessions).

Running the same command again resumes: only the missing runs are computed. SIGINT / SIGTERM
stop at the next chunk boundary with one line saying how many runs are stored; exit code 130 /
143. `--engine dask` runs the chunks on a Dask cluster (`--workers N` local processes, or
`--scheduler ADDRESS`), with the same results bit for bit.
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ismc.errors import ParameterError, as_flags
from ismc.simulation.layout import STATUS_CODES

PROG = "ismc batch"
SUMMARY_METRICS = ("max_error_m", "max_error_after_transient_m")
PERCENTILES = (5, 50, 95)


def add_floor_options(parser) -> None:
    """--torque-limit and --traction-control: what the controller knows of the floor, and whether
    it finds it out itself (`paper_experiment`'s torque_limit and traction_control). Shared by
    simulate, reproduce and batch."""
    from ismc.control.traction_control import MODES
    from ismc.experiments.scenarios import TORQUE_LIMITS

    parser.add_argument("--torque-limit", choices=TORQUE_LIMITS, default="traction",
                        help="keep each wheel within the floor's grip as the controller models it, or the "
                             "driver's limit alone: the controller told nothing of the floor (default: %(default)s)")
    parser.add_argument("--traction-control", choices=MODES, default="auto",
                        help="the controller's own slip detection, torque cut and bridged odometry "
                             "(docs/traction.md); auto: on when the controller is told nothing of the floor, "
                             "--torque-limit driver (default: %(default)s)")


def configure_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of `ismc batch` to `parser`."""
    from ismc.experiments.scenarios import SCENARIOS
    from ismc.references.options import add_reference_options
    from ismc.control.registry import law_names
    from ismc.experiments.parameters import PARAMETERS

    parser.description = ("Monte Carlo batch of the paper's experiment: vary plant parameters or "
                          "gains uniformly, run every draw, store one Parquet row per run.")
    parser.add_argument("--runs", type=int, required=True, metavar="N", help="number of runs")
    parser.add_argument("--controller", choices=law_names(), required=True,
                        help="the control law, by its registry name")
    parser.add_argument("--scenario", choices=tuple(SCENARIOS), default="koala-lab",
                        help="plant scenario (default: %(default)s)")
    add_reference_options(parser, default=None, default_text="the paper's eight")
    parser.add_argument("--vary", action="append", default=[], metavar="NAME=LO:HI",
                        help="draw NAME uniformly in [LO, HI] (NAME=V fixes it); repeatable. "
                             "Names: " + ", ".join(PARAMETERS) + ", or law.FIELD for any numeric "
                             "field of the law, dotted for a nested one (law.gain, law.pid.kp; a "
                             "wrong one lists the law's fields)")
    add_floor_options(parser)
    parser.add_argument("--seed", type=int, default=0, help="campaign seed (default: %(default)s)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    from ismc.checkmode import add_check
    add_check(parser)
    parser.add_argument("--t-end", type=float, default=None, metavar="S",
                        help="run length [s], a whole number of Ts (default: the experiment's 80 s)")
    parser.add_argument("--transient", type=float, default=None, metavar="S",
                        help="start of the after-transient window of the metrics [s], < --t-end "
                             "(default: 40 s, or half a run of up to 40 s)")
    parser.add_argument("--record", type=int, default=0, metavar="K",
                        help="keep the full time series of runs 0..K-1 in DIR/records.parquet")
    parser.add_argument("--chunk-size", type=int, default=None, metavar="N",
                        help="runs per chunk (one Parquet part each); default: sized from the "
                             "measured time per run so a chunk takes about 0.5 s")
    parser.add_argument("--engine", choices=("local", "dask"), default="local",
                        help="local: this process, numba threads; dask: chunks as Dask tasks "
                             "(default: %(default)s)")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="with --engine dask: start a local cluster of N worker processes "
                             "(default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --engine dask: use the running cluster at ADDRESS, e.g. "
                             "tcp://10.0.0.5:8786")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace what --out holds (another campaign, other files); without it "
                             "such a directory is refused and the same campaign is resumed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def parse_vary(text: str) -> tuple[str, tuple[float, float]]:
    """'name=lo:hi' (or 'name=v') -> (name, (lo, hi)). Syntax only; names and ranges are
    checked by ParameterSpace."""
    name, sep, rng = text.partition("=")
    name = name.strip()
    parts = rng.split(":")
    if not sep or not name or len(parts) not in (1, 2):
        raise ParameterError(f"--vary {text!r}: expected NAME=LO:HI (or NAME=VALUE), e.g. mass=3.0:4.5")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--vary {text!r}: LO and HI must be numbers, e.g. mass=3.0:4.5") from None
    lo, hi = values[0], values[-1]
    return name, (lo, hi)


def _ranges(items) -> dict[str, tuple[float, float]]:
    ranges: dict[str, tuple[float, float]] = {}
    for text in items:
        name, rng = parse_vary(text)
        if name in ranges:
            raise ParameterError(f"--vary {name} given twice; give each parameter once")
        ranges[name] = rng
    return ranges


def _base_config(args):
    from ismc.experiments.scenarios import SCENARIOS, paper_experiment
    from ismc.references.options import reference_from_args
    from ismc.references.trajectories import check_feasible

    changes = {}
    plant = SCENARIOS[args.scenario]()
    reference = reference_from_args(args, robot=plant.robot, torque_limit=plant.actuator.torque_limit)
    if reference is not None:
        changes["reference"] = reference
    if args.t_end is not None:
        changes["t_end"] = args.t_end
    cfg = paper_experiment(args.controller, args.scenario, args.torque_limit, args.traction_control, **changes)
    from ismc.simulation.metrics import check_window, default_transient
    if args.transient is None:
        transient = default_transient(cfg.end_time)
    else:
        transient = check_window(args.transient, cfg.end_time, flag="--transient", end_flag="--t-end")
    # the base config's plant (the varied draws scatter about it): refused before --out is touched
    line = check_feasible(cfg.reference, cfg.plant.robot, L=cfg.controller.lookahead, t_end=cfg.end_time,
                          torque_limit=cfg.plant.actuator.torque_limit, what=f"--scenario {args.scenario}")
    args.feasibility_line = line  # printed once the campaign is prepared (no line before an error's)
    return cfg.replace(transient_s=transient) if transient != cfg.transient_s else cfg


def _percentiles(values: np.ndarray) -> list[float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN (no run reached the window)
        p = np.nanpercentile(values, PERCENTILES) if values.size else np.full(len(PERCENTILES), np.nan)
        m = np.nanmax(values) if values.size else np.nan
    return [float(x) for x in p] + [float(m)]


def _spec(args):
    from ismc.experiments.campaign import CampaignSpec
    from ismc.references.options import describe

    ranges = _ranges(args.vary)
    if args.runs < 1:
        raise ParameterError(f"--runs must be >= 1, got {args.runs}")
    if not 0 <= args.record <= args.runs:
        raise ParameterError(f"--record must be in [0, --runs = {args.runs}], got {args.record}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be >= 1, got {args.workers}")
    if args.engine != "dask" and (args.workers is not None or args.scheduler is not None):
        flag = "--workers" if args.workers is not None else "--scheduler"
        raise ParameterError(f"{flag} needs --engine dask")
    if args.workers is not None and args.scheduler is not None:
        raise ParameterError("--workers starts a local Dask cluster and --scheduler names an existing "
                             "one; give one of them")
    if not 0 <= args.seed <= 2**63 - 1:
        raise ParameterError(f"--seed must be in [0, 2^63 - 1], got {args.seed}")
    base = _base_config(args)
    return CampaignSpec.from_config(
        base, ranges, runs=args.runs, seed=args.seed, record=args.record, chunk_size=args.chunk_size,
        labels={"prog": PROG, "scenario": args.scenario, "reference": describe(base.reference)})


def _summary(table, spec, wall) -> str:
    from ismc.experiments.tables import cell, label, text_table

    base = spec.base_config()
    status = table.column("status").to_numpy(zero_copy_only=False)
    n = len(status)
    counts = {s: int(np.count_nonzero(status == s)) for s in STATUS_CODES if s != "ok"}
    head = (f"{PROG}: {n} runs of {spec.controller} on {spec.labels.get('scenario', '?')} "
            f"({spec.labels.get('reference', base.reference.name)}, {base.end_time:g} s), seed {spec.seed}, varied: "
            f"{', '.join(spec.ranges) or 'nothing'}; {wall:.1f} s")
    rows = [(label(name, base.transient_s), *(cell(name, v) for v in _percentiles(table.column(name).to_numpy())))
            for name in SUMMARY_METRICS]
    lines = [head, text_table(("over the runs", "p5", "p50", "p95", "max"), rows)]
    detail = ", ".join(f"{s} {c}" for s, c in counts.items())
    lines.append(f"stopped early: {sum(counts.values())} of {n} runs ({detail})")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    """Run `ismc batch` with parsed `args`; returns the exit code: 0 done, 2 refused before any
    work (bad parameter, foreign --out, too large), 130 / 143 stopped by SIGINT / SIGTERM."""
    from ismc.experiments import campaign as C
    from ismc.io.dataset import DatasetError

    def err(message: str) -> int:
        message = as_flags(message, ("t_end", "seed", "runs", "record", "chunk_size"))
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2

    t0 = time.perf_counter()
    try:
        from ismc.resources import check_output_dir
        check_output_dir("--out", args.out, campaign=True)
        spec = _spec(args)
        engine = (C.DaskEngine(workers=args.workers, scheduler=args.scheduler)
                  if args.engine == "dask" else C.LocalEngine())
        plan = C.prepare(spec, args.out, overwrite=args.overwrite)
    except (ParameterError, DatasetError) as exc:
        return err(str(exc))
    except KeyboardInterrupt:
        print(f"{PROG}: stopped by SIGINT before any run was computed", file=sys.stderr)
        return 130
    out = plan.out
    print(f"{PROG}: {args.feasibility_line}", file=sys.stderr)
    if args.check:
        from ismc.checkmode import passed
        where = ("in this process" if args.engine != "dask" else f"on the Dask cluster at {args.scheduler}"
                 if args.scheduler else f"on a local Dask cluster of {args.workers or 'the default'} workers")
        return passed(PROG, f"run the campaign into {out} {where}: {plan.line()}")
    print(f"{PROG}: {plan.line()}", file=sys.stderr)
    stop = C.StopRequest()
    try:
        with C.stop_signals(stop):
            outcome = C.execute(plan, engine=engine, progress=not args.no_progress, stop=stop,
                                echo=lambda m: print(f"{PROG}: {m}", file=sys.stderr))
    except KeyboardInterrupt:  # a second signal: stop now; the parts written are intact
        from ismc.io.dataset import list_parts, rows_stored
        stored = rows_stored(list_parts(out))
        print(f"{PROG}: stopped by {stop.name or 'SIGINT'}: {stored} of {spec.runs} runs stored in "
              f"{out}; run the same command again to resume", file=sys.stderr)
        return stop.exit_code if stop else 130
    except (ParameterError, DatasetError) as exc:
        return err(str(exc))
    except C.EngineError as exc:
        from ismc.io.dataset import list_parts, rows_stored
        print(f"{PROG}: error: {exc}; {rows_stored(list_parts(out))} of {spec.runs} runs stored in "
              f"{out}; run the same command again to resume", file=sys.stderr)
        return 1
    if outcome.stopped_by:
        print(f"{PROG}: stopped by {outcome.stopped_by}: {outcome.stored} of {outcome.runs} runs "
              f"stored in {out}; run the same command again to resume", file=sys.stderr)
        return outcome.exit_code
    wall = time.perf_counter() - t0
    print(_summary(C.read_campaign(out, echo=lambda m: print(f"{PROG}: {m}", file=sys.stderr))[1], spec, wall))
    rate = (f", {outcome.per_run_s * 1e3:.3g} ms per run" if outcome.per_run_s else "")
    print(f"wrote {out}: {outcome.runs} runs in {outcome.parts} parts ({outcome.computed} computed "
          f"now{rate}); read it with ismc.io.dataset.read({str(out)!r}); report: ismc report {out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    return configure_parser(argparse.ArgumentParser(prog=PROG))


if __name__ == "__main__":
    sys.exit(main(_parser().parse_args()))
