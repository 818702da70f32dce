"""The emulated Koala's surroundings and its sensors: what the pre-2.5 Koala's 16 infra-red
sensors read (`N`, `O`) and what the Koala 2.5's 9 ultrasonic sensors read (its `G`).

A `World` is a floor with straight walls (segments) and round obstacles (discs), in metres, in
the frame of the robot's pose. Each of the 16 sensors sits on the rim of the body at an angle
from the heading and looks outward along the rim's normal; `proximity` casts a ray from each and
turns the distance to the first wall or obstacle it meets into a 10-bit reading, `ambient`
gives every sensor the world's light level.

The numbers are the emulator's, not K-Team's: the sources found (docs/hardware.md) give the
count (16 values for `N` and for `O`), not the sensors' placement, range or curve. The model:
a reading of 0 when nothing is within `sensor_range` (an empty floor reads "nothing near",
every value 0) rising linearly to 1023 at contact; ambient light a constant 10-bit level
(larger is darker, as on K-Team's Khepera whose protocol the Koala extends).

The Koala 2.5's ultrasonic sensors (`ultrasonic`): their names and order are libkoala's
(KOALA_US_SENSOR_NAMES: left rear, left front, front left, front, front right, right front,
right rear, back right, back left), their readings its manual's: 0 for an obstacle nearer than
25 cm, 25..250 the distance in cm, 1000 nothing within 250 cm, 2000 a sensor disabled (``C``'s
mask). Their directions (`US_ANGLES`) are the emulator's reading of those names, and each
sensor is modelled as a ray from the rim, not a cone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ismc.errors import ParameterError, check_finite, check_int_range, check_positive

N_SENSORS = 16
FULL_SCALE = 1023        # 10-bit readings
BODY_RADIUS = 0.16       # [m] the rim the sensors sit on (the Koala is about 0.32 m across)
#: sensor angles from the heading [rad], counter-clockwise, sensor 1 first: evenly around
SENSOR_ANGLES = tuple(2.0 * math.pi * i / N_SENSORS for i in range(N_SENSORS))
#: the Koala 2.5's 9 ultrasonic sensors' directions from the heading [rad], libkoala's order
US_ANGLES = tuple(math.radians(a) for a in (110, 70, 30, 0, -30, -70, -110, -160, 160))
US_NEAR, US_MIN, US_MAX, US_NONE, US_DISABLED = 0, 25, 250, 1000, 2000  # readings [cm] / codes
US_ALL = 511                 # every sensor on (the 2.5's default mask)


def _coords(name: str, value, n: int) -> tuple[float, ...]:
    try:
        vals = tuple(value)
    except TypeError:
        raise ParameterError(f"{name} must be {n} finite numbers, got {value!r}") from None
    if len(vals) != n:
        raise ParameterError(f"{name} must be {n} finite numbers, got {value!r}")
    return tuple(check_finite(name, v) for v in vals)


@dataclass(frozen=True, kw_only=True)
class World:
    """walls: segments (x1, y1, x2, y2) [m]; obstacles: discs (x, y, radius) [m]; sensor_range:
    distance [m] beyond which a proximity sensor reads 0 (default 0.2 m); ambient: the light
    level every ambient sensor reads, 0..1023 (default 450). Default: an empty floor."""

    walls: tuple = ()
    obstacles: tuple = ()
    sensor_range: float = 0.2
    ambient: int = 450

    def __post_init__(self):
        object.__setattr__(self, "walls", tuple(_coords("wall", w, 4) for w in self.walls))
        obs = tuple(_coords("obstacle", o, 3) for o in self.obstacles)
        for o in obs:
            check_positive("obstacle radius", o[2])
        object.__setattr__(self, "obstacles", obs)
        check_positive("sensor_range", self.sensor_range)
        if self.sensor_range > 10.0:
            raise ParameterError(f"sensor_range must be in (0, 10] m, got {self.sensor_range:g}")
        check_int_range("ambient", self.ambient, 0, FULL_SCALE)

    @classmethod
    def parse(cls, walls=(), obstacles=(), **kw) -> "World":
        """From command-line strings: walls 'x1,y1,x2,y2', obstacles 'x,y,r' [m]."""
        def split(flag, text, n):
            try:
                vals = [float(v) for v in text.split(",")]
            except ValueError:
                vals = []
            if len(vals) != n:
                form = "X1,Y1,X2,Y2" if n == 4 else "X,Y,R"
                raise ParameterError(f"{flag} must be {form} in metres, got {text!r}")
            return vals
        return cls(walls=[split("--wall", w, 4) for w in walls],
                   obstacles=[split("--obstacle", o, 3) for o in obstacles], **kw)

    # ---------------------------------------------------------------- sensing
    def distance(self, x: float, y: float, heading: float) -> float:
        """Distance [m] along the ray from (x, y) in direction `heading` to the first wall or
        obstacle, inf if none."""
        dx, dy = math.cos(heading), math.sin(heading)
        best = math.inf
        for x1, y1, x2, y2 in self.walls:
            ex, ey = x2 - x1, y2 - y1
            den = dx * ey - dy * ex
            if abs(den) < 1e-15:
                continue  # parallel
            t = ((x1 - x) * ey - (y1 - y) * ex) / den      # along the ray
            u = ((x1 - x) * dy - (y1 - y) * dx) / den      # along the wall, 0..1
            if t >= 0.0 and 0.0 <= u <= 1.0:
                best = min(best, t)
        for cx, cy, r in self.obstacles:
            fx, fy = x - cx, y - cy
            b = fx * dx + fy * dy
            c = fx * fx + fy * fy - r * r
            if c <= 0.0:
                return 0.0  # the sensor is inside the obstacle: contact
            disc = b * b - c
            if disc >= 0.0:
                t = -b - math.sqrt(disc)
                if t >= 0.0:
                    best = min(best, t)
        return best

    def proximity(self, pose) -> tuple[int, ...]:
        """The 16 proximity readings (0 = nothing within sensor_range, 1023 = contact) of a robot
        at pose (x [m], y [m], theta [rad])."""
        x, y, th = pose
        out = []
        for a in SENSOR_ANGLES:
            h = th + a
            d = self.distance(x + BODY_RADIUS * math.cos(h), y + BODY_RADIUS * math.sin(h), h)
            out.append(0 if d >= self.sensor_range else
                       int(round(FULL_SCALE * (1.0 - d / self.sensor_range))))
        return tuple(out)

    def ultrasonic(self, pose, mask: int = US_ALL) -> tuple[int, ...]:
        """The Koala 2.5's 9 ultrasonic readings [cm] of a robot at pose (x [m], y [m], theta
        [rad]): 0 nearer than 25 cm, 25..250 the distance, 1000 nothing within 250 cm, 2000
        where bit i of `mask` is 0 (sensor i disabled)."""
        x, y, th = pose
        out = []
        for i, a in enumerate(US_ANGLES):
            if not (mask >> i) & 1:
                out.append(US_DISABLED)
                continue
            h = th + a
            cm = 100.0 * self.distance(x + BODY_RADIUS * math.cos(h), y + BODY_RADIUS * math.sin(h), h)
            out.append(US_NONE if cm > US_MAX else US_NEAR if cm < US_MIN else int(round(cm)))
        return tuple(out)

    def light(self, pose) -> tuple[int, ...]:
        """The 16 ambient light readings: the world's level on every sensor."""
        return (self.ambient,) * N_SENSORS
