"""The real-time loop: the controller every Ts on a monotonic clock, driving a Koala.

Per sample k, at the deadline t0 + k Ts (time.monotonic):

1. read the counters (``H``; on a Koala 2.5 ``P``); odometry from the pulse increments
   (midpoint rule, as the simulator's `measure`), velocities from the increments over Ts;
2. the law: `StepController` (the simulator's own compiled `controller_update`) with
   `Controller(command="speed")`: rim speeds [m/s] rounded to the dialect's units (4.5 mm/s;
   on a Koala 2.5 1.108 mm/s);
3. ``D,l,r``: send them.

The robot's dialect (`DriveConfig.robot`, "koala" or "koala25") picks the letters, units,
odometry geometry and the model (`ismc.hardware.robots.plant`); it must be the one the
driver learnt at connect. Before the first sample the speed PID's gains the model assumes
are sent (``A``; on a 2.5 ``H``) unless `DriveConfig.keep_gains`. Every `sensor_every`
samples, after the ``D``, the obstacle sensors (pre-2.5: the infra-red ``N`` against
`stop_proximity`; 2.5: the ultrasonic ``G`` against `stop_distance`) and the battery
(``M,0``; 2.5: ``V``; against `min_battery`) are read, each if its threshold is set; an
obstacle near or a battery low stops the run.

The run stops the robot (``D,0,0`` verified by ``E`` read-back, `KoalaDriver.stop`) on any way
out: the end, Ctrl-C (KeyboardInterrupt), SIGTERM (`Terminated`, raised by the CLI's handler),
any exception, a serial timeout or bad reply, more missed deadlines than the budget, or a
measured tracking error above the bound. A sample *misses its deadline* when its exchange ends
after the next sample's deadline, i.e. its command would act a whole period late.

What a real robot cannot know (its true state) is NaN in the record; y and e are the measured
ones (odometry), the only ones a real run has.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import threading
import time
from dataclasses import dataclass

import numpy as np

from ismc.control.laws import Controller
from ismc.errors import ParameterError, check_int_range, check_positive
from ismc.hardware import protocol as P
from ismc.hardware.protocol import KoalaProtocolError
from ismc.interrupts import Terminated
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams
from ismc.references.trajectories import FigureEight, Reference
from ismc.simulation import layout as L
from ismc.simulation.config import SimulationConfig
from ismc.simulation.step import StepController, record_info


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """What the odometry assumes of the robot: effective wheel radius [m] (5850 pulses of
    0.045 mm per turn: 41.9 mm), encoder pulses per turn, axle length [m] (K-Team's 0.32 m,
    as koala-lab). Defaults: koala-lab's calibrated values; `Geometry.of("koala25")` the
    Koala 2.5's (libkoala: 23400 pulses a turn of an 82.5-mm wheel, wheels 250 mm apart)."""

    wheel_radius: float = 0.0419        # effective R [m]
    ppr: int = P.PULSES_PER_TURN        # encoder pulses per wheel turn
    axle_length: float = 0.32           # D [m]

    def __post_init__(self):
        check_positive("wheel_radius", self.wheel_radius)
        check_int_range("ppr", self.ppr, 1, 10**9)
        check_positive("axle_length", self.axle_length)

    @classmethod
    def of(cls, robot: str) -> "Geometry":
        """The geometry of the dialect `robot` ("koala": koala-lab's calibrated values)."""
        d = P.dialect(robot)
        if d is P.KOALA:
            return cls()
        return cls(wheel_radius=d.wheel_radius, ppr=d.pulses_per_turn, axle_length=d.axle_length)


