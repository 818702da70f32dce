"""The speed path's lead, identified: the on-board speed loop's ramp lag T from a short run.

A speed robot's host integrates the law's pseudo-acceleration into set-points led by T, the
ramp lag of what lies between the host's set-point and the wheels (`speed_command`: a loop that
follows a ramp set-point r(t) at r(t - T) realizes the acceleration from t_k on when the
set-point is led by T u). `ismc.experiments.scenarios.speed_path` computes T from the Koala
firmware's documented gains (0.112 s); this module measures it on the robot instead:

1. the run (`identify`): speed set-point ramps in the robot's integer units, both wheels alike
   (0 -> peak -> 0), then opposite (left backwards, right forwards, 0 -> peak -> 0), sent every
   `period` [s]; the position counters are read after each set-point;
2. the fit (`fit_ramp_lag`, pure numpy): over each counter interval i, the set-point's mean
   cbar_i (the staircase actually sent, integrated exactly between its send times) and the
   measured speed v_i = (counts_i+1 - counts_i) / dt_i, both in pulses/s, stamped at the
   interval. On the steady part of a ramp of slope a (after `settle` seconds) a loop that runs
   T behind it has cbar_i - v_i = a T, so T is the least-squares solution of
   e_i = a_i T weighted by dt_i:  T = sum(dt a e) / sum(dt a^2).

Why this is robust to the quantization. The counter's +-1 pulse cancels between neighbouring
intervals (sum dt_i v_i telescopes to the travel over the window), so it enters T once per
window: 1 pulse / (a x window) ~ 0.5 ms for the defaults (a = 0.3 m/s^2, 1.1 s ramps, 0.4 s
settle, 4 windows per wheel). The set-points are integers (4.5 mm/s); the fit compares the
speed with the staircase actually sent, not with the ideal ramp, so the rounding is not taken
for lag: what remains is the loop's response to the rounding's zero-mean sawtooth, bounded by
tau x 0.5 unit over the window, a relative error of 0.5 unit / (ramp change over the window,
~45 units) ~ 1 % of T.

What T includes. Times are the host's: a set-point is stamped when the host sends it, a
counter reading when the robot takes it. So T is everything from the host's write to the
wheel speed at constant acceleration: the loop's ramp lag, the command's line time and, on a
robot whose loop takes its set-point at its next 10-ms tick, that tick's wait; on the simulated
plant (`SimulatedRobot`), the plant's command latency and its tick grid as the simulator runs
them. That is the lead the host needs. The hold of the host's own sample is not in T (the fit
uses the staircase as sent; `speed_command` adds Ts itself).

    from ismc.control.identify import SimulatedRobot, identify
    ident = identify(SimulatedRobot(koala_speed()), source="plant koala-speed")
    ident.save("lead.toml");  Identification.load("lead.toml").ramp_lag
    speed_path(ctrl, plant, lead=ident)

`ismc identify --plant SCENARIO | --port PATH [--out FILE]` is the command line.
"""
from __future__ import annotations

import dataclasses
import datetime
import math
from collections import deque
from pathlib import Path

import numpy as np

from ismc.errors import ParameterError, fmt_value
from ismc.schema import NonNegative, Positive, field_error, params
from ismc.simulation.layout import X_PHI_L, X_PHI_R

__all__ = ["RampSettings", "Identification", "SimulatedRobot", "PortRobot", "identify", "fit_ramp_lag",
           "lead_seconds", "MAX_LEAD", "SUFFIXES"]

#: Largest lead [s] accepted from a file or the command line: a ramp lag beyond 2 s is no speed
#: loop a host could drive through (koala-speed's is 0.11 s; a quarter of its Ki, 0.46 s).
MAX_LEAD = 2.0
#: Formats of an identification file, by suffix.
SUFFIXES = (".toml", ".json")
_TABLE = "identification"
#: Segments of the run: (left sign, right sign, +1 ramp up / -1 ramp down).
SEGMENTS = ((1, 1, 1), (1, 1, -1), (-1, 1, 1), (-1, 1, -1))


