"""References from data: waypoints, samples, a function of t, a CSV or Parquet file.

Every one of them is a `Tabulated` reference: the clamped C2 cubic spline through samples
(t_i, x_i, y_i) (`ismc.references.spline`), evaluated in the compiled kernel, by
`Reference.evaluate` and by the `StepController` with the same `evaluate_reference`. The
samples are its fields, so a config holding one serializes (`SimulationConfig.to_dict`, the
resolved experiment.toml) and runs again bit for bit without the file it came from.

- `from_samples(t, xy)`: interpolates the samples exactly; the end velocities are those of the
  parabola through the three end samples, unless given.
- `from_function(f, t_end, dt)`: f(t) -> (y_1, y_2) sampled every dt (f may be a `Reference`,
  e.g. a subclass that only defines `evaluate`); the end velocities from f itself.
- `from_waypoints(points, speed=... | times=...)`: a spline through the points, at rest at both
  ends. With `times` the times are the user's and an infeasible result is refused; with `speed`
  the times start from the chord lengths at that speed, then the whole time axis is scaled by
  one factor k so that the peak output speed is `speed` unless a limit binds first: the wheel
  rim speeds within margin * robot.max_speed, the rim accelerations within margin *
  max_wheel_accel, the nominal model's wheel torques within margin * torque_limit. Scaling the
  knots of a spline clamped at rest by k is the same spline in t / k (the spline's conditions
  are invariant), so speeds scale by 1 / k and accelerations and torques by 1 / k^2 exactly,
  and one scaling meets the limits.
- `from_file(path)`: a CSV (header row) or Parquet file with columns t, x, y (samples) or x, y
  (waypoints, with a `speed`); a bad file is refused in one line naming the column or row.

Time outside the samples: before the first sample the reference holds its first point at rest,
after the last its last point; `SimulationConfig` refuses a t_end beyond the last sample.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, ClassVar

import numpy as np
from pydantic import BeforeValidator

from ismc.errors import ParameterError, check_positive, fmt_value
from ismc.models.robot import RobotParams
from ismc.references import trajectories as T
from ismc.references.spline import TABLE_HEADER, pack_table
from ismc.schema import Pair, field_error, params

__all__ = ["Tabulated", "from_samples", "from_function", "from_waypoints", "from_file", "expand_reference_data",
           "KOALA_TORQUE_LIMIT", "MAX_ROWS"]

#: The koala-lab actuator's per-wheel torque limit [N m] (`ismc.experiments.scenarios.koala_lab`):
#: the time law's default torque bound.
KOALA_TORQUE_LIMIT = 0.3
#: The default rim acceleration bound [m/s^2], as `Reference.feasibility`'s.
MAX_WHEEL_ACCEL = 1.0
#: At most this many samples (the packed table is 9 floats a sample, per run of a batch).
MAX_ROWS = 100_000
#: How far the time law keeps under each limit.
MARGIN = 0.9
#: The time law's duration is rounded up to a whole number of this [s] (the paper's control
#: period, and `ismc drive`'s), so the default t_end (the duration) is a whole number of samples.
TIME_QUANTUM = 0.05


def _tuple(v):
    if isinstance(v, np.ndarray):
        return tuple(float(x) for x in v.ravel())
    return tuple(v) if isinstance(v, list) else v


Floats = Annotated[tuple[float, ...], BeforeValidator(_tuple)]


@params
class Tabulated(T.Reference):
    """The clamped C2 cubic spline through (t_i, x_i, y_i): y_d(t_i) = (x_i, y_i) exactly,
    y_d' = start_velocity at t_0 and end_velocity at t_n [m/s]. t [s] strictly increasing,
    at least 2 samples (at most `MAX_ROWS`); `source` says where they came from (a file name,
    "waypoints", "samples", "function"), for messages only."""

    kind: ClassVar[int] = T.TABLE
    name: ClassVar[str] = "table"
    t: Floats                   # sample times [s], strictly increasing
    x: Floats                   # y_d1 at the samples [m]
    y: Floats                   # y_d2 at the samples [m]
    start_velocity: Pair        # y_d'(t_0) [m/s]
    end_velocity: Pair          # y_d'(t_n) [m/s]
    source: str = "samples"     # where the samples came from (messages only)

    def __post_init__(self):
        n = len(self.t)
        for name in ("x", "y"):
            if len(getattr(self, name)) != n:
                raise field_error(self, name, f"must have as many samples as t ({n}), got {len(getattr(self, name))}")
        if not 2 <= n <= MAX_ROWS:
            raise field_error(self, "t", f"must hold 2 to {MAX_ROWS} samples, got {n}")
        t = np.asarray(self.t)
        bad = np.flatnonzero(np.diff(t) <= 0.0)
        if bad.size:
            i = int(bad[0]) + 1
            raise field_error(self, "t", f"must be strictly increasing: t[{i}] = {t[i]:g} s is not after "
                                         f"t[{i - 1}] = {t[i - 1]:g} s")
        packed = pack_table(t, np.stack([self.x, self.y], -1), self.start_velocity, self.end_velocity, T.TABLE)
        if not np.all(np.isfinite(packed)):  # finite samples this close in time overflow the spline
            raise field_error(self, "t", "gives a spline that is not finite (samples too close in time for "
                                         "their values): space them out")
        object.__setattr__(self, "_packed", packed)

    @property
    def duration(self) -> float:
        """The last sample's time [s]."""
        return float(self.t[-1])

    def vector(self) -> np.ndarray:
        """The packed table without its kind slot: (n, t_0, t_n, 0, 0, 0), then the knots and
        the coefficients (`ismc.references.spline`); `packing.reference_vector` puts the kind
        code back in slot 6."""
        p = self._packed
        return np.concatenate([p[:TABLE_HEADER - 1], p[TABLE_HEADER:]])

    def __repr__(self) -> str:  # a table of 2000 samples is not echoed whole
        return (f"Tabulated({len(self.t)} samples over [{self.t[0]:g}, {self.t[-1]:g}] s, "
                f"source={self.source!r})")