@dataclass(frozen=True, kw_only=True)
class DriveConfig:
    """One run on a robot: the controller ("pid" | "ismc", the paper's gains as in
    `ismc.experiments.scenarios`), the reference, horizon t_end [s] (a whole number of ts),
    ts [s], the tracking-error bound max_error [m] on the measured output error (the eight
    starts 0.9 m off: y(0) = (L, 0), y_d(0) = (1, 0)), and the number of missed deadlines
    tolerated (miss_budget; one more stops the run). robot: the dialect, "koala" (pre-2.5,
    default) or "koala25"; geometry None: `Geometry.of(robot)`. Sensor thresholds, each None
    to not read it: stop_proximity (pre-2.5 infra-red reading, 1..1023), stop_distance (2.5
    ultrasonic distance [cm], 25..250: stop when a sensor reads less; its "< 25 cm" reading
    counts as 0), min_battery [V]."""

    controller: str = "ismc"
    reference: Reference = dataclasses.field(default_factory=FigureEight)
    t_end: float = 20.0
    ts: float = 0.05
    max_error: float = 1.5
    miss_budget: int = 10
    geometry: Geometry | None = None    # what the odometry assumes; None: Geometry.of(robot)
    keep_gains: bool = False            # True: do not send A (keep the robot's speed PID gains)
    stop_proximity: int | None = None   # stop when a proximity reading is >= this (1..1023); None: not read
    min_battery: float | None = None    # [V] stop when the battery reads below this; None: not read
    sensor_every: int = 4               # read the sensors every this many samples
    speed_lead: float | None = None     # [s] the set-points' lead (ismc identify); None: the firmware's
    robot: str = "koala"                # the dialect: "koala" (pre-2.5) or "koala25"
    stop_distance: int | None = None    # [cm] 2.5: stop when an ultrasonic sensor reads less; None: not read

    def __post_init__(self):
        P.dialect(self.robot)
        if self.geometry is not None and not isinstance(self.geometry, Geometry):
            raise ParameterError(f"geometry must be a Geometry or None, got {type(self.geometry).__name__}")
        if self.stop_distance is not None:
            check_int_range("stop_distance", self.stop_distance, 25, 250)
        if not isinstance(self.reference, Reference):
            raise ParameterError(f"reference must be a Reference, got {type(self.reference).__name__}")
        check_positive("max_error", self.max_error)
        check_int_range("miss_budget", self.miss_budget, 0, 10**9)
        if not isinstance(self.keep_gains, bool):
            raise ParameterError(f"keep_gains must be True or False, got {self.keep_gains!r}")
        if self.stop_proximity is not None:
            check_int_range("stop_proximity", self.stop_proximity, 1, 1023)
        if self.min_battery is not None:
            v = check_positive("min_battery", self.min_battery)
            if v > 30.0:
                raise ParameterError(f"min_battery must be in (0, 30] V, got {v:g}")
        check_int_range("sensor_every", self.sensor_every, 1, 10**6)
        if self.speed_lead is not None:
            from ismc.control.identify import lead_seconds
            lead_seconds(self.speed_lead)
        self.simulation_config()  # checks controller, ts and t_end (a whole number of samples)

    @property
    def n_samples(self) -> int:
        """Control periods in the run, t_end / ts."""
        return self.simulation_config().n_samples

    @property
    def dialect(self) -> P.Dialect:
        """The robot's `protocol.Dialect`."""
        return P.dialect(self.robot)

    @property
    def odometry_geometry(self) -> Geometry:
        """`geometry`, or the robot's own when it is None."""
        return Geometry.of(self.robot) if self.geometry is None else self.geometry

    def controller_config(self) -> Controller:
        """The paper's controller on the speed robot's host side (set-points from the measured
        velocity led by the model's firmware loop's ramp lag, or by speed_lead when given: an
        identification of this robot, `ismc.control.identify`), bounded by what D can express
        in the dialect's units."""
        from ismc.experiments.scenarios import paper_controller, speed_path
        d = self.dialect
        ctrl = paper_controller(self.controller, "koala-speed", speed_lead=self.speed_lead)
        if d is not P.KOALA:  # the same law, on the 2.5 model's loop (its ramp lag) and units
            ctrl = speed_path(ctrl, self.plant_model(), lead=self.speed_lead)
        return dataclasses.replace(ctrl, speed_limit=d.max_units * d.speed_unit)

    def plant_model(self) -> Plant:
        """The plant the run is rehearsed on (`ismc.hardware.robots.plant`: for the pre-2.5
        Koala koala-speed, koala-lab behind the firmware speed PID), with the odometry's
        geometry: stored in the result's config as the model, not a measurement."""
        from ismc.hardware.robots import plant
        lab = plant(self.robot)
        g = self.odometry_geometry
        robot = dataclasses.replace(lab.robot, wheel_radius_right=g.wheel_radius,
                                    wheel_radius_left=g.wheel_radius, axle_length=g.axle_length)
        return dataclasses.replace(lab, robot=robot, sensors=dataclasses.replace(lab.sensors, encoder_ppr=g.ppr))

    def speed_gains(self) -> tuple[int, int, int]:
        """(Kp, Ki, Kd) of the model's firmware speed PID, the values sent with ``A`` (2.5: ``H``)."""
        si = self.plant_model().speed_interface
        return (int(si.fw_kp), int(si.fw_ki), int(si.fw_kd))

    def simulation_config(self) -> SimulationConfig:
        """The same run as a `SimulationConfig` (q(0) = 0, at rest), to simulate or to store;
        its metric window is every command's default (40 s, or half a run of up to 40 s: the
        default 20-s drive reports the error over t >= 10 s)."""
        from ismc.simulation.metrics import default_transient
        return SimulationConfig(plant=self.plant_model(), controller=self.controller_config(),
                                reference=self.reference, ts=self.ts, t_end=self.t_end,
                                initial_pose=(0.0, 0.0, 0.0), max_error=self.max_error,
                                transient_s=default_transient(self.t_end))

    def feasibility(self) -> dict:
        """`Reference.feasibility` for the robot's speed, acceleration and torque limits over
        [0, t_end]."""
        plant = self.plant_model()
        return self.reference.feasibility(plant.robot, L=self.controller_config().lookahead, t_end=self.t_end,
                                          torque_limit=plant.actuator.torque_limit)


