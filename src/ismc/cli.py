"""Thin command line: parse arguments, call the library, print. Nothing imports this module."""
from __future__ import annotations

import argparse
import os
import re
import shlex
import signal
import sys
import threading

from ismc import interrupts
from ismc.checkmode import passed
from ismc.errors import ParameterError, as_flags, check_positive
from ismc.interrupts import Terminated
from ismc.resources import check_output_dir


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line, `prog: error: message`, and exits 2,
    with a "did you mean" for a mistyped option, subcommand or choice (argparse's own
    `suggest_on_error` needs Python 3.14)."""

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognized argument is reported by the subcommand's parser
        (which knows the options meant, for its "did you mean")."""
        ns, extras = self.parse_known_args(args, namespace)
        if extras:  # reported by the subcommand's parser, which knows the options meant
            parser = getattr(ns, "parser", None) or self
            parser.error(f"unrecognized arguments: {' '.join(extras)}")
        return ns

    def error(self, message):
        """Print `prog: error: message` (with a "did you mean" when one is close) and exit 2."""
        self.exit(2, f"{self.prog}: error: {self._with_suggestion(message)}\n")

    def _with_suggestion(self, message: str) -> str:
        """`message` with ", did you mean X?" after the mistyped word, when one is close."""
        m = _CHOICE_RE.search(message)
        if m:
            choices = [c.strip().strip("'\"") for c in m.group(2).split(",")]
            hint = _did_you_mean(m.group(1), choices)
            return message[:m.end(1) + 1] + hint + message[m.end(1) + 1:]
        m = _UNRECOGNIZED_RE.search(message)
        if m:
            options = [o for o in self._option_string_actions if o.startswith("--")]
            for token in m.group(1).split():
                hint = _did_you_mean(token.split("=")[0], options) if token.startswith("-") else ""
                if hint:
                    return f"{message}{hint}"
        return message


_CHOICE_RE = re.compile(r"invalid choice: '([^']*)' \(choose from (.*)\)")
_UNRECOGNIZED_RE = re.compile(r"unrecognized arguments: (.*)")


def _did_you_mean(word: str, choices) -> str:
    """", did you mean X?" for the closest of `choices` to `word` (difflib), or ""."""
    import difflib
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f", did you mean {close[0]}?" if close else ""