T.DATA_REFERENCES["table"] = Tabulated
T.KINDS[T.TABLE] = Tabulated


# --------------------------------------------------------------------------- checks

def _times(name: str, t) -> np.ndarray:
    try:
        a = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be numbers [s], got {fmt_value(t)}") from None
    if a.ndim != 1:
        raise ParameterError(f"{name} must be a 1-D sequence of times [s], got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ParameterError(f"{name}[{bad[0]}] must be a finite number of seconds, got {a[bad[0]]:g}")
    d = np.flatnonzero(np.diff(a) <= 0.0)
    if d.size:
        i = int(d[0]) + 1
        raise ParameterError(f"{name} must be strictly increasing: {name}[{i}] = {a[i]:g} s is not after "
                             f"{name}[{i - 1}] = {a[i - 1]:g} s")
    return a


def _points(name: str, xy, least: int) -> np.ndarray:
    try:
        a = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be (x, y) pairs of numbers [m], got {fmt_value(xy)}") from None
    if a.ndim != 2 or a.shape[1] != 2:
        raise ParameterError(f"{name} must have shape (N, 2), (x, y) pairs [m], got shape {a.shape}")
    if not least <= len(a) <= MAX_ROWS:
        raise ParameterError(f"{name} must hold {least} to {MAX_ROWS} points, got {len(a)}")
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        i, j = bad[0]
        raise ParameterError(f"{name}[{i}] must be finite (x, y) [m], got {'xy'[j]} = {a[i, j]:g}")
    return a


def _end_slope(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """y'(t[0]) of the parabola through the three samples (t[0:3], y[0:3]) (Lagrange's form);
    the chord's slope for two samples."""
    if len(t) == 2:
        return (y[1] - y[0]) / (t[1] - t[0])
    t0, t1, t2 = t[:3]
    return (y[0] * (2 * t0 - t1 - t2) / ((t0 - t1) * (t0 - t2)) + y[1] * (t0 - t2) / ((t1 - t0) * (t1 - t2))
            + y[2] * (t0 - t1) / ((t2 - t0) * (t2 - t1)))


def _pair(name: str, v) -> tuple[float, float]:
    a = np.asarray(v, dtype=float) if not isinstance(v, str) else np.array([])
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be 2 finite numbers (v_x, v_y) [m/s], got {fmt_value(v)}")
    return float(a[0]), float(a[1])


# --------------------------------------------------------------------------- constructors

def from_samples(t, xy, *, start_velocity=None, end_velocity=None, source: str = "samples") -> Tabulated:
    """The C2 spline through the samples xy (N, 2) [m] at times t (N,) [s], N >= 3, t strictly
    increasing. start_velocity / end_velocity (2,) [m/s]: y_d' at the ends (default: the
    parabola's through the three end samples).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 11)
    >>> ref = from_samples(t, np.stack([0.1 * t, 0.02 * t ** 2], -1))
    >>> ref.evaluate(3.0)[0].round(12), ref.evaluate(3.0)[1].round(12)   # a parabola is exact
    (array([0.3 , 0.18]), array([0.1 , 0.12]))
    """
    tt = _times("t", t)
    p = _points("xy", xy, 3)
    if len(p) != len(tt):
        raise ParameterError(f"xy must have one (x, y) per time: {len(tt)} times, got {len(p)} points")
    v0 = _end_slope(tt, p) if start_velocity is None else _pair("start_velocity", start_velocity)
    v1 = _end_slope(tt[::-1], p[::-1]) if end_velocity is None else _pair("end_velocity", end_velocity)
    return Tabulated(t=tt.tolist(), x=p[:, 0].tolist(), y=p[:, 1].tolist(),
                     start_velocity=tuple(float(v) for v in v0), end_velocity=tuple(float(v) for v in v1),
                     source=source)


def from_function(f, t_end: float, *, dt: float = 0.05) -> Tabulated:
    """f sampled every dt [s] over [0, t_end] and fitted by the C2 spline.

    f(t) -> (y_1, y_2) [m] for a float t [s], or a `Reference` (its `evaluate`: a user subclass
    that defines only `evaluate` is tracked this way). The end velocities are f's own: the
    reference's y_d', or 3-point one-sided differences of f with a step of 1e-4 s (error about
    1e-8 |y_d'''|). t_end must be a whole number of dt (within 1e-9)."""
    t_end = check_positive("t_end", t_end)
    dt = check_positive("dt", dt)
    n = round(t_end / dt)
    if n < 2 or abs(n * dt - t_end) > 1e-9 * max(t_end, 1.0):
        raise ParameterError(f"t_end must be a whole number (>= 2) of dt = {dt:g} s, got {t_end:g} s")
    if n > MAX_ROWS - 1:
        raise ParameterError(f"t_end / dt must be at most {MAX_ROWS - 1} samples, got {n}: give a longer dt")
    t = np.linspace(0.0, t_end, n + 1)
    if isinstance(f, T.Reference):
        y, y1, _ = f.evaluate(t)
        v0, v1 = y1[0], y1[-1]
        if not np.all(np.isfinite(y)) or not np.all(np.isfinite(y1)):
            raise ParameterError(f"the reference {type(f).__name__} is not finite on [0, {t_end:g}] s")
        return from_samples(t, y, start_velocity=v0, end_velocity=v1, source=type(f).__name__)
    if not callable(f):
        raise ParameterError(f"f must be a callable f(t) -> (y_1, y_2) [m] or a Reference, got {type(f).__name__}")

    def call(ti: float) -> np.ndarray:
        try:
            v = np.asarray(f(float(ti)), dtype=float)
        except ParameterError:
            raise
        except Exception as exc:  # the user's function: its error, in one line, with the time
            raise ParameterError(f"f({ti:g}) raised {type(exc).__name__}: {' '.join(str(exc).split())}") from None
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            raise ParameterError(f"f({ti:g}) must return 2 finite numbers (y_1, y_2) [m], got {fmt_value(v.tolist())}")
        return v

    y = np.array([call(ti) for ti in t])
    h = 1e-4
    v0 = (-3.0 * y[0] + 4.0 * call(h) - call(2 * h)) / (2 * h)
    v1 = (3.0 * y[-1] - 4.0 * call(t_end - h) + call(t_end - 2 * h)) / (2 * h)
    name = getattr(f, "__name__", type(f).__name__)
    return from_samples(t, y, start_velocity=v0, end_velocity=v1, source=f"function {name}")


def from_waypoints(points, *, speed: float | None = None, times=None, robot: RobotParams = RobotParams(),
                   torque_limit: float = KOALA_TORQUE_LIMIT, max_wheel_accel: float = MAX_WHEEL_ACCEL,
                   margin: float = MARGIN) -> Tabulated:
    """A C2 spline through `points` (N, 2) [m], N >= 2, at rest at the first and the last, with
    either a peak speed or the times of the points (one of them, not both).

    speed [m/s], in (0, robot.max_speed]: the peak output speed; the time law (module doc)
    slows the whole path down when a wheel speed, rim acceleration or nominal torque would
    exceed `margin` times its limit, and rounds the duration up to a whole number of
    TIME_QUANTUM = 0.05 s. times (N,) [s], strictly increasing: the spline passes
    the points then; a result beyond the limits is refused (one line naming each).

    Examples
    --------
    >>> ref = from_waypoints([(0, 0), (1, 0), (1, 1)], speed=0.2)
    >>> ref.evaluate(0.0)[0], ref.evaluate(ref.duration)[0], ref.evaluate(0.0)[1]
    (array([0., 0.]), array([1., 1.]), array([0., 0.]))
    >>> rep = ref.feasibility(torque_limit=KOALA_TORQUE_LIMIT)
    >>> round(rep["peak_speed_m_s"], 3), rep["feasible"]
    (0.2, True)
    """
    p = _points("points", points, 2)
    seg = np.hypot(*np.diff(p, axis=0).T)
    same = np.flatnonzero(seg == 0.0)
    if same.size:
        i = int(same[0]) + 1
        raise ParameterError(f"points[{i}] repeats points[{i - 1}] = ({p[i, 0]:g}, {p[i, 1]:g}): consecutive "
                             f"waypoints must differ")
    if (speed is None) == (times is None):
        raise ParameterError("give the waypoints a speed (m/s, the time law picks the times) or their times (s)"
                             + (", not both" if speed is not None else ""))
    if not (isinstance(margin, (int, float)) and 0.0 < margin <= 1.0):
        raise ParameterError(f"margin must be in (0, 1], got {fmt_value(margin)}")
    limits = dict(robot=robot, max_wheel_accel=check_positive("max_wheel_accel", max_wheel_accel),
                  torque_limit=check_positive("torque_limit", torque_limit, allow_inf=True))
    rest = (0.0, 0.0)
    if times is not None:
        tt = _times("times", times)
        if len(tt) != len(p):
            raise ParameterError(f"times must have one time per waypoint: {len(p)} points, got {len(tt)} times")
        ref = Tabulated(t=tt.tolist(), x=p[:, 0].tolist(), y=p[:, 1].tolist(), start_velocity=rest,
                        end_velocity=rest, source="waypoints")
        rep = ref.feasibility(**limits)
        if not rep["feasible"]:
            raise ParameterError(f"waypoints at these times are infeasible: {T.feasibility_problems(rep)}; give "
                                 f"later times, or a speed (the time law then picks them)")
        return ref
    speed = check_positive("speed", speed)
    if speed > robot.max_speed:
        raise ParameterError(f"speed must be in (0, {robot.max_speed:g}] m/s (the robot's top speed), got {speed:g}")
    t0 = np.concatenate([[0.0], np.cumsum(seg)]) / speed
    ref = Tabulated(t=t0.tolist(), x=p[:, 0].tolist(), y=p[:, 1].tolist(), start_velocity=rest,
                    end_velocity=rest, source="waypoints")
    rep = ref.feasibility(**limits)
    k = max(rep["peak_speed_m_s"] / speed,
            rep["peak_wheel_speed_m_s"] / (margin * robot.max_speed),
            math.sqrt(rep["peak_wheel_accel_m_s2"] / (margin * limits["max_wheel_accel"])),
            math.sqrt(rep["peak_wheel_torque_Nm"] / (margin * limits["torque_limit"])))
    # rounded up to a whole number of TIME_QUANTUM: a larger k, so the limits still hold
    total = math.ceil(t0[-1] * k / TIME_QUANTUM - 1e-9) * TIME_QUANTUM
    t1 = t0 * (total / t0[-1])
    t1[-1] = total
    return Tabulated(t=t1.tolist(), x=p[:, 0].tolist(), y=p[:, 1].tolist(), start_velocity=rest,
                     end_velocity=rest, source="waypoints")


# --------------------------------------------------------------------------- files

_FILE_COLUMNS = "columns t, x, y (samples) or x, y (waypoints, with a speed)"


def _read_csv(path: Path) -> tuple[list[str], list[list[str]], int]:
    import csv
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh)]
    lines = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not lines:
        raise ParameterError(f"reference file {str(path)!r} is empty; it needs a header row and {_FILE_COLUMNS}")
    header_line, header = lines[0]
    return [c.strip().lower() for c in header], [r for _, r in lines[1:]], [n for n, _ in lines[1:]]