class Odometry:
    """Dead reckoning from the (left, right) counters, midpoint rule:
    ds = (dr + dl) / 2, dtheta = (dr - dl) / axle, x += ds cos(theta + dtheta / 2), ...
    with d = pulses * 2 pi R / ppr; counters differenced across the 32-bit wrap."""

    def __init__(self, geometry: Geometry, counts, pose=(0.0, 0.0, 0.0)):
        self.g = geometry
        self.pose = [float(v) for v in pose]
        self.last = tuple(counts)

    def update(self, counts) -> tuple[float, float]:
        """Fold in a new (left, right) reading; returns (ds [m], dtheta [rad]) since the last."""
        g = self.g
        dl = P.pulses_to_distance(P.counter_delta(counts[0], self.last[0]), wheel_radius=g.wheel_radius, ppr=g.ppr)
        dr = P.pulses_to_distance(P.counter_delta(counts[1], self.last[1]), wheel_radius=g.wheel_radius, ppr=g.ppr)
        self.last = tuple(counts)
        ds = 0.5 * (dr + dl)
        dth = (dr - dl) / g.axle_length
        mid = self.pose[2] + 0.5 * dth
        self.pose[0] += ds * math.cos(mid)
        self.pose[1] += ds * math.sin(mid)
        self.pose[2] += dth
        return ds, dth


@dataclass
class DriveRun:
    """What a run did: record (n_samples + 1, N_REC) like a simulation's, samples_done
    (commands applied), status ("ok" or the fault's kind), message (one line), stop (how the
    robot was stopped, one line), timing (per-sample arrays and misses), exit_code."""

    config: DriveConfig     # the run's configuration
    record: np.ndarray
    samples_done: int
    status: str
    message: str
    stop: str
    timing: dict
    exit_code: int


EXIT_OK, EXIT_FAULT, EXIT_BAD_INPUT, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143


class _Stop(Exception):
    def __init__(self, kind, message):
        super().__init__(message)
        self.kind = kind


