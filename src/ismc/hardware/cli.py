"""The `koala-emulator` and `drive` subcommands (registered by `ismc.cli`).

Exit codes of `drive`: 0 done, 1 stopped by a fault (the message says which), 2 bad input
(checked before the port is opened), 130 SIGINT, 143 SIGTERM. Every error is one line.
"""
from __future__ import annotations

import argparse
import signal
import sys

from ismc.errors import ParameterError
from ismc.interrupts import Terminated

COMMANDS = ("koala-emulator", "drive")
TIMEOUT_RANGE = (0.001, 10.0)   # [s] a reply timeout outside this is a typo, not a link
PERIOD_RANGE = (1.0, 3600.0)    # [s] reference periods the drive accepts


from ismc.control.registry import law_names  # noqa: E402


def register(sub, positive_float) -> None:
    """Add the two subcommands to the `ismc` subparsers `sub`."""
    from ismc.hardware.protocol import BAUD_RATES, ROBOTS

    emu = sub.add_parser("koala-emulator", help="a pty that speaks the Koala protocol, in real time",
                         description="Emulate a K-Team Koala on a pseudo-terminal: it answers the "
                                     "robot's serial protocol in real time, on koala-speed's plant and "
                                     "on-board loop, with the line's bit time and optional faults, so "
                                     "`ismc drive --port PATH` can be tried without a robot.")
    emu.add_argument("--link", required=True, metavar="PATH", help="symlink to create to the pty")
    emu.add_argument("--robot", choices=ROBOTS, default="koala",
                     help="the generation emulated: koala (pre-2.5, 8-N-2) or koala25 (Koala 2.5, "
                          "115200 8-N-1, its own letters and units) (default: %(default)s)")
    emu.add_argument("--baud", type=int, choices=BAUD_RATES, default=None,
                     help="line rate whose bit time is modelled (default: the robot's, 9600 or 115200)")
    emu.add_argument("--fault", action="append", default=[], metavar="SPEC",
                     help="drop:N, corrupt:N, delay:N:SECONDS (SECONDS <= 60), silent:N or lost:N (repeatable)")
    emu.add_argument("--world", default=None, metavar="FILE",
                     help="walls and obstacles from a TOML file ([world] as in an experiment file); "
                          "--wall and --obstacle add to them")
    emu.add_argument("--wall", action="append", default=[], metavar="X1,Y1,X2,Y2",
                     help="a wall the proximity sensors see, a segment [m] (repeatable)")
    emu.add_argument("--obstacle", action="append", default=[], metavar="X,Y,R",
                     help="a round obstacle, centre and radius [m] (repeatable)")
    emu.add_argument("--battery", type=float, default=12.0, metavar="V",
                     help="battery voltage the robot reports (M,0; Koala 2.5: V) [V] (default 12)")
    emu.set_defaults(parser=emu)

    drv = sub.add_parser("drive", help="run a controller on a Koala (or the emulator) in real time",
                         description="Run a registered law on a Koala (or `ismc koala-emulator`) over "
                                     "its serial link, one 0.05-s sample at a time with real-time "
                                     "deadlines, then print the tracking metrics and, with --out, "
                                     "store the run as `ismc simulate` does.")
    drv.add_argument("--port", required=True, help="serial device, pty path or socket://host:port")
    drv.add_argument("--controller", choices=law_names(), required=True,
                     help="the control law, by its registry name")
    from ismc.references.options import add_reference_options
    add_reference_options(drv, default="eight")
    drv.add_argument("--t-end", type=positive_float, default=None, metavar="S",
                     help="horizon [s], a whole number of 0.05-s samples (default: the reference's length)")
    drv.add_argument("--robot", choices=ROBOTS, default=None,
                     help="the robot's generation: koala (pre-2.5) or koala25 (Koala 2.5); default: "
                          "the one that answers B at connect (a robot that answers as the other is refused)")
    drv.add_argument("--baud", type=int, choices=BAUD_RATES, default=None,
                     help="serial line speed (default: 9600 8-N-2 for a pre-2.5 Koala, 115200 8-N-1 for "
                          "a Koala 2.5; without --robot 115200 is tried first, then 9600)")
    drv.add_argument("--out", default=None, metavar="DIR",
                     help="write the result (arrays.npz, config.json), timing.json, drive.json")
    drv.add_argument("--max-error", type=positive_float, default=1.5, metavar="M",
                     help="stop if the measured tracking error exceeds M [m] (default 1.5; the eight starts 0.9 m off)")
    drv.add_argument("--miss-budget", type=int, default=10, metavar="N",
                     help="stop at the (N+1)-th missed deadline (default 10)")
    drv.add_argument("--timeout", type=positive_float, default=0.25, metavar="S",
                     help=f"serial reply timeout [s], in [{TIMEOUT_RANGE[0]:g}, {TIMEOUT_RANGE[1]:g}] (default 0.25)")
    drv.add_argument("--keep-gains", action="store_true",
                     help="do not send the model's speed PID gains with A at start")
    # default None: given for the other generation than --robot's, each is refused (a 2.5 has no
    # infra-red sensors, a pre-2.5 Koala no ultrasonic ones), never ignored
    drv.add_argument("--stop-proximity", type=int, default=None, metavar="N",
                     help="pre-2.5 Koala: stop when an infra-red proximity sensor reads N or more "
                          "(1..1023, default 600; 0: do not read N)")
    drv.add_argument("--stop-distance", type=int, default=None, metavar="CM",
                     help="Koala 2.5: stop when an ultrasonic sensor reads less than CM [cm] (25..250, "
                          "default 30; 0: do not read G)")
    drv.add_argument("--min-battery", type=float, default=10.0, metavar="V",
                     help="stop when the battery reads below V [V] (default 10; 0: do not read it)")
    drv.add_argument("--sensor-every", type=int, default=4, metavar="K",
                     help="read the proximity sensors and battery every K samples (default 4)")
    drv.add_argument("--speed-lead", default=None, metavar="FILE|S",
                     help="the set-points' lead: an identification of this robot (ismc identify --port "
                          "--out FILE) or seconds in [0, 2] (default: the firmware's ramp lag, 0.112 s)")
    from ismc.checkmode import add_check
    add_check(drv)
    drv.set_defaults(parser=drv)