def _positive_float(text: str) -> float:
    """argparse type for a finite number > 0, with the library's own check and message."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number in (0, inf), got {text!r}") from None
    try:
        return check_positive("value", value)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("value ")) from None


def _mu(text: str) -> float:
    """argparse type for --mu: a tyre-floor friction coefficient in `ismc.plants.MU_RANGE`."""
    from ismc.plants import check_mu
    try:
        value = float(text)
    except ValueError:
        value = text
    try:
        return check_mu(value, "value")
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("value ")) from None


_MU_HELP = ("the MuJoCo plant's tyre-floor friction coefficient, in [0.05, 2] (default: the MJCF's 0.8, "
            "rubber on a hard floor); with --torque-limit driver the controller is told nothing of it")

_LEAD_HELP = ("on a speed scenario, the lead of the set-points: an identification file (ismc identify --out) "
              "or seconds in [0, 2] (default: the firmware's ramp lag, 0.112 s on koala-speed)")

#: Help of `ismc batch` options that `batch_cli.configure_parser` leaves without one.
_BATCH_HELP = {"--controller": "outer law: the paper's PID, or the ISMC built on it"}


def _version() -> str:
    from ismc import __version__
    return f"ismc {__version__}"


def _parser() -> argparse.ArgumentParser:
    from ismc.checkmode import add_check
    from ismc.control.registry import commands, law_names
    from ismc.experiments import batch_cli
    from ismc.experiments.scenarios import SCENARIOS

    ap = OneLineParser(prog="ismc", description="Robust trajectory tracking of nonholonomic robots.")
    ap.add_argument("--version", action="version", version=_version(),
                    help="print the ismc version and exit")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    sim = sub.add_parser("simulate", help="one run: print its metrics, store its result",
                         description="Simulate one run of the paper's experiment (or another "
                                     "reference) and print its metrics.")
    sim.add_argument("--controller", choices=law_names(), default="ismc",
                     help="the control law, by its registry name (default: %(default)s)")
    from ismc.references.options import add_reference_options
    add_reference_options(sim, default="eight")
    sim.add_argument("--scenario", choices=tuple(SCENARIOS), default="koala-lab",
                     help="plant: the nominal Koala (ideal), or the Koala with a lab's imperfections "
                          "(default: %(default)s, as every command)")
    sim.add_argument("--plant", choices=("analytic", "mujoco", "mujoco-diffdrive"), default="analytic",
                     help="the compiled analytic plant, the MuJoCo Koala, or the MuJoCo two-wheel robot with "
                          "ball casters (needs ismc[mujoco]; the controller's traction model is then the "
                          "MJCF's) (default: %(default)s)")
    sim.add_argument("--mu", type=_mu, default=None, metavar="MU", help=_MU_HELP)
    batch_cli.add_floor_options(sim)
    sim.add_argument("--t-end", type=_positive_float, default=None, metavar="S",
                     help="horizon [s], a whole number of samples (default: the reference's length)")
    sim.add_argument("--transient", type=_positive_float, default=None, metavar="S",
                     help="start of the after-transient window of the metrics [s], < --t-end (default: 40 s, "
                          "or half a run of up to 40 s)")
    sim.add_argument("--ts", type=_positive_float, default=0.05, metavar="S",
                     help="control period [s] (default: %(default)s, the paper's)")
    sim.add_argument("--seed", type=int, default=0,
                     help="seed of the sensor noise and disturbances (default: %(default)s)")
    sim.add_argument("--out", default=None, metavar="DIR",
                     help="write arrays.npz and config.json here (draw them with `ismc plot DIR`)")
    sim.add_argument("--speed-lead", default=None, metavar="FILE|S", help=_LEAD_HELP)
    add_check(sim)
    sim.set_defaults(parser=sim)

    rep = sub.add_parser("reproduce", help="the paper's experiment: figures, metrics.json, report.html",
                         description="Run the paper's experiment (PID, ISMC with a boundary layer, "
                                     "ISMC with the paper's sign()), then write the figures, "
                                     "metrics.json and a self-contained report.html.")
    rep.add_argument("--out", default="out/reproduce", metavar="DIR",
                     help="output directory, created if needed (default: %(default)s)")
    rep.add_argument("--scenario", choices=tuple(SCENARIOS), default="koala-lab",
                     help="plant the experiment runs on (default: %(default)s)")
    rep.add_argument("--plant", choices=("analytic", "mujoco", "mujoco-diffdrive"), default="analytic",
                     help="the compiled analytic plant, the MuJoCo Koala, or the MuJoCo two-wheel robot with "
                          "ball casters (needs ismc[mujoco]) (default: %(default)s)")
    rep.add_argument("--mu", type=_mu, default=None, metavar="MU", help=_MU_HELP)
    batch_cli.add_floor_options(rep)
    rep.add_argument("--t-end", type=_positive_float, default=None, metavar="S",
                     help="run length [s], a whole number of Ts (default: the paper's 80 s)")
    rep.add_argument("--transient", type=_positive_float, default=None, metavar="S",
                     help="start of the after-transient window of the metrics [s], < --t-end (default: 40 s, "
                          "or half a run of up to 40 s)")
    rep.add_argument("--workers", type=int, default=2, metavar="N",
                     help="processes the --plant mujoco runs are spread over (default: %(default)s)")
    rep.add_argument("--no-progress", action="store_true",
                     help="no progress lines on stderr (one per step by default)")
    rep.add_argument("--speed-lead", default=None, metavar="FILE|S", help=_LEAD_HELP)
    add_check(rep)
    rep.set_defaults(parser=rep)

    idf = sub.add_parser("identify", help="measure a speed robot's ramp lag, the speed path's lead",
                         description="Send speed set-point ramps (both wheels alike, then opposite) to a "
                                     "simulated robot (--plant) or a Koala on a serial port (--port), read "
                                     "its counters, and fit the ramp lag T the host's set-points must lead "
                                     "by (docs/identify.md). --out stores it for --speed-lead FILE.")
    where = idf.add_mutually_exclusive_group(required=True)
    where.add_argument("--plant", choices=tuple(SCENARIOS), metavar="SCENARIO",
                       help="a simulated robot: a scenario with a speed interface (koala-speed)")
    where.add_argument("--port", metavar="PATH", help="a Koala or its emulator: serial device, pty path or socket://")
    idf.add_argument("--speed-interface", action="append", default=[], metavar="FIELD=VALUE",
                     help="--plant: change a field of the scenario's on-board loop (SpeedInterface: loop=lag, "
                          "lag_time=0.03, fw_ki=1200, ...); repeatable")
    idf.add_argument("--baud", type=int, default=None, metavar="N",
                     help="--port: the line's baud rate (default: 38400 for a pre-2.5 Koala, 115200 for a "
                          "Koala 2.5; without --robot 115200 8-N-1 is tried first, then 38400 8-N-2)")
    idf.add_argument("--robot", choices=("koala", "koala25"), default=None,
                     help="--port: the robot's generation (default: the one that answers B)")
    idf.add_argument("--accel", type=float, default=None, metavar="M/S2",
                     help="ramp slope of rim speed [m/s^2] (default: 0.3)")
    idf.add_argument("--peak", type=float, default=None, metavar="M/S",
                     help="top of the ramps [m/s], below the speed limit (default: 0.34)")
    idf.add_argument("--settle", type=float, default=None, metavar="S",
                     help="start of each ramp left out of the fit [s] (default: 0.4)")
    idf.add_argument("--period", type=float, default=None, metavar="S",
                     help="set-point and counter period [s] (default: 0.02)")
    idf.add_argument("--out", default=None, metavar="FILE", help="store the result here (.toml or .json)")
    idf.set_defaults(parser=idf)

    pre = sub.add_parser("precompile", help="compile the standard kernels ahead, in parallel",
                         description="Compile ahead the kernels the commands and the tests use (every "
                                     "registered law on the nominal plant, koala-lab, traction and the "
                                     "speed path), each in a worker process on its own core, with a "
                                     "progress line. Kernels already in numba's disk cache cost nothing. "
                                     "`make install` runs it once; each command also compiles what it "
                                     "lacks, and says so.")
    pre.add_argument("--controller", default=None, metavar="A,B",
                     help="only these laws, by registry name, comma-separated (default: all)")
    pre.add_argument("--workers", type=int, default=None, metavar="N",
                     help="worker processes (default: the usable cores)")
    pre.set_defaults(parser=pre)

    plot = sub.add_parser("plot", help="draw the figures of a stored result directory",
                          description="Draw the figures of a stored result and save them in DIR "
                                      "(PNG and SVG): one run (ismc simulate --out), a "
                                      "reproduction (ismc reproduce) or a campaign (ismc batch; "
                                      "its figures go to DIR/_report, so DIR stays one table).")
    plot.add_argument("dir", metavar="DIR", help="directory holding config.json + arrays.npz, "
                                                 "results/<run>/, or a campaign directory (ismc batch --out)")
    plot.add_argument("--dpi", type=int, default=None, metavar="N",
                      help="resolution of the PNG files [dots per inch] (default: 120)")
    plot.set_defaults(parser=plot)

    bat = sub.add_parser("batch", help="Monte Carlo campaign, stored as it runs, resumable")
    batch_cli.configure_parser(bat)
    bat.set_defaults(parser=bat)

    cmp_ = sub.add_parser("compare", help="every law on the same Monte Carlo campaign: table, "
                                          "compare.json, compare.html",
                          description="Run several laws on the same campaign (same draws, same "
                                      "seeds), plus each law's nominal and koala-lab run; print the "
                                      "table and write compare.json and compare.html. Default: every torque-level "
                                      "registered law on the judging campaign of issue 8 (mass "
                                      "2.52:5.04, coulomb 0:0.1, lag 0:0.05, command_latency 0:0.02, "
                                      "1000 runs, seed 11).")
    cmp_.add_argument("--controller", default=None, metavar="A,B,...",
                      help="comma-separated law names (default: every registered law that drives "
                           "a torque-commanded robot: " + ", ".join(n for n in law_names() if "torque" in commands(n)) + ")")
    cmp_.add_argument("--runs", type=int, default=None, metavar="N",
                      help="runs per law (default: 1000)")
    cmp_.add_argument("--vary", action="append", default=None, metavar="NAME=LO:HI",
                      help="draw NAME uniformly in [LO, HI] (NAME=V fixes it); repeatable; any "
                           "--vary replaces the whole default campaign. NAME as for ismc batch, "
                           "law.FIELD included (every compared law must have that field)")
    cmp_.add_argument("--seed", type=int, default=None, help="campaign seed (default: 11)")
    cmp_.add_argument("--t-end", type=_positive_float, default=80.0, metavar="S",
                      help="run length [s], a whole number of Ts (default: %(default)s)")
    cmp_.add_argument("--transient", type=_positive_float, default=None, metavar="S",
                      help="start of the after-transient window of the metrics [s], < --t-end (default: 40 s, "
                          "or half a run of up to 40 s)")
    cmp_.add_argument("--scenario", choices=tuple(SCENARIOS), default="koala-lab",
                      help="the campaign's base plant (default: %(default)s)")
    cmp_.add_argument("--out", default="out/compare", metavar="DIR",
                      help="where compare.json and compare.html go (default: %(default)s)")
    cmp_.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    add_check(cmp_)
    cmp_.set_defaults(parser=cmp_)

    tun = sub.add_parser("tune", help="search a law's gains that minimize a campaign quantile (optuna)",
                         description="Search the gains of a law (--gain law.FIELD=LO:HI, repeatable) that "
                                     "minimize the q-th percentile of the error after the transient over "
                                     "the same Monte Carlo draws (--vary, default the judging campaign's), "
                                     "optionally with the median torque TV at most --tv-max; resumable "
                                     "(DIR/_study.journal), every trial a row of DIR/trials.parquet. "
                                     "Needs ismc[tune].")
    tun.add_argument("--controller", choices=law_names(), required=True, help="the law whose gains are searched")
    tun.add_argument("--gain", action="append", required=True, metavar="law.FIELD=LO:HI",
                     help="search law.FIELD in [LO, HI] (repeatable; the box is checked for the law)")
    tun.add_argument("--vary", action="append", default=None, metavar="NAME=LO:HI",
                     help="the uncertainty each trial is scored over, as for ismc batch (default: the "
                          "judging campaign's mass, coulomb, lag, command_latency)")
    tun.add_argument("--runs", type=int, default=100, metavar="N", help="draws per trial (default: %(default)s)")
    tun.add_argument("--trials", type=int, default=20, metavar="N",
                     help="trials the study should hold; again with more resumes (default: %(default)s)")
    tun.add_argument("--seed", type=int, default=0, help="seed of the draws and the sampler (default: %(default)s)")
    tun.add_argument("--scenario", choices=tuple(SCENARIOS), default="koala-lab",
                     help="the base plant (default: %(default)s)")
    tun.add_argument("--t-end", type=_positive_float, default=80.0, metavar="S",
                     help="run length [s] (default: %(default)s)")
    tun.add_argument("--transient", type=_positive_float, default=None, metavar="S",
                     help="start of the after-transient window [s], < --t-end (default: 40 s, or half a run of up to 40 s)")
    tun.add_argument("--quantile", type=_positive_float, default=95.0, metavar="Q",
                     help="the percentile of the error minimized, in (0, 100] (default: %(default)s)")
    tun.add_argument("--tv-max", type=_positive_float, default=None, metavar="NM",
                     help="feasible only if the median torque total variation is at most NM [N m]")
    tun.add_argument("--out", required=True, metavar="DIR", help="the study directory")
    add_check(tun)
    tun.set_defaults(parser=tun)

    crep = sub.add_parser("report", help="HTML report of a campaign directory (ismc batch --out)",
                          description="Write a self-contained HTML report of a campaign directory "
                                      "(ismc batch --out, or a campaign experiment): metric "
                                      "distributions and quantiles, the error against each varied "
                                      "parameter, where runs fail, the slowest chunks, the spec.")
    crep.add_argument("dir", metavar="DIR", help="the campaign directory")
    crep.add_argument("--out", default=None, metavar="OUT",
                      help="where to write report.html and the figures (default: DIR/_report)")
    crep.set_defaults(parser=crep)
    for action in bat._actions:  # argparse keeps no public list of a parser's options
        for flag in action.option_strings:
            if action.help is None and flag in _BATCH_HELP:
                action.help = _BATCH_HELP[flag]

    ver = sub.add_parser("verify", help="check a campaign directory: what is stored, missing, set aside",
                         description="Check every part of a campaign directory (ismc batch --out) "
                                     "against its manifest: fingerprint, run range, columns, "
                                     "checksum. Print what is stored, which runs are missing and "
                                     "what was set aside in DIR/_quarantine (files that are not "
                                     "this campaign's are moved there now, never deleted). Exit "
                                     "code 0 complete, 1 runs missing or files set aside, 2 not a campaign.")
    ver.add_argument("dir", metavar="DIR", help="the campaign directory")
    ver.set_defaults(parser=ver)

    run = sub.add_parser("run", help="run an experiment file (TOML): simulate, campaign, reproduce or compare",
                         description="Run the experiment described by a TOML file (kind = simulate, "
                                     "campaign, reproduce or compare; the format: examples/ and the "
                                     "module doc of ismc.experiments.experiment) and store the resolved "
                                     "experiment as DIR/experiment.toml, which runs it again bit for bit.")
    run.add_argument("file", metavar="EXPERIMENT.toml", help="the experiment file")
    run.add_argument("--out", default=None, metavar="DIR",
                     help="result directory (default: the file's `out`)")
    run.add_argument("--overwrite", action="store_true",
                     help="campaigns: replace what DIR holds instead of refusing it (the same campaign resumes)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines")
    add_check(run)
    run.set_defaults(parser=run)

    # ---- hardware: `koala-emulator`, `drive` (ismc/hardware/cli.py)
    from ismc.hardware import cli as hardware_cli
    hardware_cli.register(sub, _positive_float)
    # ---- end hardware
    return ap


def _simulate(args, ap) -> int:
    from ismc.experiments.scenarios import paper_experiment
    from ismc.references.options import describe, reference_from_args
    from ismc.references.trajectories import check_feasible
    from ismc.simulation.metrics import compute_metrics
    from ismc.simulation.simulate import simulate

    if args.mu is not None and args.plant == "analytic":
        ap.error("--mu sets a MuJoCo plant's floor: give --plant mujoco or mujoco-diffdrive "
                 "(the analytic plant's floor is the --scenario's)")
    try:
        if args.out is not None:
            check_output_dir("--out", args.out)
        from ismc.experiments.scenarios import SCENARIOS
        plant = SCENARIOS[args.scenario]()
        reference = reference_from_args(args, robot=plant.robot, torque_limit=plant.actuator.torque_limit)
        cfg = paper_experiment(args.controller, args.scenario, args.torque_limit, args.traction_control,
                               reference=reference, ts=args.ts, t_end=args.t_end, seed=args.seed,
                               speed_lead=speed_lead(args.speed_lead))
        cfg = cfg.replace(transient_s=window(args.transient, cfg.end_time))
        feasible = check_feasible(reference, cfg.plant.robot, L=cfg.controller.lookahead, t_end=cfg.end_time,
                                  torque_limit=cfg.plant.actuator.torque_limit, what=f"--scenario {args.scenario}")
        if args.plant != "analytic":  # as `ismc reproduce --plant mujoco` runs it
            from ismc.plants import MUJOCO_PLANTS
            from ismc.plants.mujoco_koala import check_mujoco_run, prepare, simulate_mujoco
            robot = MUJOCO_PLANTS[args.plant]
            cfg = prepare(cfg, args.torque_limit, robot=robot, mu=args.mu)
            try:  # refuses what the MuJoCo plant does not model, up front
                if args.check:
                    check_mujoco_run(cfg, robot=robot, mu=args.mu)
                else:
                    result = simulate_mujoco(cfg, robot=robot, mu=args.mu)
            except ParameterError as exc:
                raise ParameterError(f"--plant {args.plant}: {exc}") from None
        elif args.check:
            from ismc.simulation.simulate import check_run
            check_run(cfg)
        else:
            result = simulate(cfg)  # refuses a record that will not fit in memory before running
    except ParameterError as exc:
        if exc.path == ("plant", "link", "command_latency"):  # the scenario's latency, not a flag of its own
            from ismc.experiments.scenarios import SCENARIOS
            lat = SCENARIOS[args.scenario]().link.command_latency
            ap.error(f"--ts {args.ts:g} s must be longer than --scenario {args.scenario}'s command latency "
                     f"{lat:g} s (a command acts within its own sample); give a longer --ts or --scenario ideal")
        ap.error(as_flags(str(exc), ("t_end", "ts", "seed", "speed_lead")))
    on = {"analytic": "", "mujoco": " on the MuJoCo plant",
          "mujoco-diffdrive": " on the MuJoCo plant (two-wheel diffdrive)"}[args.plant]
    on += f", floor mu {args.mu:g}" if args.mu is not None else ""
    print(feasible)
    what = (f"{args.controller} on {describe(cfg.reference)}, scenario {args.scenario}{on}, "
            f"{cfg.end_time:g} s, Ts = {cfg.ts:g} s")
    if args.check:
        return passed("ismc simulate", f"run {what} ({cfg.n_samples} samples)"
                      + (f" and write it to {args.out}" if args.out else ""))
    m = compute_metrics(result)
    print(f"{what}: {result.status}")
    print(format_metrics({args.controller: m}, window_s=cfg.transient_s))
    if args.out:
        from ismc.io.store import save_result
        path = save_result(result, args.out)
        print(f"wrote {path}")
    return 0 if result.status == "ok" else 1


def speed_lead(text):
    """`--speed-lead FILE|SECONDS` as seconds (None stays None), or a one-line ParameterError
    that names the flag."""
    if text is None:
        return None
    from ismc.control.identify import lead_seconds
    try:
        return lead_seconds(text)
    except ParameterError as exc:
        msg = str(exc)
        raise ParameterError(msg.replace("speed_lead", "--speed-lead", 1) if msg.startswith("speed_lead")
                             else f"--speed-lead {msg}") from None


def _identify(args) -> int:
    import dataclasses

    from ismc.control import identify as I
    from ismc.errors import as_flags

    robot = None
    try:
        given = {k: getattr(args, k) for k in ("accel", "peak", "settle", "period") if getattr(args, k) is not None}
        try:
            settings = I.RampSettings(**given)
        except ParameterError as exc:
            raise ParameterError(as_flags(str(exc).removeprefix("RampSettings."), tuple(given))) from None
        if args.out is not None:
            I._check_suffix("--out", args.out)
            check_output_dir("--out", os.path.dirname(os.path.abspath(args.out)))
        if args.plant is not None:
            from ismc.experiments.scenarios import SCENARIOS
            plant = SCENARIOS[args.plant]()
            if not plant.speed_interface.enabled:
                speed = [n for n, f in SCENARIOS.items() if f().speed_interface.enabled]
                raise ParameterError(f"--plant {args.plant} takes torques: identification needs a scenario with a "
                                     f"speed interface ({', '.join(speed)})")
            changes = _field_values("--speed-interface", args.speed_interface)
            if changes:
                try:
                    si = dataclasses.replace(plant.speed_interface, **changes)
                except (ParameterError, TypeError) as exc:
                    raise ParameterError(f"--speed-interface: {' '.join(str(exc).split())}") from None
                plant = dataclasses.replace(plant, speed_interface=si)
            robot = I.SimulatedRobot(plant)
            source = f"plant {args.plant}" + "".join(f" {t}" for t in args.speed_interface)
        else:
            if args.speed_interface:
                raise ParameterError("--speed-interface changes a simulated robot (--plant); a robot on --port "
                                     "has its own loop")
            from ismc.hardware import protocol as P
            if args.baud is not None:
                P.check_baud(args.baud)
            robot = I.PortRobot(args.port, baud=args.baud, robot=args.robot, koala_baud=38400)
            source = f"port {args.port}"
        try:
            settings.check(robot.speed_limit)
        except ParameterError as exc:
            raise ParameterError(as_flags(str(exc).removeprefix("RampSettings."), ("accel", "peak", "settle",
                                                                                   "period"))) from None
        ident = I.identify(robot, settings, source=source)
    except ParameterError as exc:
        args.parser.error(str(exc))
    except OSError as exc:
        args.parser.error(f"cannot identify: {exc.strerror or exc}")
    finally:
        if robot is not None:
            robot.close()
    segs = " / ".join("-" if v != v else f"{v:.4f}" for v in ident.segment_lags)
    print(f"ramp lag T = {ident.ramp_lag:.4f} s on {source} (ramps alike up / down, opposite up / down: "
          f"{segs} s; residual {1000 * ident.residual:.2f} mm/s over {ident.samples} intervals)")
    if args.out is not None:
        path = ident.save(args.out)
        print(f"wrote {path}: give it to --speed-lead (ismc simulate, reproduce) or speed_path(lead=...)")
    return 0


def _field_values(flag: str, items) -> dict:
    """FIELD=VALUE strings -> {field: int | float | str}."""
    out = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"{flag} must be FIELD=VALUE, got {item!r}")
        value = text.strip()
        for cast in (int, float):
            try:
                value = cast(value)
                break
            except ValueError:
                continue
        out[name.strip()] = value
    return out


def window(transient, end_time: float) -> float:
    """The after-transient window's start [s] of a command: --transient, checked against the
    run's end, or the default (`ismc.simulation.metrics.default_transient`)."""
    from ismc.simulation.metrics import check_window, default_transient
    if transient is None:
        return default_transient(end_time)
    return check_window(transient, end_time, flag="--transient", end_flag="--t-end")