def _columns(path: Path) -> tuple[dict[str, np.ndarray], callable]:
    """{column: float array} of the file's t, x, y columns (those present) and a function
    naming row i ("row 3 (line 4)" in a CSV)."""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise ParameterError(f"reference file {str(path)!r} must be a .csv or .parquet file, or give a reference "
                             f"name (eight, circle, line)")
    try:
        if suffix == ".csv":
            header, rows, lines = _read_csv(path)
            where = lambda i: f"row {i + 1} (line {lines[i]})"  # noqa: E731
            data: dict[str, np.ndarray] = {}
            for name in ("t", "x", "y"):
                if name not in header:
                    continue
                j = header.index(name)
                col = np.empty(len(rows))
                for i, r in enumerate(rows):
                    cell = r[j].strip() if j < len(r) else ""
                    try:
                        col[i] = float(cell)
                    except ValueError:
                        raise ParameterError(f"reference file {str(path)!r}: {where(i)}: {name} = {cell!r} is not "
                                             f"a number") from None
                data[name] = col
            present = header
        else:
            import pyarrow.parquet as pq
            table = pq.read_table(path)
            present = [c.lower() for c in table.column_names]
            where = lambda i: f"row {i + 1}"  # noqa: E731
            data = {}
            for name in ("t", "x", "y"):
                if name not in present:
                    continue
                col = table.column(present.index(name))
                if col.null_count:
                    i = int(np.flatnonzero(np.asarray(col.is_null()))[0])
                    raise ParameterError(f"reference file {str(path)!r}: {where(i)}: {name} is empty (null)")
                try:
                    data[name] = np.asarray(col.to_numpy(), dtype=float)
                except (TypeError, ValueError):
                    raise ParameterError(f"reference file {str(path)!r}: column {name} must be numbers, got "
                                         f"{col.type}") from None
    except ParameterError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ParameterError(f"reference file {str(path)!r} cannot be read: {' '.join(str(exc).split())}") from None
    except Exception as exc:  # pyarrow's own errors (ArrowInvalid: not a Parquet file)
        raise ParameterError(f"reference file {str(path)!r} cannot be read: {type(exc).__name__}: "
                             f"{' '.join(str(exc).split())}") from None
    for name in ("x", "y"):
        if name not in data:
            raise ParameterError(f"reference file {str(path)!r} has no column {name!r} (its columns: "
                                 f"{', '.join(present) or 'none'}); it needs {_FILE_COLUMNS}")
    for name, col in data.items():
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise ParameterError(f"reference file {str(path)!r}: {where(int(bad[0]))}: {name} = {col[bad[0]]:g}; "
                                 f"every value must be finite")
    if "t" in data:
        d = np.flatnonzero(np.diff(data["t"]) <= 0.0)
        if d.size:
            i = int(d[0]) + 1
            raise ParameterError(f"reference file {str(path)!r}: {where(i)}: t = {data['t'][i]:g} s is not after the "
                                 f"previous row's {data['t'][i - 1]:g} s; t must be strictly increasing")
    return data, where