@params
class RampSettings:
    """The identification run: ramps of `accel` [m/s^2] of rim speed from 0 to `peak` [m/s] and
    back, both wheels alike then opposite; set-points every `period` [s]; the fit skips the
    first `settle` [s] of each ramp (the loop's transient); `rest` [s] at 0 before and after.
    peak must be below the robot's speed limit and each ramp must last longer than settle plus
    five periods (checked by `check`, which knows the robot)."""

    accel: Positive = 0.3       # [m/s^2]
    peak: Positive = 0.34       # [m/s] (Koala: 76 of its 127 units)
    settle: NonNegative = 0.4   # [s]
    period: Positive = 0.02     # [s]
    rest: NonNegative = 0.2     # [s]

    @property
    def ramp_time(self) -> float:
        """Duration of one ramp, peak / accel [s]."""
        return self.peak / self.accel

    def check(self, speed_limit: float) -> "RampSettings":
        """self, or a one-line ParameterError naming the field and the accepted range."""
        if not self.peak < speed_limit:
            raise field_error(self, "peak", f"must be in (0, {speed_limit:g}) m/s (below the robot's speed "
                                            f"limit), got {fmt_value(self.peak)}")
        if self.period > 0.5:
            raise field_error(self, "period", f"must be in (0, 0.5] s, got {fmt_value(self.period)}")
        if self.settle > 10.0 or self.rest > 10.0:
            name = "settle" if self.settle > 10.0 else "rest"
            raise field_error(self, name, f"must be in [0, 10] s, got {fmt_value(getattr(self, name))}")
        need = self.settle + 5 * self.period
        if not self.ramp_time > need:
            raise field_error(self, "accel", f"must be in (0, {self.peak / need:g}) m/s^2: a ramp (peak over accel, "
                                             f"{self.ramp_time:g} s) must outlast settle + 5 periods ({need:g} s), "
                                             f"got {fmt_value(self.accel)}")
        if self.ramp_time > 60.0:
            raise field_error(self, "accel", f"must be at least {self.peak / 60.0:g} m/s^2 (a ramp of at most "
                                             f"60 s), got {fmt_value(self.accel)}")
        return self


# --------------------------------------------------------------------------- the result