def _window_flags(message: str) -> str:
    """A library window refusal as the command line says it (transient_s, t_end -> flags)."""
    if message.startswith("transient_s "):
        message = re.sub(r"^transient_s (.*?) < t_end ", r"--transient \1 < --t-end ", message)
        message = message.replace("give a smaller transient_s", "give a smaller --transient")
    return message


def _run(args, argv) -> int:
    from ismc.experiments.experiment import load_experiment, run_experiment
    from ismc.io.dataset import DatasetError
    from ismc.report.provenance import command_line

    try:
        from ismc.experiments.experiment import experiment_file
        if args.out is not None:
            check_output_dir("--out", args.out, campaign=True)
        exp = load_experiment(args.file, out=args.out)
        # the kind is known now: a campaign may resume in its directory, nothing else may write
        # in one, and the result's experiment.toml must not replace the file being run
        checks = dict(campaign=exp.kind == "campaign", keep=((experiment_file(exp.kind), args.file),))
        if args.out is not None:
            check_output_dir("--out", args.out, **checks)
        else:
            try:
                check_output_dir("out", exp.out, **checks)
            except ParameterError as exc:
                from ismc.io.tomlfile import key_line, read_toml
                line = key_line(read_toml(args.file)[1], ("out",))
                raise ParameterError(f"{args.file}:{line}: {exc}" if line else f"{args.file}: {exc}") from None
        if args.check:
            from ismc.experiments.experiment import check_experiment
            return passed("ismc run", check_experiment(exp, overwrite=args.overwrite))
        command = command_line() if argv is None else shlex.join(["ismc", *argv])
        return run_experiment(exp, overwrite=args.overwrite, progress=not args.no_progress, command=command)
    except (ParameterError, DatasetError) as exc:
        args.parser.error(str(exc))
    return 2


