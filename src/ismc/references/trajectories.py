"""Reference trajectories y_d(t) for the output point B (docs/paper-notes.md, item 5), with y_d', y_d''.

Each reference is a frozen dataclass that packs into (kind code, 6-vector) so the compiled
kernel evaluates it with `evaluate_reference`, the one formula used everywhere.

- FigureEight, eq. (30): y_d1 = a1 sin(2 pi t / T) + c1,  y_d2 = a2 sin(2 pi t / (2T)) + c2,
  t in [0, 2T]; the paper's values a1 = a2 = 2 m, (c1, c2) = (1, 0) m, T = 40 s.
- Circle: y_d = c + r (cos(phi0 + 2 pi t / T), sin(phi0 + 2 pi t / T)).
- Line: y_d = p0 + w t (constant velocity w).
- Tabulated (`ismc.references.tabulated`): a C2 cubic spline through samples (from waypoints,
  samples, a function of t or a CSV/Parquet file); its table follows the 7 header slots of the
  packed vector (`ismc.references.spline`).
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from ismc._jit import jitable
from ismc.errors import ParameterError
from ismc.models.robot import RobotParams, torques_from_force_moment
from ismc.references.spline import table_reference
from ismc.schema import Finite, Positive, field_error, params

EIGHT, CIRCLE, LINE, TABLE = 0, 1, 2, 3
N_REF_PARAMS = 6


@jitable
def evaluate_reference(kind, p, t):
    """(y_d1, y_d2, y_d1', y_d2', y_d1'', y_d2'') at time t [s] for reference `kind` with
    parameter vector p (see the dataclasses' `vector`). Units m, m/s, m/s^2."""
    if kind == EIGHT:
        w1 = 2.0 * np.pi / p[2]
        w2 = 0.5 * w1
        s1 = np.sin(w1 * t)
        s2 = np.sin(w2 * t)
        return (p[0] * s1 + p[3], p[1] * s2 + p[4],
                p[0] * w1 * np.cos(w1 * t), p[1] * w2 * np.cos(w2 * t),
                -p[0] * w1 * w1 * s1, -p[1] * w2 * w2 * s2)
    elif kind == CIRCLE:
        w = 2.0 * np.pi / p[3]
        a = p[4] + w * t
        c = np.cos(a)
        s = np.sin(a)
        r = p[2]
        return (p[0] + r * c, p[1] + r * s, -r * w * s, r * w * c, -r * w * w * c, -r * w * w * s)
    elif kind == LINE:
        return (p[0] + p[2] * t, p[1] + p[3] * t, p[2] + 0.0 * t, p[3] + 0.0 * t, 0.0 * t, 0.0 * t)
    elif kind == TABLE:  # scalar t only (Reference.evaluate loops over an array of times)
        return table_reference(p, t)
    else:  # an unknown kind is refused before any run (packing.kernel_key); NaN if it gets here
        nan = np.nan + 0.0 * t
        return (nan, nan, nan, nan, nan, nan)


class Reference:
    """Common behaviour of the references: evaluation, consistent pose, feasibility."""

    kind: ClassVar[int]
    name: ClassVar[str]

    def vector(self) -> np.ndarray:  # pragma: no cover - overridden
        """The (N_REF_PARAMS,) = (6,) parameter vector `evaluate_reference` reads for `kind`."""
        raise NotImplementedError

    @property
    def duration(self) -> float:
        """Natural length of the reference [s] (used as the default t_end)."""
        return 80.0

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference and its analytic derivatives at times t.

        Parameters
        ----------
        t : float or array_like
            Time(s) [s], any shape.

        Returns
        -------
        y_d, y_d_dot, y_d_ddot : numpy.ndarray
            Each of shape ``t.shape + (2,)``, in m, m/s and m/s^2: the same formula
            (`evaluate_reference`) that the compiled kernel evaluates.

        Examples
        --------
        The paper's eight (eq. 30) starts at its centre (1, 0) m, heading up and to the right:

        >>> import numpy as np
        >>> yd, yd1, yd2 = FigureEight().evaluate(np.array([0.0, 10.0]))
        >>> yd.shape
        (2, 2)
        >>> yd[0], yd[1].round(4)                  # at 10 s = T/4: (1 + a1, a2 sin(pi/4))
        (array([1., 0.]), array([3.    , 1.4142]))
        >>> yd1[0].round(4)                        # (2 pi a1 / T, pi a2 / T) [m/s]
        array([0.3142, 0.1571])
        >>> Circle(radius=0.5).evaluate(0.0)[0]    # a scalar t gives (2,) arrays
        array([0.5, 0. ])
        """
        t = np.asarray(t, dtype=float)
        if self.kind == TABLE:  # the table's bisection is scalar: one call per time
            from ismc.simulation.packing import reference_vector
            p = reference_vector(self)
            flat = t.ravel()
            r = np.empty((6, flat.size))
            for i in range(flat.size):
                r[:, i] = evaluate_reference(TABLE, p, float(flat[i]))
            r = [row.reshape(t.shape) for row in r]
        else:
            r = evaluate_reference(self.kind, self.vector(), t)
            r = [np.broadcast_to(np.asarray(c, dtype=float), t.shape) for c in r]
        return (np.stack(r[0:2], -1), np.stack(r[2:4], -1), np.stack(r[4:6], -1))

    def desired_pose(self, t, L: float):
        """Pose and velocities consistent with the reference, heading from the tangent.

        theta_d = atan2(y_d2', y_d1'), P_d = y_d - L (cos theta_d, sin theta_d),
        v_d = |y_d'|, omega_d = (y1' y2'' - y2' y1'') / |y_d'|^2.
        Returns (q_d (..., 3), v_d (..., 2)). For the eight, q_d(0) = (1 - L cos, -L sin, 0.4636).
        Where the reference is at rest (y_d' = 0: a waypoint path's start and end) the heading
        is that of y_d'', the limit of the tangent when starting from rest (0 if both vanish).
        """
        yd, yd1, yd2 = self.evaluate(t)
        rest = (yd1[..., 0] == 0.0) & (yd1[..., 1] == 0.0)
        th = np.arctan2(np.where(rest, yd2[..., 1], yd1[..., 1]), np.where(rest, yd2[..., 0], yd1[..., 0]))
        speed2 = yd1[..., 0] ** 2 + yd1[..., 1] ** 2
        w = (yd1[..., 0] * yd2[..., 1] - yd1[..., 1] * yd2[..., 0]) / np.where(speed2 > 0, speed2, np.inf)
        q = np.stack([yd[..., 0] - L * np.cos(th), yd[..., 1] - L * np.sin(th), th], -1)
        return q, np.stack([np.sqrt(speed2), w], -1)

    def feasibility(self, robot: RobotParams = RobotParams(), *, L: float = 0.0, t_end: float | None = None,
                    max_wheel_accel: float = 1.0, torque_limit: float = float("inf"), n: int = 4001) -> dict:
        """What the reference asks of the robot, against its limits, before any run.

        Along the tangent-heading motion (`desired_pose`) sampled at n times over [0, t_end]
        (default: the reference's duration): the peak wheel rim speeds [m/s] against
        robot.max_speed, the peak rim accelerations [m/s^2] against `max_wheel_accel`, and the
        peak wheel torques [N m] the nominal model needs, tau = (G^T B)^-1 (m v', I omega')
        (`torques_from_force_moment` with the robot's mass, inertia and wheel radii), against
        `torque_limit` (the actuator layer's per-wheel limit; inf: none). Returns a JSON-able dict;
        `feasibility_line` prints it in one line."""
        t_end = self.duration if t_end is None else t_end
        t = np.linspace(0.0, t_end, n)
        _, vel = self.desired_pose(t, L)
        v = vel[:, 0]
        w = vel[:, 1].copy()
        # omega_d is 0/0 where the reference is at rest (a waypoint path's ends): take its limit
        # from the moving neighbours, or its jump there would read as a huge yaw acceleration
        moving = v > 1e-9 * max(float(np.max(v)), 1e-300)
        if np.any(moving) and not np.all(moving):
            w[~moving] = np.interp(t[~moving], t[moving], w[moving])
        half = 0.5 * robot.axle_length
        wheel = np.stack([v + half * w, v - half * w], -1)
        acc = np.gradient(wheel, t, axis=0)
        tau = np.stack(torques_from_force_moment(robot.mass * np.gradient(v, t), robot.inertia * np.gradient(w, t),
                                                 robot.wheel_radius_right, robot.wheel_radius_left,
                                                 robot.axle_length), -1)
        peak_speed = float(np.max(np.abs(wheel)))
        peak_acc = float(np.max(np.abs(acc)))
        peak_tau = float(np.max(np.abs(tau)))
        ok = (peak_speed <= robot.max_speed, peak_acc <= max_wheel_accel, peak_tau <= torque_limit)
        return {
            "reference": self.name,
            "duration_s": float(t_end),
            "peak_speed_m_s": float(np.max(v)),
            "peak_wheel_speed_m_s": peak_speed,
            "peak_wheel_accel_m_s2": peak_acc,
            "peak_wheel_torque_Nm": peak_tau,
            "min_wheel_speed_m_s": float(np.min(wheel)),
            "max_speed_m_s": robot.max_speed,
            "max_wheel_accel_m_s2": max_wheel_accel,
            "torque_limit_Nm": float(torque_limit),
            "speed_ok": ok[0],
            "accel_ok": ok[1],
            "torque_ok": ok[2],
            "feasible": all(ok),
        }

    # ---------------------------------------------------------------- references from data
    @staticmethod
    def from_waypoints(points, *, speed: float | None = None, times=None, **limits) -> "Reference":
        """A C2 spline through waypoints, at rest at both ends, time-parameterized within the
        robot's limits (`ismc.references.tabulated.from_waypoints`)."""
        from ismc.references.tabulated import from_waypoints
        return from_waypoints(points, speed=speed, times=times, **limits)

    @staticmethod
    def from_samples(t, xy, **ends) -> "Reference":
        """The C2 spline interpolating samples xy (N, 2) [m] at times t (N,) [s]
        (`ismc.references.tabulated.from_samples`)."""
        from ismc.references.tabulated import from_samples
        return from_samples(t, xy, **ends)

    @staticmethod
    def from_function(f, t_end: float, *, dt: float = 0.05) -> "Reference":
        """Any callable f(t) -> (y_1, y_2) [m] (or a Reference), sampled every dt over [0, t_end]
        and fitted (`ismc.references.tabulated.from_function`)."""
        from ismc.references.tabulated import from_function
        return from_function(f, t_end, dt=dt)

    @staticmethod
    def from_file(path, **waypoint_options) -> "Reference":
        """A CSV or Parquet file: columns t, x, y (samples) or x, y (waypoints)
        (`ismc.references.tabulated.from_file`)."""
        from ismc.references.tabulated import from_file
        return from_file(path, **waypoint_options)


def feasibility_problems(rep: dict) -> str:
    """The limits `Reference.feasibility`'s report exceeds, "; "-separated ("" if none)."""
    out = []
    if not rep["speed_ok"]:
        out.append(f"peak wheel speed {rep['peak_wheel_speed_m_s']:.3f} m/s > {rep['max_speed_m_s']:g} m/s")
    if not rep["accel_ok"]:
        out.append(f"peak wheel acceleration {rep['peak_wheel_accel_m_s2']:.3f} m/s^2 > "
                   f"{rep['max_wheel_accel_m_s2']:g} m/s^2")
    if not rep.get("torque_ok", True):
        out.append(f"peak wheel torque {rep['peak_wheel_torque_Nm']:.3f} N m > {rep['torque_limit_Nm']:g} N m")
    return "; ".join(out)


def check_feasible(reference: Reference, robot: RobotParams, *, L: float, t_end: float, torque_limit: float,
                   what: str = "the robot") -> str:
    """The feasibility line of `reference` over [0, t_end] for `robot`, or a one-line
    ParameterError naming each limit it exceeds (before any run)."""
    rep = reference.feasibility(robot, L=L, t_end=t_end, torque_limit=torque_limit)
    if not rep["feasible"]:
        name = getattr(reference, "source", None) or reference.name
        raise ParameterError(f"reference {name} is infeasible for {what}: {feasibility_problems(rep)}; "
                             f"refusing to start (slow it down: a longer --period, a lower --speed)")
    return feasibility_line(rep)


def feasibility_line(rep: dict) -> str:
    """`Reference.feasibility`'s report in one line, each peak against its limit."""
    def mark(ok):
        return "<=" if ok else "> "
    tl = rep.get("torque_limit_Nm", float("inf"))
    torque = (f"wheel torque {rep['peak_wheel_torque_Nm']:.3f} {mark(rep['torque_ok'])} {tl:g} N m"
              if "peak_wheel_torque_Nm" in rep else "")
    return (f"feasibility of {rep['reference']} over {rep.get('duration_s', float('nan')):g} s: peak speed "
            f"{rep['peak_speed_m_s']:.3f} m/s, wheel speed {rep['peak_wheel_speed_m_s']:.3f} "
            f"{mark(rep['speed_ok'])} {rep['max_speed_m_s']:g} m/s, wheel accel {rep['peak_wheel_accel_m_s2']:.3f} "
            f"{mark(rep['accel_ok'])} {rep['max_wheel_accel_m_s2']:g} m/s^2" + (f", {torque}" if torque else "")
            + (": feasible" if rep["feasible"] else ": INFEASIBLE"))


@params
class FigureEight(Reference):
    """Eq. (30), the paper's values by default."""

    kind: ClassVar[int] = EIGHT
    name: ClassVar[str] = "eight"
    amplitude_x: Finite = 2.0   # y_d1max [m]
    amplitude_y: Finite = 2.0   # y_d2max [m]
    period: Positive = 40.0     # T [s]; the eight closes after 2T
    center_x: Finite = 1.0      # y_d1i [m]
    center_y: Finite = 0.0      # y_d2i [m]

    @property
    def duration(self) -> float:
        """2T [s]: the eight closes after two periods of its x component."""
        return 2.0 * self.period

    def vector(self) -> np.ndarray:
        """(a1, a2, T, c1, c2, 0), the layout `evaluate_reference` reads for EIGHT."""
        return np.array([self.amplitude_x, self.amplitude_y, self.period, self.center_x, self.center_y, 0.0])


@params
class Circle(Reference):
    """A circle of `radius` about (center_x, center_y), counter-clockwise, one turn per `period`:
    y_d = c + r (cos(phi0 + 2 pi t / T), sin(phi0 + 2 pi t / T)).

    Examples
    --------
    >>> c = Circle(radius=0.5, period=20.0)
    >>> c.duration, c.feasibility(L=0.1)["feasible"]     # two turns by default
    (40.0, True)
    """

    kind: ClassVar[int] = CIRCLE
    name: ClassVar[str] = "circle"
    center_x: Finite = 0.0    # [m]
    center_y: Finite = 0.0    # [m]
    radius: Positive = 1.0    # [m]
    period: Positive = 40.0   # one turn [s]
    phase: Finite = 0.0       # phi0 [rad]

    @property
    def duration(self) -> float:
        """Two turns, 2T [s]."""
        return 2.0 * self.period

    def vector(self) -> np.ndarray:
        """(c_x, c_y, r, T, phi0, 0), the layout `evaluate_reference` reads for CIRCLE."""
        return np.array([self.center_x, self.center_y, self.radius, self.period, self.phase, 0.0])


@params
class Line(Reference):
    """A straight line at constant velocity: y_d = p0 + w t, with p0 = (start_x, start_y) [m]
    and w = (velocity_x, velocity_y) [m/s] (not both zero: the heading would be undefined).

    Examples
    --------
    >>> Line(velocity_x=0.1, velocity_y=0.05).evaluate([0.0, 2.0])[0]
    array([[0. , 0. ],
           [0.2, 0.1]])
    """

    kind: ClassVar[int] = LINE
    name: ClassVar[str] = "line"
    start_x: Finite = 0.0       # [m]
    start_y: Finite = 0.0       # [m]
    velocity_x: Finite = 0.1    # [m/s]
    velocity_y: Finite = 0.05   # [m/s]

    def __post_init__(self):
        if self.velocity_x == 0.0 and self.velocity_y == 0.0:
            raise field_error(self, "velocity_y", "must not be 0 when velocity_x is: velocity_x, velocity_y "
                              "must not both be 0 (the heading is undefined)")

    def vector(self) -> np.ndarray:
        """(p0_x, p0_y, w_x, w_y, 0, 0), the layout `evaluate_reference` reads for LINE."""
        return np.array([self.start_x, self.start_y, self.velocity_x, self.velocity_y, 0.0, 0.0])


REFERENCES = {"eight": FigureEight, "circle": Circle, "line": Line}
KINDS = {cls.kind: cls for cls in REFERENCES.values()}
#: References built from data, by name (registered by `ismc.references.tabulated`, which
#: `ismc.references` imports; kept out of this module so that editing them recompiles no kernel).
DATA_REFERENCES: dict[str, type] = {}


def reference_class(name: str) -> type:
    """The reference class registered under `name` (eight, circle, line; table)."""
    if isinstance(name, str) and name in DATA_REFERENCES:
        return DATA_REFERENCES[name]
    if not isinstance(name, str) or name not in REFERENCES:
        raise ParameterError(f"reference must be one of {', '.join(REFERENCES)}; got {name!r}")
    return REFERENCES[name]


def make_reference(name: str) -> Reference:
    """A reference with default values by name: eight, circle or line."""
    return reference_class(name)()