def from_file(path, *, speed: float | None = None, **waypoint_options) -> Tabulated:
    """The reference of a CSV (a header row, comma-separated) or Parquet file.

    Columns t, x, y [s, m, m]: samples (`from_samples`, at least 3 rows); columns x, y only:
    waypoints (`from_waypoints` with `speed` [m/s] and `waypoint_options`). Other columns are
    ignored. Refused in one line: an unreadable file, a missing column, a value that is not a
    finite number (its row named), t not strictly increasing, too few or too many rows."""
    p = Path(path)
    data, where = _columns(p)
    n = len(data["x"])
    if "t" in data:  # the waypoint options (limits) do not apply to samples; a speed is refused
        if speed is not None:
            raise ParameterError(f"reference file {str(p)!r} has a t column (samples): a speed does not apply; "
                                 f"drop the t column to give waypoints")
        if not 3 <= n <= MAX_ROWS:
            raise ParameterError(f"reference file {str(p)!r} has {n} rows; a sampled reference (t, x, y) needs "
                                 f"3 to {MAX_ROWS}")
        return from_samples(data["t"], np.stack([data["x"], data["y"]], -1), source=p.name)
    if not 2 <= n <= MAX_ROWS:
        raise ParameterError(f"reference file {str(p)!r} has {n} rows; a waypoint list (x, y) needs 2 to {MAX_ROWS}")
    if speed is None:
        raise ParameterError(f"reference file {str(p)!r} holds waypoints (columns x, y, no t): give their peak "
                             f"speed (--speed M/S, or speed = in the experiment file)")
    ref = from_waypoints(np.stack([data["x"], data["y"]], -1), speed=speed, **waypoint_options)
    return Tabulated(t=ref.t, x=ref.x, y=ref.y, start_velocity=ref.start_velocity, end_velocity=ref.end_velocity,
                     source=p.name)