def dispatch(args) -> int | None:
    """Run the subcommand if it is one of COMMANDS, else None."""
    if args.command == "koala-emulator":
        return _emulator(args)
    if args.command == "drive":
        return _drive(args)
    return None


def _emulator(args) -> int:
    from ismc.hardware.emulator import Fault, KoalaEmulator
    from ismc.hardware.world import World
    try:
        faults = [Fault.parse(f) for f in args.fault]
        world = World.parse(walls=args.wall, obstacles=args.obstacle)
        if args.world is not None:
            world = World.load(args.world).plus(world)
        emu = KoalaEmulator(args.link, baud=args.baud, robot=args.robot, faults=faults, world=world,
                            battery=args.battery)
    except ParameterError as exc:
        args.parser.error(str(exc))
    try:
        emu.start()
    except (ParameterError, OSError) as exc:
        args.parser.error(f"cannot create the emulator at {args.link!r}: {' '.join(str(exc).split())}")
    import os
    framing = "8-N-2" if emu.dialect.stop_bits == 2 else "8-N-1"
    print(f"koala emulator: {args.link} -> {os.readlink(args.link)}, a {emu.dialect.title}, {emu.baud} "
          f"baud {framing} modelled"
          + (f", faults {', '.join(args.fault)}" if args.fault else "") + "; Ctrl-C to stop", flush=True)
    try:
        emu.serve_forever()
    except (KeyboardInterrupt, Terminated):
        pass
    except RuntimeError as exc:
        print(f"koala emulator: {exc}", file=sys.stderr)
        return 1
    finally:
        emu.stop()
    print(f"koala emulator: stopped after {emu.commands} commands", flush=True)
    return 0


def _speed_lead(text):
    from ismc.cli import speed_lead
    return speed_lead(text)