@dataclasses.dataclass(frozen=True, kw_only=True)
class Identification:
    """What an identification run found: `ramp_lag` T [s] (the lead for `speed_path`), the fit's
    rms `residual` [m/s of rim speed], the number of counter intervals fitted (`samples`), the
    lag of each ramp (`segment_lags`: alike up, alike down, opposite up, opposite down [s]),
    where it came from (`source`: "plant SCENARIO" or "port PATH"), when (`date`, ISO 8601
    UTC), by which `version` of ismc, and the run's `settings`."""

    ramp_lag: float
    residual: float
    samples: int
    segment_lags: tuple[float, ...]
    source: str
    date: str
    version: str
    settings: RampSettings

    def to_dict(self) -> dict:
        """Plain data (what the file's [identification] table holds)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["segment_lags"] = list(self.segment_lags)
        d["settings"] = dataclasses.asdict(self.settings)
        return d

    @classmethod
    def from_dict(cls, data, *, where: str = "identification") -> "Identification":
        """From plain data (a file's [identification] table); a one-line ParameterError naming
        `where`, the field and what it accepts otherwise."""
        if not isinstance(data, dict):
            raise ParameterError(f"{where} must be a table, got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [n for n in names if n not in data]
        extra = sorted(set(data) - set(names))
        if missing or extra:
            what = (f"lacks {', '.join(missing)}" if missing else "") + ("; " if missing and extra else "") + \
                   (f"has unknown key(s) {', '.join(extra)}" if extra else "")
            raise ParameterError(f"{where} {what} (its keys: {', '.join(names)})")

        def number(name, lo, hi, value):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
                raise ParameterError(f"{where}.{name} must be a number in [{lo:g}, {hi:g}], got {fmt_value(value)}")
            return float(value)

        lag = number("ramp_lag", -MAX_LEAD, MAX_LEAD, data["ramp_lag"])
        residual = number("residual", 0.0, 100.0, data["residual"])
        samples = data["samples"]
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ParameterError(f"{where}.samples must be an integer >= 1, got {fmt_value(samples)}")
        segs = data["segment_lags"]
        if not isinstance(segs, list) or len(segs) > 16:
            raise ParameterError(f"{where}.segment_lags must be a list of at most 16 numbers, got {fmt_value(segs)}")
        segs = tuple(number("segment_lags", -100.0, 100.0, v) if v == v else math.nan for v in segs)
        for name in ("source", "date", "version"):
            if not isinstance(data[name], str) or len(data[name]) > 1000:
                raise ParameterError(f"{where}.{name} must be a string (at most 1000 characters), "
                                     f"got {fmt_value(data[name])}")
        st = data["settings"]
        if not isinstance(st, dict):
            raise ParameterError(f"{where}.settings must be a table, got {type(st).__name__}")
        try:
            settings = RampSettings(**st)
        except ParameterError as exc:
            raise ParameterError(f"{where}.settings: {exc}") from None
        return cls(ramp_lag=lag, residual=residual, samples=samples, segment_lags=segs, source=data["source"],
                   date=data["date"], version=data["version"], settings=settings)

    def save(self, path) -> Path:
        """Write to `path` (.toml or .json) atomically: the whole file, or the old one untouched."""
        p = _check_suffix("path", path)
        if p.suffix == ".json":
            from ismc.io.store import write_json_atomic
            return write_json_atomic(p, {_TABLE: _finite(self.to_dict())})
        from ismc.io.tomlfile import write_toml
        return write_toml(p, {_TABLE: _finite(self.to_dict())},
                          header="ismc identify: the speed path's lead (docs/identify.md)")

    @classmethod
    def load(cls, path) -> "Identification":
        """Read a file written by `save`; one-line ParameterError naming the file otherwise."""
        p = _check_suffix("path", path)
        if p.suffix == ".json":
            import json
            try:
                if p.is_file() and p.stat().st_size > 1_000_000:
                    raise ParameterError(f"{str(p)!r} is larger than an identification file can be (1 MB)")
                data = json.loads(p.read_text(encoding="utf-8"))
            except FileNotFoundError:
                raise ParameterError(f"{str(p)!r}: no such file") from None
            except IsADirectoryError:
                raise ParameterError(f"{str(p)!r} is a directory; give an identification file (.toml or .json)") from None
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ParameterError(f"{str(p)!r} is not JSON: {' '.join(str(exc).split())}") from None
            except OSError as exc:
                raise ParameterError(f"{str(p)!r} cannot be read: {exc.strerror or exc}") from None
        else:
            from ismc.io.tomlfile import read_toml
            data, _ = read_toml(p)
        if not isinstance(data, dict) or _TABLE not in data:
            raise ParameterError(f"{str(p)!r} has no [{_TABLE}] table: not a file of `ismc identify --out`")
        return cls.from_dict(data[_TABLE], where=f"{p}: {_TABLE}")


def _finite(d: dict) -> dict:
    """NaN (a segment without steady samples) stored as the string "nan" (TOML/JSON-safe)."""
    d = dict(d)
    d["segment_lags"] = [v if math.isfinite(v) else "nan" for v in d["segment_lags"]]
    return d


def _check_suffix(name: str, path) -> Path:
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ParameterError(f"{name} {str(p)!r} must end in {' or '.join(SUFFIXES)} (the file's format)")
    return p


def lead_seconds(value) -> float:
    """A lead from the command line or an experiment file: a number of seconds in [0, MAX_LEAD],
    or the path of an identification file (its ramp_lag, which must be in that range too).
    An Identification is taken as is."""
    if isinstance(value, Identification):
        lag, where = value.ramp_lag, f"identification of {value.source}"
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        lag, where = float(value), None
    elif isinstance(value, (str, Path)):
        try:
            lag, where = float(str(value)), None
        except ValueError:
            if Path(value).suffix.lower() not in SUFFIXES:
                raise ParameterError(f"speed_lead must be a number of seconds in [0, {MAX_LEAD:g}] or an "
                                     f"identification file (.toml or .json), got {fmt_value(str(value))}") from None
            ident = Identification.load(value)
            lag, where = ident.ramp_lag, str(value)
    else:
        raise ParameterError(f"speed_lead must be a number of seconds in [0, {MAX_LEAD:g}] or an identification "
                             f"file, got {fmt_value(value)}")
    if not (math.isfinite(lag) and 0.0 <= lag <= MAX_LEAD):
        src = f" (the ramp_lag of {where})" if where else ""
        raise ParameterError(f"speed_lead must be in [0, {MAX_LEAD:g}] s, got {fmt_value(lag)}{src}")
    return lag


# --------------------------------------------------------------------------- the fit

def _staircase_integral(times, values, t):
    """The integral from times[0] to t of the piecewise-constant signal that is values[k] from
    times[k] on (0 before times[0])."""
    times = np.asarray(times, float)
    values = np.asarray(values, float)
    cum = np.concatenate([[0.0], np.cumsum(values[:-1] * np.diff(times))])
    k = np.searchsorted(times, t, side="right") - 1
    inside = k >= 0
    kk = np.clip(k, 0, None)
    return np.where(inside, cum[kk] + values[kk] * (np.asarray(t, float) - times[kk]), 0.0)


def fit_ramp_lag(set_times, set_points, read_times, counts, windows):
    """Least-squares ramp lag T [s] of one or more wheels.

    Parameters
    ----------
    set_times : (n,) array
        When each set-point was sent [s], increasing.
    set_points : (n, w) array
        The set-points sent, per wheel, in pulses/s (units times the robot's pulses per unit
        per second), held until the next.
    read_times : (m,) array
        When each counter reading was taken [s], increasing.
    counts : (m, w) array
        The position counters [pulses] read then.
    windows : sequence of (t0, t1, slopes)
        The steady parts of the ramps: intervals inside [t0, t1] are fitted, with the ramp's
        slope per wheel (w,) [pulses/s^2].

    Returns
    -------
    (T [s], rms residual [pulses/s], intervals fitted, (T of each window [s], NaN if empty))
    """
    set_times = np.asarray(set_times, float)
    sp = np.atleast_2d(np.asarray(set_points, float).T).T
    rt = np.asarray(read_times, float)
    c = np.atleast_2d(np.asarray(counts, float).T).T
    if sp.shape[0] != set_times.size or c.shape[0] != rt.size or sp.shape[1] != c.shape[1]:
        raise ParameterError(f"fit_ramp_lag: set_points {sp.shape} / counts {c.shape} do not match their times "
                             f"({set_times.size}, {rt.size}) or each other's wheels")
    if np.any(np.diff(set_times) < 0) or np.any(np.diff(rt) <= 0):
        raise ParameterError("fit_ramp_lag: set_times must be nondecreasing and read_times increasing")
    dt = np.diff(rt)
    v = np.diff(c, axis=0) / dt[:, None]
    cbar = np.stack([np.diff(_staircase_integral(set_times, sp[:, j], rt)) for j in range(sp.shape[1])], axis=1)
    cbar /= dt[:, None]
    e = cbar - v                                      # = a T on a steady ramp
    num = den = 0.0
    rows, per_window = [], []
    for t0, t1, slopes in windows:
        a = np.broadcast_to(np.asarray(slopes, float), (sp.shape[1],))
        sel = (rt[:-1] >= t0) & (rt[1:] <= t1)
        w = dt[sel][:, None] * np.ones_like(a)
        n_w = float(np.sum(w * a * e[sel]))
        d_w = float(np.sum(w * a * a))
        per_window.append(n_w / d_w if d_w > 0 else math.nan)
        num += n_w
        den += d_w
        rows.append((sel, a))
    if den <= 0.0:
        raise ParameterError("fit_ramp_lag: no counter interval lies in a steady ramp window "
                             "(a longer ramp, a shorter settle or more frequent readings)")
    T = num / den
    sq = wt = 0.0
    n = 0
    for sel, a in rows:
        r = e[sel] - a * T
        sq += float(np.sum(dt[sel][:, None] * r * r))
        wt += float(np.sum(dt[sel])) * a.size
        n += int(np.sum(sel))
    return T, math.sqrt(sq / wt), n, tuple(per_window)


# --------------------------------------------------------------------------- the robots

class SimulatedRobot:
    """A simulated speed robot on a virtual clock, as the simulator's speed path has it: the
    plant's on-board loop ("pid", "pi": `ismc.hardware.emulated_plant.EmulatedPlant`, the
    kernel's loop ticking every loop_period; "lag": the compiled plant's first-order lag,
    `ismc.simulation.openloop.OpenLoop`, switching at the exact instant as the kernel does),
    set-points acting plant.link.command_latency after they are sent, rounded and clamped to
    the interface's units, counters read instantly.

    Parameters
    ----------
    plant : Plant
        A plant with an enabled speed interface and encoders (encoder_ppr > 0).
    """

    def __init__(self, plant):
        from ismc.models.plant import Plant
        if not isinstance(plant, Plant):
            raise ParameterError(f"plant must be a Plant, got {type(plant).__name__}")
        si = plant.speed_interface
        if not si.enabled:
            raise ParameterError("plant.speed_interface.enabled must be True: identification needs a robot that "
                                 "takes speed set-points (scenario koala-speed), got a torque-commanded plant")
        if plant.sensors.encoder_ppr <= 0:
            raise ParameterError(f"plant.sensors.encoder_ppr must be > 0 (the counters are the encoders), "
                                 f"got {plant.sensors.encoder_ppr}")
        self.plant = plant
        r = plant.robot
        ppr = plant.sensors.encoder_ppr
        self.pulse = (2 * math.pi * r.wheel_radius_left / ppr, 2 * math.pi * r.wheel_radius_right / ppr)  # (l, r)
        self.unit_rate = tuple(si.unit / p for p in self.pulse)   # [pulses/s per unit] (left, right)
        self.unit = si.unit
        self.max_units = si.max_units
        self.latency = plant.link.command_latency
        self.t = 0.0
        self._queue: deque = deque()
        if si.ticks_on_board:
            from ismc.hardware.emulated_plant import EmulatedPlant
            self._emu = EmulatedPlant(plant)
            self._ol = None
        else:
            from ismc.models.layers import pulses
            from ismc.simulation.openloop import OpenLoop
            from ismc.simulation.timing import plant_max_step
            self._emu = None
            self._ol = OpenLoop(plant, r)
            self._x = self._ol.initial_state()
            self._u = (0.0, 0.0)                      # held rim speeds (right, left) [m/s]
            self._h = plant_max_step(plant, 0.005)
            self._pulses = pulses
            self._ppr = float(ppr)

    @property
    def speed_limit(self) -> float:
        """Largest rim speed a set-point can express [m/s]."""
        return self.unit * self.max_units

    def now(self) -> float:
        """The virtual clock [s]."""
        return self.t

    def send(self, left: int, right: int) -> float:
        """Send the set-point (left, right) [units] now; returns the send time [s]."""
        lr = tuple(int(max(-self.max_units, min(self.max_units, u))) for u in (left, right))
        self._queue.append((self.t + self.latency, lr))
        return self.t

    def read(self) -> tuple[float, int, int]:
        """(time [s], left, right counters [pulses]) now."""
        if self._emu is not None:
            left, right = self._emu.counters()
        else:
            left = int(self._pulses(self._x[X_PHI_L], self._ppr))
            right = int(self._pulses(self._x[X_PHI_R], self._ppr))
        return self.t, left, right

    def wait_until(self, t: float) -> None:
        """Advance the plant to time t [s], each queued set-point acting at its time."""
        while self._queue and self._queue[0][0] <= t:
            at, (left, right) = self._queue.popleft()
            self._advance(at)
            if self._emu is not None:
                self._emu.set_speed_command(left, right)
            else:
                self._u = (right * self.unit, left * self.unit)
        self._advance(t)

    def _advance(self, t: float) -> None:
        if t <= self.t:
            return
        if self._emu is not None:
            self._emu.advance(t - self.t)
        else:
            while self.t < t - 1e-12:
                h = min(self._h, t - self.t)
                self._x = self._ol.step(self.t, self._x, h, *self._u)
                self.t += h
        self.t = t

    def close(self) -> None:
        """Stop (nothing to release on a simulated robot)."""


class PortRobot:
    """A Koala (or the emulator) on a serial port, through `ismc.hardware.driver.KoalaDriver`,
    on the host's monotonic clock. A set-point is stamped when the host starts its ``D``
    exchange; a counter reading (``H``) when its command has reached the robot (the exchange's
    start plus the command's line time at the baud rate)."""

    def __init__(self, port: str, *, baud: int | None = 9600, robot: str | None = None, timeout: float = 0.25,
                 koala_baud: int = 9600):
        from ismc.hardware import protocol as P
        from ismc.hardware.driver import KoalaDriver
        self._P = P
        # the dialect (pre-2.5 Koala or Koala 2.5) is the one the robot answers B in
        self.driver = KoalaDriver(port, baud=baud, robot=robot, timeout=timeout, koala_baud=koala_baud)
        d = self.driver.dialect
        self.baud = self.driver.baud
        self.unit = d.speed_unit
        self.max_units = d.max_units
        self.pulse = (d.pulse_length, d.pulse_length)
        self.unit_rate = (d.speed_unit / d.pulse_length,) * 2
        self._h_time = P.frame_time(len(d.command(d.letters["read_counters"])), self.baud, d.bits_per_char)
        self._last = None
        self._total = [0, 0]

    @property
    def speed_limit(self) -> float:
        """Largest rim speed a set-point can express [m/s] (127 units of 4.5 mm/s; on a
        Koala 2.5 490 of 1.108 mm/s)."""
        return self.unit * self.max_units

    def now(self) -> float:
        """The host's monotonic clock [s]."""
        import time
        return time.monotonic()

    def send(self, left: int, right: int) -> float:
        """``D,l,r`` [units]; returns the time the exchange started [s]."""
        import time
        t0 = time.monotonic()
        self.driver.set_speeds(int(left), int(right))
        return t0

    def read(self) -> tuple[float, int, int]:
        """``H`` (2.5: ``P``): (time the robot took it [s], left, right counters [pulses], unwrapped)."""
        import time
        t0 = time.monotonic()
        left, right = self.driver.read_counters()
        if self._last is not None:  # unwrap the 32-bit counters
            self._total[0] += self._P.counter_delta(left, self._last[0])
            self._total[1] += self._P.counter_delta(right, self._last[1])
        self._last = (left, right)
        return t0 + self._h_time, self._total[0], self._total[1]

    def wait_until(self, t: float) -> None:
        """Sleep until the monotonic clock reads t [s]."""
        import time
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    def close(self) -> None:
        """Stop the robot (D,0,0, verified) and close the port."""
        try:
            self.driver.stop()
        finally:
            self.driver.close()


# --------------------------------------------------------------------------- the run

def _profile(t: float, settings: RampSettings) -> tuple[int, float]:
    """(segment index or -1 at rest, speed [m/s]) of the plan at time t from its start."""
    t = t - settings.rest
    ramp = settings.ramp_time
    if t < 0.0 or t >= ramp * len(SEGMENTS):
        return -1, 0.0
    k = int(t // ramp)
    s = t - k * ramp
    up = SEGMENTS[k][2]
    speed = settings.accel * s if up > 0 else settings.peak - settings.accel * s
    return k, min(max(speed, 0.0), settings.peak)


def identify(robot, settings: RampSettings | None = None, *, source: str = "") -> Identification:
    """Run the ramps on `robot` (a `SimulatedRobot`, a `PortRobot`, or anything with their
    now / send / read / wait_until / unit / max_units / unit_rate / pulse) and fit T.
    The robot is left at set-point 0 (a port robot is not closed)."""
    from ismc import __version__
    settings = (settings or RampSettings()).check(robot.unit * robot.max_units)
    ramp = settings.ramp_time
    n_steps = int(math.ceil((2 * settings.rest + ramp * len(SEGMENTS)) / settings.period))
    t0 = robot.now()
    sends, reads = [], []
    try:
        for j in range(n_steps + 1):
            tj = t0 + j * settings.period
            robot.wait_until(tj)
            # the set-point held over [t_j, t_j+1) is the ramp at its middle, rounded to units
            k, speed = _profile((j + 0.5) * settings.period, settings)
            units = int(math.floor(speed / robot.unit + 0.5)) if k >= 0 and j < n_steps else 0
            left, right = units * SEGMENTS[k][0], units * SEGMENTS[k][1]
            ts = robot.send(left, right)
            sends.append((ts, left, right))
            reads.append(robot.read())
    finally:
        try:
            robot.send(0, 0)
        except Exception:  # noqa: BLE001 - the stop is the port robot's close(); do not mask the error
            pass
    s = np.array(sends, float)
    r = np.array(reads, float)
    rate_l, rate_r = robot.unit_rate
    set_points = np.stack([s[:, 1] * rate_l, s[:, 2] * rate_r], axis=1)            # [pulses/s]
    windows = []
    for k, (sl, sr, up) in enumerate(SEGMENTS):
        start = t0 + settings.rest + k * ramp
        slope_units = up * settings.accel / robot.unit                                 # [units/s]
        windows.append((start + settings.settle, start + ramp, (sl * slope_units * rate_l, sr * slope_units * rate_r)))
    T, res, n, per = fit_ramp_lag(s[:, 0], set_points, r[:, 0], r[:, 1:3], windows)
    pulse = 0.5 * (robot.pulse[0] + robot.pulse[1])
    return Identification(ramp_lag=T, residual=res * pulse, samples=n, segment_lags=per, source=source,
                          date=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                          version=__version__, settings=settings)