# --------------------------------------------------------------------------- experiment files

#: The reference tables an experiment file may give besides a full one: what each expands to.
SHORTHANDS = {"file": ("path", "speed"), "waypoints": ("points", "speed", "times")}


def expand_reference_data(d: Mapping, *, path: tuple[str, ...] = ("config", "reference"),
                          base: Path | None = None) -> dict:
    """An experiment file's [config.reference] table with a shorthand name expanded into the
    full `table` reference (its samples), which the resolved experiment.toml stores:

        name = "file", path = "track.csv" [, speed = 0.2]   (from_file; path relative to `base`)
        name = "waypoints", points = [[0, 0], [1, 0]], speed = 0.2 (or times = [...])

    Other names are returned unchanged. Errors name the key's path."""
    name = d.get("name")
    if name not in SHORTHANDS:
        return dict(d)
    allowed = ("name",) + SHORTHANDS[name]
    for key in d:
        if key not in allowed:
            detail = f"is not a key of a {name!r} reference (its keys: {', '.join(allowed)})"
            raise ParameterError(f"{'.'.join(path + (key,))} {detail}", path=path + (key,), detail=detail)
    try:
        if name == "file":
            if not isinstance(d.get("path"), str) or not d["path"].strip():
                detail = "must be the reference file's path (a string, .csv or .parquet)"
                raise ParameterError(f"{'.'.join(path + ('path',))} {detail}", path=path + ("path",), detail=detail)
            file = Path(d["path"])
            if base is not None and not file.is_absolute():
                file = base / file
            ref = from_file(file, speed=d.get("speed"))
        else:
            ref = from_waypoints(d.get("points"), speed=d.get("speed"), times=d.get("times"))
    except ParameterError as exc:
        if exc.path:
            raise
        raise ParameterError(f"{'.'.join(path)}: {exc}", path=path, detail=str(exc)) from None
    from ismc.schema import to_data
    return {"name": ref.name, **to_data(ref, json=False)}