def format_metrics(metrics: dict[str, dict], *, window_s: float) -> str:
    """A labelled plain-text table, errors in cm: one column per run (`ismc.experiments.tables`)."""
    from ismc.experiments.tables import metric_table
    return metric_table(metrics, window_s=window_s)


def _stopped(argv, name: str) -> None:
    args = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in args if not a.startswith("-")), "")
    prog = f"ismc {command}".strip()
    print(f"{prog}: stopped by {name}; what was finished is kept whole, what was not is not written "
          "(a result directory being written is marked incomplete); run the command again", file=sys.stderr)


def main(argv=None) -> int:
    """The `ismc` program: parse `argv` (default sys.argv[1:]), run the subcommand and return its
    exit code (0 done, 2 bad input, 130 SIGINT, 143 SIGTERM, 141 a closed pipe; others per
    subcommand, docs/cli.md)."""
    old = None
    try:
        if threading.current_thread() is threading.main_thread():
            old = interrupts.install(interrupts.raise_on_signal)
            # a caller that blocked the signals (to start us at a known moment) gets them here,
            # inside the handlers
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
        return _dispatch(argv)
    except BrokenPipeError:  # `ismc ... | head`: stop quietly, as Unix tools do
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:  # Ctrl-C at any moment (imports and compilation included)
        _stopped(argv, "SIGINT")
        return 130
    except Terminated:
        _stopped(argv, "SIGTERM")
        return 143
    finally:
        # a Ctrl-C caught here or by a subcommand (exit 130) must not turn into death by SIGINT
        interrupts.forget_caught_interrupt()
        if old is not None:
            interrupts.restore(old)


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _plot(args) -> int:
    from ismc.io.store import ResultStoreError
    from ismc.report.figures import PNG_DPI, plot_directory
    from ismc.experiments.parameters import PARAMETERS

    if args.dpi is not None and not 10 <= args.dpi <= 1200:
        args.parser.error(f"--dpi must be an integer in [10, 1200], got {args.dpi}")
    try:
        paths = plot_directory(args.dir, dpi=args.dpi or PNG_DPI,
                               units={name: p.unit for name, p in PARAMETERS.items()},
                               echo=lambda line: print(f"ismc plot: {line}", file=sys.stderr))
    except (ParameterError, ResultStoreError) as exc:
        args.parser.error(str(exc))
    except OSError as exc:  # e.g. a read-only directory: one line, not a traceback
        args.parser.error(f"cannot write the figures in {args.dir!r}: {exc.strerror or exc}")
    for name, by_fmt in paths.items():
        print(f"wrote {by_fmt['png']} and {by_fmt['svg'].name}")
    return 0


