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
from typing import Annotated

from pydantic import BeforeValidator, Field

from ismc.errors import ParameterError
from ismc.schema import Allowed, Count, Triple, field_error, params

N_SENSORS = 16
FULL_SCALE = 1023        # 10-bit readings
BODY_RADIUS = 0.16       # [m] the rim the sensors sit on (the Koala is about 0.32 m across)
#: sensor angles from the heading [rad], counter-clockwise, sensor 1 first: evenly around
SENSOR_ANGLES = tuple(2.0 * math.pi * i / N_SENSORS for i in range(N_SENSORS))
#: the Koala 2.5's 9 ultrasonic sensors' directions from the heading [rad], libkoala's order
US_ANGLES = tuple(math.radians(a) for a in (110, 70, 30, 0, -30, -70, -110, -160, 160))
US_NEAR, US_MIN, US_MAX, US_NONE, US_DISABLED = 0, 25, 250, 1000, 2000  # readings [cm] / codes
US_ALL = 511                 # every sensor on (the 2.5's default mask)


def _as_tuples(v):
    """A list of lists (TOML, JSON) as a tuple of tuples, for the strict validator."""
    if isinstance(v, (list, tuple)):
        return tuple(tuple(x) if isinstance(x, list) else x for x in v)
    return v


Quad = Annotated[tuple[float, float, float, float], Allowed("4 finite numbers")]
Walls = Annotated[tuple[Quad, ...], BeforeValidator(_as_tuples),
                  Allowed("a list of walls, each 4 finite numbers x1, y1, x2, y2 [m]")]
Discs = Annotated[tuple[Triple, ...], BeforeValidator(_as_tuples),
                  Allowed("a list of obstacles, each 3 finite numbers x, y, radius [m]")]


@params
class World:
    """walls: segments (x1, y1, x2, y2) [m]; obstacles: discs (x, y, radius) [m], radius > 0;
    sensor_range: distance [m] beyond which an infra-red proximity sensor reads 0, in (0, 10]
    (default 0.2 m); ambient: the light level every ambient sensor reads, 0..1023 (default
    450). Default: an empty floor. In the frame of the robot's start pose (at the origin,
    heading +x). From plain data (an experiment file's [world] table): `World.from_dict`;
    from a TOML file: `World.load`.

    >>> World(walls=[[1.0, -1.0, 1.0, 1.0]]).distance(0.0, 0.0, 0.0)
    1.0
    """

    walls: Walls = ()
    obstacles: Discs = ()
    sensor_range: Annotated[float, Field(gt=0, le=10), Allowed("in (0, 10] m")] = 0.2
    ambient: Count(0, FULL_SCALE) = 450

    def __post_init__(self):
        for k, (_, _, r) in enumerate(self.obstacles):
            if not r > 0:
                raise field_error(self, "obstacles", f"radius of obstacle {k + 1} must be > 0 m, got {r:g}")

    @classmethod
    def from_dict(cls, data, *, path: tuple[str, ...] = ()) -> "World":
        """A World from plain data ({"walls": [[x1, y1, x2, y2], ...], "obstacles": [[x, y, r],
        ...], "sensor_range": ..., "ambient": ...}); errors name the key under `path`."""
        from ismc.schema import build
        return build(cls, data, path=path, complete=False)

    @classmethod
    def load(cls, path) -> "World":
        """The [world] table of a TOML file (an experiment file, or a file holding only
        [world]); one-line ParameterError ``FILE:LINE: world.key ...`` otherwise."""
        from ismc.io.tomlfile import key_line, read_toml
        data, text = read_toml(path)
        table = data.get("world")
        if not isinstance(table, dict):
            raise ParameterError(f"{path}: no [world] table (its keys: walls, obstacles, sensor_range, ambient)")
        try:
            return cls.from_dict(table, path=("world",))
        except ParameterError as exc:
            line = key_line(text, exc.path) if exc.path else None
            raise ParameterError(f"{path}:{line}: {exc}" if line else f"{path}: {exc}", path=exc.path,
                                 detail=exc.detail) from None

    def plus(self, other: "World") -> "World":
        """This world with `other`'s walls and obstacles added (its own range and light kept)."""
        return World(walls=self.walls + other.walls, obstacles=self.obstacles + other.obstacles,
                     sensor_range=self.sensor_range, ambient=self.ambient)

    @classmethod
    def parse(cls, walls=(), obstacles=(), **kw) -> "World":
        """From command-line strings: walls 'x1,y1,x2,y2', obstacles 'x,y,r' [m]."""
        def split(flag, text, n):
            try:
                vals = [float(v) for v in text.split(",")]
            except ValueError:
                vals = []
            if len(vals) != n or not all(math.isfinite(v) for v in vals):
                form = "X1,Y1,X2,Y2" if n == 4 else "X,Y,R"
                raise ParameterError(f"{flag} must be {form}, finite numbers in metres, got {text!r}")
            return vals
        obs = [split("--obstacle", o, 3) for o in obstacles]
        for o, text in zip(obs, obstacles):
            if not o[2] > 0:
                raise ParameterError(f"--obstacle radius must be > 0 m, got {text!r}")
        return cls(walls=[split("--wall", w, 4) for w in walls], obstacles=obs, **kw)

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