def _drive(args) -> int:
    from ismc.hardware.drive import DriveConfig, run_drive, save_drive
    ap = args.parser
    try:
        lo, hi = TIMEOUT_RANGE
        if not lo <= args.timeout <= hi:
            raise ParameterError(f"--timeout must be in [{lo:g}, {hi:g}] s, got {args.timeout:g}")
        if args.ref_period is not None and not PERIOD_RANGE[0] <= args.ref_period <= PERIOD_RANGE[1]:
            raise ParameterError(f"--period must be in [{PERIOD_RANGE[0]:g}, {PERIOD_RANGE[1]:g}] s, got {args.ref_period:g}")
        for flag, value, robot, other in (("--stop-proximity", args.stop_proximity, "koala25", "--stop-distance"),
                                          ("--stop-distance", args.stop_distance, "koala", "--stop-proximity")):
            if value is not None and args.robot == robot:
                raise ParameterError(f"{flag} does not apply to --robot {robot} (it has no such sensors): "
                                     f"use {other}")
        given = {"koala": args.stop_proximity is not None, "koala25": args.stop_distance is not None}
        args.stop_proximity = 600 if args.stop_proximity is None else args.stop_proximity
        args.stop_distance = 30 if args.stop_distance is None else args.stop_distance
        if not 0 <= args.stop_proximity <= 1023:
            raise ParameterError(f"--stop-proximity must be an integer in [0, 1023] (0: off), got {args.stop_proximity}")
        if args.stop_distance != 0 and not 25 <= args.stop_distance <= 250:
            raise ParameterError(f"--stop-distance must be 0 (off) or an integer in [25, 250] cm, got {args.stop_distance}")
        import math
        if not (math.isfinite(args.min_battery) and 0 <= args.min_battery <= 30):
            raise ParameterError(f"--min-battery must be in [0, 30] V (0: off), got {args.min_battery:g}")
        if not 1 <= args.sensor_every <= 10**6:
            raise ParameterError(f"--sensor-every must be an integer in [1, 1000000], got {args.sensor_every}")
        from ismc.experiments.scenarios import koala_speed
        from ismc.references.options import reference_from_args
        plant = koala_speed()  # the waypoints' time law keeps within the driven robot's limits
        reference = reference_from_args(args, robot=plant.robot, torque_limit=plant.actuator.torque_limit)
        t_end = reference.duration if args.t_end is None else args.t_end
        if args.miss_budget < 0:
            raise ParameterError(f"--miss-budget must be >= 0, got {args.miss_budget}")
        cfg = DriveConfig(controller=args.controller, reference=reference, t_end=t_end,
                          max_error=args.max_error, miss_budget=args.miss_budget,
                          keep_gains=args.keep_gains, stop_proximity=args.stop_proximity or None,
                          min_battery=args.min_battery or None, sensor_every=args.sensor_every,
                          speed_lead=_speed_lead(args.speed_lead), robot=args.robot or "koala",
                          stop_distance=args.stop_distance or None)
        if args.out is not None:
            from ismc.resources import check_free_space, check_output_dir
            from ismc.simulation.layout import N_REC
            check_output_dir("--out", args.out)
            # the CSV (~25 characters a value) and the npz (8 bytes a value), plus 1 MB of margin
            check_free_space("--out", args.out, (cfg.n_samples + 1) * N_REC * 33 + 1e6)
        if args.baud is not None or args.robot is not None:  # else the robot's answer sets the rate
            from ismc.hardware.drive import line_budget_problem
            from ismc.hardware.protocol import dialect
            problem = line_budget_problem(cfg, args.baud or dialect(cfg.robot).default_baud)
            if problem is not None:
                raise ParameterError(problem)
    except ParameterError as exc:
        ap.error(str(exc))
    from ismc.references.trajectories import feasibility_line, feasibility_problems
    feas = cfg.feasibility()
    if not feas["feasible"]:
        from ismc.references.options import describe
        ap.error(f"reference {describe(reference)} is infeasible for the Koala: {feasibility_problems(feas)}; "
                 f"refusing to start")
    print(f"ismc drive: {feasibility_line(feas)}", flush=True)
    if args.check:
        from ismc.checkmode import passed
        from ismc.references.options import describe
        rate = (f"at {args.baud} baud" if args.baud is not None else
                "at the rate the robot answers at (its line-rate check is made then)")
        return passed("ismc drive", f"drive {args.controller} on {describe(reference)} for {cfg.t_end:g} s "
                                    f"({cfg.n_samples} samples) on {args.port} {rate}"
                                    + (f", recording to {args.out}" if args.out else "")
                                    + "; the port was not opened")

    from ismc.hardware.driver import KoalaDriver
    from ismc.hardware.protocol import KoalaProtocolError
    try:
        driver = KoalaDriver(args.port, baud=args.baud, robot=args.robot, timeout=args.timeout, transcript=True)
    except KoalaProtocolError as exc:
        if exc.kind == "link":
            ap.error(str(exc))
        what = "speaks another protocol" if exc.kind == "protocol" else "does not answer"
        at = f" at {args.baud} baud" if args.baud is not None else ""
        print(f"ismc drive: the robot {what} on {args.port}{at}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except Terminated:
        return 143
    import dataclasses
    try:
        cfg = dataclasses.replace(cfg, robot=driver.dialect.name)  # the dialect it answered B in
        from ismc.hardware.drive import line_budget_problem
        problem = line_budget_problem(cfg, driver.baud)
        if problem is not None:
            raise ParameterError(f"{problem}; the robot was not moved")
        for robot, flag in (("koala25", "--stop-proximity"), ("koala", "--stop-distance")):
            if cfg.robot == robot and given["koala" if robot == "koala25" else "koala25"]:
                raise ParameterError(f"{flag} does not apply to the robot on {args.port}, a "
                                     f"{'Koala 2.5' if robot == 'koala25' else 'pre-2.5 Koala'} (it has no "
                                     f"such sensors); the robot was not moved")
    except (ParameterError, KeyboardInterrupt, Terminated) as exc:  # the robot has not moved
        driver.close()
        if isinstance(exc, ParameterError):
            print(f"ismc drive: {exc}", file=sys.stderr)
            return 1
        return 130 if isinstance(exc, KeyboardInterrupt) else 143
    stream = None
    try:
        if args.out is not None:
            from ismc.hardware.recording import RecordStream
            try:
                stream = RecordStream(args.out, cfg.ts)
            except OSError as exc:
                print(f"ismc drive: cannot write the recording in --out {args.out!r}: "
                      f"{exc.strerror or exc}; the robot was not moved", file=sys.stderr)
                return 1
        run = run_drive(driver, cfg, sink=None if stream is None else stream.write)
    finally:
        driver.close()
        if stream is not None:
            try:
                stream.close()
            except OSError:
                pass  # the run's own message already says the write failed
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the run is over: finish writing the result
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import numpy as np
    from ismc.simulation.layout import R_E
    e = run.record[:, R_E:R_E + 2]
    en = np.hypot(e[:, 0], e[:, 1])
    en = en[np.isfinite(en)]
    t = run.timing
    ex = t["exchange_s"]
    from ismc.references.options import describe
    summary = (f"{args.controller} on {describe(cfg.reference)}: {run.samples_done}/{cfg.n_samples} samples, "
               f"measured error max {en.max() if en.size else float('nan'):.4f} m, "
               f"last {en[-1] if en.size else float('nan'):.4f} m; exchange median "
               f"{ex.get('median', float('nan')) * 1e3:.1f} ms, max {ex.get('max', float('nan')) * 1e3:.1f} ms "
               f"at {driver.baud} baud ({driver.dialect.title}); {len(t['missed'])} missed deadlines")
    print(summary, flush=True)
    if args.out is not None:
        try:
            save_drive(run, args.out)
            print(f"wrote {args.out}", flush=True)
        except (OSError, ValueError) as exc:
            print(f"ismc drive: could not save the result in --out {args.out!r}: "
                  f"{' '.join(str(exc).split())}; record.csv there holds the samples written; {run.stop}",
                  file=sys.stderr)
            return run.exit_code or 1
    if run.exit_code != 0:
        print(f"ismc drive: stopped by {run.status}: {run.message}; {run.stop}", file=sys.stderr)
    else:
        print(run.stop, flush=True)
    return run.exit_code