def _compare(args, command: str) -> int:
    import time

    from ismc.experiments import compare as C
    from ismc.experiments.batch_cli import _ranges

    t0 = time.perf_counter()
    try:  # every check before any simulation: names, ranges, the output directory
        kwargs = {}
        if args.controller is not None:
            kwargs["laws"] = _law_list(args.controller)
        if args.runs is not None:
            kwargs["runs"] = args.runs
        if args.seed is not None:
            kwargs["seed"] = args.seed
        if args.transient is not None:
            kwargs["transient_s"] = args.transient
        ranges = _ranges(args.vary) if args.vary is not None else C.JUDGING_RANGES
        spec = C.CompareSpec.from_mapping(ranges, t_end=args.t_end, scenario=args.scenario, **kwargs)
        C.check_out_dir(args.out, create=not args.check)
    except ParameterError as exc:
        args.parser.error(_window_flags(str(exc)))
    if args.check:
        return passed("ismc compare", f"run {len(spec.laws)} laws ({', '.join(spec.laws)}) on {spec.runs} runs "
                                      f"each and write the table to {args.out}")
    progress = None if args.no_progress else (lambda line: _progress(f"ismc compare: {line}"))
    result = C.run_comparison(spec, progress=progress, command=command)
    print(C.format_table(result))
    paths = C.write_outputs(result, args.out)
    print(f"wrote {paths['json']} and {paths['html']} ({time.perf_counter() - t0:.1f} s in all)")
    return 0