@contextlib.contextmanager
def _signals_held():
    """Ignore SIGINT and SIGTERM while the robot is being stopped (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def run_drive(driver, config: DriveConfig, *, clock=time.monotonic, sleep=time.sleep, sink=None) -> DriveRun:
    """Run `config` on the robot behind `driver` (a `KoalaDriver`) in real time; never raises
    for a fault of the robot or the link, and always stops the robot (see the module doc).
    sink(k, row), if given, receives every sample's record row as soon as it is complete (a
    `recording.RecordStream` writes it to disk); an exception from it stops the run."""
    d = getattr(driver, "dialect", P.KOALA)
    if d.name != config.robot:
        raise ParameterError(f"the driver speaks the {d.title} dialect ({d.name}) but the run is "
                             f"configured for robot {config.robot!r}: give DriveConfig(robot={d.name!r})")
    baud = getattr(driver, "baud", None)
    problem = None if baud is None else line_budget_problem(config, baud)
    if problem is not None:
        raise ParameterError(problem)
    n = config.n_samples
    ts = config.ts
    ctrl = config.controller_config()
    stepper = StepController(ctrl, config.reference, ts=ts)
    rec = np.full((n + 1, L.N_REC), np.nan)
    tim = {k: np.full(n + 1, np.nan) for k in ("start_late_s", "h_s", "d_s", "compute_s", "end_late_s")}
    misses: list[dict] = []
    status, message, code = "ok", f"completed {n} samples", EXIT_OK
    done = 0
    # load the compiled controller before the clock starts
    warm = stepper.init(0.0, np.zeros(5))
    stepper.update(0.0, np.zeros(5), warm)
    t0 = None
    try:
        if not config.keep_gains:
            driver.set_speed_gains(*config.speed_gains())
        driver.reset_counters()
        odo = Odometry(config.odometry_geometry, driver.read_counters())
        state = None
        t0 = clock() + ts  # first sample one period from now
        for k in range(n + 1):
            deadline = t0 + k * ts
            wait = deadline - clock()
            if wait > 0:
                sleep(wait)
            start = clock()
            tim["start_late_s"][k] = start - deadline
            counts = driver.read_counters()
            t_h = clock()
            ds, dth = odo.update(counts)
            v, w = (0.0, 0.0) if k == 0 else (ds / ts, dth / ts)
            meas = np.array([*odo.pose, v, w])
            t = k * ts
            if state is None:
                state = stepper.init(t, meas)
            cmd, state, info = stepper.update(t, meas, state)
            units = [P.clip_units(P.speed_to_units(float(c), d.speed_unit), d.max_units)[0]
                     for c in cmd]  # (right, left)
            t_c = clock()
            row = rec[k]
            row[L.R_T] = t
            row[L.R_CMD:L.R_CMD + 2] = [u * d.speed_unit for u in units]
            yd, _, _ = config.reference.evaluate(t)
            row[L.R_YD:L.R_YD + 2] = yd
            row[L.R_E:L.R_E + 2] = info["e"]
            row[L.R_Y:L.R_Y + 2] = yd + info["e"]
            record_info(row, meas, info)
            tim["h_s"][k] = t_h - start
            tim["compute_s"][k] = t_c - t_h
            if sink is not None:
                sink(k, row)
            err = float(np.hypot(*info["e"]))
            if err > config.max_error:
                raise _Stop("tracking-error", f"tracking error {err:.3f} m at t = {t:.2f} s exceeds "
                            f"the bound {config.max_error:g} m (--max-error)")
            if k == n:  # the last row's command is computed, never applied (as in a simulation)
                tim["end_late_s"][k] = clock() - deadline
                break
            driver.set_speeds(units[1], units[0])
            end = clock()
            done = k + 1
            tim["d_s"][k] = end - t_c
            tim["end_late_s"][k] = end - deadline
            if end > deadline + ts:
                misses.append({"sample": k, "t_s": t, "late_s": end - deadline - ts})
                if len(misses) > config.miss_budget:
                    raise _Stop("missed-deadlines", f"{len(misses)} missed deadlines exceed the budget "
                                f"of {config.miss_budget} (--miss-budget); the last, sample {k}, ended "
                                f"{end - deadline:.3f} s after its start deadline (period {ts:g} s)")
            if k % config.sensor_every == 0:
                _check_sensors(driver, config, t)
    except _Stop as exc:
        status, message, code = exc.kind, str(exc), EXIT_FAULT
    except KoalaProtocolError as exc:
        status, message, code = exc.kind, str(exc), EXIT_FAULT
    except KeyboardInterrupt:
        status, message, code = "interrupted", "interrupted (SIGINT / Ctrl-C)", EXIT_SIGINT
    except Terminated:
        status, message, code = "terminated", "terminated (SIGTERM)", EXIT_SIGTERM
    except Exception as exc:  # anything else: stop the robot first, report it in one line
        status, message, code = "error", f"{type(exc).__name__}: {' '.join(str(exc).split())}", EXIT_FAULT
    finally:
        with _signals_held():
            try:
                speeds = driver.stop()
                stop = f"robot stopped: D,0,0 sent, speeds read back {speeds[0]}, {speeds[1]}"
            except KoalaProtocolError as exc:
                stop = str(exc)
                if code == EXIT_OK:
                    status, message, code = exc.kind, str(exc), EXIT_FAULT
    timing = _timing_report(tim, misses, done, ts, driver, config, t0 is not None)
    return DriveRun(config=config, record=rec, samples_done=done, status=status, message=message,
                    stop=stop, timing=timing, exit_code=code)


def line_budget_problem(config: DriveConfig, baud: int) -> str | None:
    """Why a sample cannot hold its exchanges at `baud`, or None if it can: the shortest line
    time of H (2.5: P) and D plus, on a sample that reads the sensors, the obstacle sensors' and
    the battery's reads, each reply as short as it can be (every field one digit), against Ts.
    A run that fails it would miss a deadline at every sensor sample, whatever the host."""
    d = config.dialect
    reads = []
    if config.robot == "koala" and config.stop_proximity is not None:
        reads.append(("N (--stop-proximity)", (d.letters["sensors"],)))
    if config.robot == "koala25" and config.stop_distance is not None:
        reads.append(("G (--stop-distance)", (d.letters["sensors"],)))
    if config.min_battery is not None:
        battery = (d.letters["battery"], 0) if config.robot == "koala" else (d.letters["battery"],)
        reads.append((f"{battery[0]} (--min-battery)", battery))

    def line(rate: int, commands) -> float:
        return sum(P.exchange_time(d.command(*c), d.reply(c[0], *([0] * d.reply_fields.get(c[0], 0))), rate,
                                   d.bits_per_char) for c in commands)

    every = ((d.letters["read_counters"],), (d.letters["set_speeds"], 0, 0))
    sample = every + tuple(c for _, c in reads)
    if not reads or line(baud, sample) <= config.ts:
        return None
    # a rate to suggest: one whose shortest line time leaves half the period to longer replies
    # and to the host
    fits = [b for b in P.BAUD_RATES if b > baud and line(b, sample) <= 0.5 * config.ts]
    flags = " and ".join(n.split("(")[1].rstrip(")") + " 0" for n, _ in reads)
    return (f"at {baud} baud a sample that reads {' and '.join(n for n, _ in reads)} needs at least "
            f"{1e3 * line(baud, sample):.0f} ms of line time ({1e3 * line(baud, every):.0f} ms of them "
            f"{d.letters['read_counters']} and D), more than the period {1e3 * config.ts:.0f} ms: "
            + (f"give --baud {fits[0]} (the robot set to it), or " if fits else "") + f"turn the reads off ({flags})")


def _check_sensors(driver, config: DriveConfig, t: float) -> None:
    """Read the obstacle sensors and the battery as configured; a stop (_Stop) if an obstacle
    is near or the battery low."""
    if config.robot == "koala25" and config.stop_distance is not None:
        dist = driver.read_distances()
        seen = [(v, i) for i, v in enumerate(dist) if v < 1000]  # 1000 nothing seen, 2000 disabled
        if seen:
            v, i = min(seen)
            if v < config.stop_distance:
                near = "under 25 cm" if v == 0 else f"{v} cm"
                raise _Stop("obstacle", f"ultrasonic sensor {i + 1} reads {near} at t = {t:.2f} s, "
                            f"nearer than the threshold {config.stop_distance} cm (--stop-distance)")
    if config.robot == "koala" and config.stop_proximity is not None:
        prox = driver.read_proximity()
        i = int(np.argmax(prox))
        if prox[i] >= config.stop_proximity:
            raise _Stop("obstacle", f"proximity sensor {i + 1} reads {prox[i]} at t = {t:.2f} s, at or "
                        f"above the threshold {config.stop_proximity} (--stop-proximity)")
    if config.min_battery is not None:
        volts = driver.read_battery()
        if volts < config.min_battery:
            raise _Stop("battery", f"battery {volts:.2f} V at t = {t:.2f} s is below the minimum "
                        f"{config.min_battery:g} V (--min-battery)")


def _stats(a: np.ndarray) -> dict:
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()),
            "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def _timing_report(tim, misses, done, ts, driver, config, started) -> dict:
    exch = tim["h_s"] + tim["d_s"]
    baud = getattr(driver, "baud", None)
    d = config.dialect
    bits = d.bits_per_char
    read = d.letters["read_counters"]
    # from the robot executing H (its last command byte in) to it holding the new D set-point
    # (its last command byte in): the exchanges minus the H command's and the D reply's line time
    latency = (exch + tim["compute_s"] - P.frame_time(len(d.command(read)) + len(d.reply("D")), baud, bits)
               if baud else exch * np.nan)
    # line time of one sample's exchanges at this baud (typical reply lengths of this run)
    line = None
    if getattr(driver, "transcript", None):
        hs = [(s, r) for _, s, r, _ in driver.transcript if s.startswith(read.encode())]
        ds = [(s, r) for _, s, r, _ in driver.transcript if s.startswith(b"D")]
        if hs and ds:
            line = float(np.median([P.exchange_time(s, r, driver.baud, bits) for s, r in hs]) +
                         np.median([P.exchange_time(s, r, driver.baud, bits) for s, r in ds]))
    return {
        "ts_s": ts,
        "baud": baud,
        "robot": d.name,
        "started": started,
        "samples_done": done,
        "definitions": {
            "start_late_s": "time from a sample's deadline t0 + k Ts to the start of its H exchange",
            "h_s": "duration of the H exchange (read counters)",
            "compute_s": "odometry + control law",
            "d_s": "duration of the D exchange (send speeds)",
            "exchange_s": "h_s + d_s",
            "end_late_s": "time from the deadline to the end of the D exchange",
            "latency_s": "from the robot reading its counters (H) to it taking the new speeds (D): "
                         "h_s + compute_s + d_s minus the line time of 'H\\n' and 'd\\r\\n'; the "
                         "simulator's Link.command_latency",
            "line_time_s": "line time (8-N-2; Koala 2.5: 8-N-1) of a typical H (2.5: P) + D exchange "
                           "at this baud, the floor of exchange_s",
            "missed": "samples whose D exchange ended after the next deadline",
        },
        "line_time_s": line,
        "exchange_s": _stats(exch),
        "start_late_s": _stats(tim["start_late_s"]),
        "end_late_s": _stats(tim["end_late_s"]),
        "latency_s": _stats(latency),
        "compute_s": _stats(tim["compute_s"]),
        "missed": misses,
        "miss_budget": config.miss_budget,
        "per_sample": {k: v for k, v in tim.items()} | {"exchange_s": exch},
    }


def drive_result(run: DriveRun):
    """The run as a `SimulationResult` (record columns of `ismc.io.store.RECORD_COLUMNS`): true
    state NaN; y, e measured (odometry); config = `DriveConfig.simulation_config()`, the model."""
    from ismc.simulation.metrics import compute_metrics
    from ismc.simulation.result import SimulationResult

    cfg = run.config.simulation_config()
    status = "ok" if run.status == "ok" else f"stopped: {run.status}"
    res = SimulationResult(record=run.record.copy(), config=cfg, status=status,
                           samples_done=run.samples_done)
    metrics = compute_metrics(res)
    metrics.pop("transient_s")
    return SimulationResult(record=run.record.copy(), config=cfg, status=status,
                            samples_done=run.samples_done, kernel_metrics=metrics)


def save_drive(run: DriveRun, directory) -> None:
    """Write the result (`ismc.io.store.save_result`), `timing.json` and `drive.json`."""
    from ismc.io.store import save_result, write_json_atomic

    directory = save_result(drive_result(run), directory)
    write_json_atomic(directory / "timing.json", run.timing)
    write_json_atomic(directory / "drive.json", {
        "status": run.status, "message": run.message, "stop": run.stop, "exit_code": run.exit_code,
        "samples_done": run.samples_done,
        "record_provenance": {
            "state columns (x ... tau_l)": "NaN: the true state of a real robot is not known",
            "y1, y2, e1, e2": "measured: from odometry, what the controller saw",
            "cmd_r, cmd_l": f"the rim speeds sent, whole units of {run.config.dialect.speed_unit * 1e3:.4g} mm/s, in m/s",
            "config.plant": (f"the model the run is rehearsed on (ismc.hardware.robots.plant({run.config.robot!r})), "
                             "not an identification of this robot"),
        },
        "feasibility": run.config.feasibility(),
    })