def _law_list(text: str) -> tuple[str, ...]:
    """`--controller A,B` as law names (their registry check is the caller's)."""
    laws = tuple(n.strip() for n in text.split(",") if n.strip())
    if not laws:
        raise ParameterError(f"--controller {text!r}: give law names separated by commas")
    return laws


def _precompile(args) -> int:
    import time

    from ismc.simulation import ahead

    t0 = time.perf_counter()
    try:
        laws = None if args.controller is None else _law_list(args.controller)
        if args.workers is not None:
            check_positive("--workers", args.workers)
        configs = ahead.standard_configs(laws)
    except ParameterError as exc:
        args.parser.error(str(exc))
    n = ahead.precompile(configs, singles=configs, workers=args.workers,
                         progress=lambda line: _progress(f"ismc precompile: {line}"))
    total = len(ahead.needed(configs, configs))
    print(f"{total} kernels ready: {n} compiled now, {total - n} already cached "
          f"({time.perf_counter() - t0:.1f} s)")
    return 0


def _tune(args) -> int:
    from ismc.experiments import tune as T
    from ismc.experiments.batch_cli import _ranges

    try:  # every check before any trial: the law, the gains' box, the ranges, --out
        try:
            gains = _ranges(args.gain)
        except ParameterError as exc:  # the --vary syntax, said for --gain
            raise ParameterError(str(exc).replace("--vary", "--gain")) from None
        kwargs = {"ranges": _ranges(args.vary)} if args.vary is not None else {}
        spec = T.TuneSpec(law=args.controller, gains=gains, runs=args.runs, trials=args.trials,
                          seed=args.seed, scenario=args.scenario, t_end=args.t_end,
                          transient_s=args.transient, quantile=args.quantile, tv_max=args.tv_max, **kwargs)
        T._optuna()
        check_output_dir("--out", args.out)
        if args.check:
            return passed("ismc tune", f"search {', '.join(spec.gains)} of {spec.law} over {spec.trials} trials "
                                       f"of {spec.runs} runs each, into {args.out}")
        result = T.tune(spec, args.out, echo=lambda line: _progress(f"ismc tune: {line}"))
    except ParameterError as exc:
        args.parser.error(as_flags(_window_flags(str(exc)), ("runs", "seed", "trials", "quantile", "tv_max", "t_end")))
    best = result["best"]
    if best is None:
        print(f"ismc tune: {result['trials']} trials in {result['out']}, none feasible (--tv-max {args.tv_max:g})")
        return 1
    gains = ", ".join(f"{k} = {v:.4g}" for k, v in best.items())
    print(f"best of {result['trials']} trials ({result['computed']} run now): {gains}: "
          f"error p{args.quantile:g} {100 * result['score_m']:.2f} cm, median TV {result['tv']:.3g} N m")
    print(f"wrote {result['out'] / T.TRIALS_FILE}; again with more --trials to go on")
    return 0


def _dispatch(argv) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    # a kernel compiled in this process is announced on stderr: never a silent minute
    from ismc.simulation.ahead import compile_notice
    compile_notice(lambda line: _progress(f"ismc: {line}"))
    if args.command == "precompile":
        return _precompile(args)
    if args.command == "simulate":
        return _simulate(args, args.parser)
    if args.command == "reproduce":
        from ismc.experiments.reproduce import reproduce
        from ismc.report.provenance import command_line
        command = command_line() if argv is None else shlex.join(["ismc", *argv])
        try:
            check_output_dir("--out", args.out)
            from ismc.experiments.reproduce import configs
            lead = speed_lead(args.speed_lead)
            configs(args.scenario, t_end=args.t_end, transient_s=args.transient,
                    speed_lead=lead, traction_control=args.traction_control)  # refusals before any work
            if args.mu is not None and args.plant == "analytic":
                raise ParameterError("--mu sets a MuJoCo plant's floor: give --plant mujoco or mujoco-diffdrive "
                                     "(the analytic plant's floor is the --scenario's)")
            if args.check:
                return passed("ismc reproduce", f"run the paper's three runs (PID, ISMC, ISMC with sign()) on "
                                                f"--scenario {args.scenario}, --plant {args.plant}, and write "
                                                f"the figures, metrics.json and report.html to {args.out}")
            reproduce(args.out, scenario=args.scenario, echo=print, plant=args.plant, mu=args.mu,
                      t_end=args.t_end, transient_s=args.transient, speed_lead=lead,
                      traction_control=args.traction_control,
                      torque_limit=args.torque_limit, workers=args.workers,
                      progress=None if args.no_progress else _progress, command=command)
        except ParameterError as exc:
            args.parser.error(_window_flags(str(exc)))
        return 0
    if args.command == "plot":
        return _plot(args)
    if args.command == "identify":
        return _identify(args)
    if args.command == "run":
        return _run(args, argv)
    if args.command == "tune":
        return _tune(args)
    if args.command == "compare":
        from ismc.report.provenance import command_line
        return _compare(args, command_line() if argv is None else shlex.join(["ismc", *argv]))
    # ---- hardware: `koala-emulator`, `drive` (ismc/hardware/cli.py)
    from ismc.hardware import cli as hardware_cli
    if args.command in hardware_cli.COMMANDS:
        return hardware_cli.dispatch(args)
    # ---- end hardware
    if args.command == "verify":
        from ismc.experiments.verify_cli import verify_command
        return verify_command(args)
    if args.command == "report":
        from ismc.report.campaign import write_campaign_report
        try:
            path = write_campaign_report(args.dir, out=args.out, echo=lambda m: _progress(f"ismc report: {m}"))
        except ParameterError as exc:
            args.parser.error(str(exc))
        except OSError as exc:  # e.g. the disk filled up while writing: one line
            args.parser.error(f"cannot write the report: {exc.strerror or exc}")
        print(f"wrote {path}")
        return 0
    from ismc.experiments import batch_cli
    return batch_cli.main(args)


if __name__ == "__main__":
    sys.exit(main())
