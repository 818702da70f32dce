"""Named layouts: the one table of every flat vector and record column the simulator writes.

A `Layout` is an ordered list of named blocks, each `(name, width, unit, doc)`. Everything that
reads or writes a flat vector goes through one of the tables below: the compiled kernel takes its
index constants from them (module-level ints, folded by numba as compile-time constants), the
result's properties slice by block name, and io/Parquet take their column names from
`Layout.columns()`. There is no second copy of a column name or an index anywhere.

- `PLANT_STATE`: the plant's continuous state x, integrated by RK4.
- `MEASUREMENT`: what the sensors report to the controller.
- `INFO`: what a controller step reports besides its command.
- `RECORD`: the columns of a run's record (one row per sample k = 0..N, at t_k = k Ts).
- `METRICS` lives in `ismc.simulation.metrics`, built with the same class.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["Block", "Layout", "PLANT_STATE", "MEASUREMENT", "INFO", "RECORD", "STATUS_NAMES",
           "STATUS_CODES", "N_STATE", "N_REC", "N_INFO", "I_SAFE_STOP", "STATE_NAMES"]


class Block(NamedTuple):
    """One named block of a layout: `width` consecutive float64 slots in SI `unit`."""

    name: str
    width: int
    unit: str
    doc: str
    parts: tuple[str, ...] = ()   # names of the slots, when width > 1 (else the block's name)


@dataclass(frozen=True)
class Layout:
    """An ordered table of blocks. `start(name)`, `slice(name)` and `index(name)` give positions;
    `columns()` the flat slot names (a block of width 1 is named after itself, a wider one after
    its parts).

    Examples
    --------
    >>> from ismc.simulation.layout import PLANT_STATE, RECORD
    >>> PLANT_STATE.columns()
    ('x', 'y', 'theta', 'v', 'omega', 'phi_r', 'phi_l', 'tau_r', 'tau_l', 'phidot_r', 'phidot_l', 'tread_r', 'tread_l')
    >>> PLANT_STATE.width, PLANT_STATE.index("omega"), PLANT_STATE.units()[3]
    (13, 4, 'm/s')
    >>> RECORD.slice("e"), RECORD.block("e").parts
    (slice(20, 22, None), ('e1', 'e2'))
    """

    name: str                  # the layout's name, in error messages
    blocks: tuple[Block, ...]  # in slot order

    def __post_init__(self):
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"layout {self.name}: duplicate block names {names}")
        for b in self.blocks:
            if b.width > 1 and len(b.parts) != b.width:
                raise ValueError(f"layout {self.name}: block {b.name} needs {b.width} part names")

    @property
    def width(self) -> int:
        """Number of float64 slots, the sum of the blocks' widths."""
        return sum(b.width for b in self.blocks)

    def block(self, name: str) -> Block:
        """The block called `name`; KeyError naming the blocks there are otherwise."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"layout {self.name} has no block {name!r}; it has {[b.name for b in self.blocks]}")

    def start(self, name: str) -> int:
        """Position of the first slot of block `name`."""
        i = 0
        for b in self.blocks:
            if b.name == name:
                return i
            i += b.width
        raise KeyError(f"layout {self.name} has no block {name!r}; it has {[b.name for b in self.blocks]}")

    def slice(self, name: str) -> slice:
        """The slots of block `name`, for indexing the last axis of a flat vector or record."""
        s = self.start(name)
        return slice(s, s + self.block(name).width)

    def index(self, name: str) -> int:
        """Position of a width-1 block, or of a part name (e.g. "cmd_r") anywhere in the layout."""
        i = 0
        for b in self.blocks:
            if b.width == 1 and b.name == name:
                return i
            if name in b.parts:
                return i + b.parts.index(name)
            i += b.width
        raise KeyError(f"layout {self.name} has no slot {name!r}")

    def columns(self, prefix: str = "") -> tuple[str, ...]:
        """The flat slot names, each preceded by `prefix` (the column names of io and Parquet)."""
        out: list[str] = []
        for b in self.blocks:
            out.extend(prefix + p for p in (b.parts if b.width > 1 else (b.name,)))
        return tuple(out)

    def units(self) -> tuple[str, ...]:
        """The SI unit of each slot, in the order of `columns()`."""
        out: list[str] = []
        for b in self.blocks:
            out.extend([b.unit] * b.width)
        return tuple(out)


def _scalars(name: str, rows) -> Layout:
    return Layout(name, tuple(Block(n, 1, u, d) for n, u, d in rows))


PLANT_STATE = _scalars("plant state", (
    ("x", "m", "axle midpoint P, x"),
    ("y", "m", "axle midpoint P, y"),
    ("theta", "rad", "heading"),
    ("v", "m/s", "linear velocity"),
    ("omega", "rad/s", "angular velocity"),
    ("phi_r", "rad", "right wheel angle (what its encoder reads; with traction, the wheel's own spin integrated)"),
    ("phi_l", "rad", "left wheel angle"),
    ("tau_r", "N m", "torque at the right wheel (actuator lag state)"),
    ("tau_l", "N m", "torque at the left wheel"),
    ("phidot_r", "rad/s", "right wheel train's own spin (traction layer; 0 without it: the wheels roll)"),
    ("phidot_l", "rad/s", "left wheel train's own spin (traction layer)"),
    ("tread_r", "m", "right treads' deflection along the wheel (traction layer's LuGre state)"),
    ("tread_l", "m", "left treads' deflection (traction layer)"),
))
N_STATE = PLANT_STATE.width
#: The slots every plant integrates (through tau_l); the traction layer's wheel-spin and tread
#: states follow them and exist only in kernels with that layer (the record shows them as 0).
STATE_CORE = 9
STATE_NAMES = PLANT_STATE.columns()

MEASUREMENT = _scalars("measurement", (
    ("x", "m", "measured x"), ("y", "m", "measured y"), ("theta", "rad", "measured heading"),
    ("v", "m/s", "measured linear velocity"), ("omega", "rad/s", "measured angular velocity"),
))
N_MEAS = MEASUREMENT.width

INFO = Layout("info", (
    Block("e", 2, "m", "output error y - y_d the controller sees", ("e1", "e2")),
    Block("s", 2, "m/s", "sliding variable (NaN for laws without one)", ("s1", "s2")),
    Block("z", 2, "m/s^2", "output-acceleration command z (NaN where a law has none)", ("z1", "z2")),
    Block("saturated", 1, "-", "1 when the command was scaled to its limit"),
    Block("gain", 1, "m/s^2", "switching gain in use (NaN for laws without one)"),
    Block("safe_stop", 1, "-", "1 when the measurement was physically impossible or the command not "
                               "finite, so the command is a safe stop (zero torques / zero speeds)"),
    Block("slip", 2, "-", "1 when the traction control flagged the wheel slipping", ("slip_r", "slip_l")),
    Block("bridged", 1, "-", "1 when the pose the law saw was dead-reckoned over a slip"),
    Block("traction_limit", 1, "N m", "the traction control's learned torque limit"),
    Block("seen", 5, "SI", "the measurement the law used: the one given, or its pose bridged over a slip",
          tuple("seen_" + n for n in ("x", "y", "theta", "v", "omega"))),
))
N_INFO = INFO.width
I_SAFE_STOP = INFO.index("safe_stop")

RECORD = Layout("record", (
    Block("t", 1, "s", "sample time t_k = k Ts"),
    Block("state", N_STATE, "SI", "true plant state at t_k", STATE_NAMES),
    Block("cmd", 2, "N m | m/s", "command computed at t_k (torques, or quantized rim speeds)",
          ("cmd_r", "cmd_l")),
    Block("y", 2, "m", "true output y = h(q)", ("y1", "y2")),
    Block("yd", 2, "m", "reference y_d", ("yd1", "yd2")),
    Block("e", 2, "m", "true output error y - y_d", ("e1", "e2")),
    Block("s", 2, "m/s", "sliding variable (NaN for laws without one)", ("s1", "s2")),
    Block("meas", N_MEAS, "SI", "what the controller saw (its sensors' measurement)",
          tuple("meas_" + n for n in MEASUREMENT.columns())),
    Block("saturated", 1, "-", "1 when the command was scaled to its limit"),
    Block("gain", 1, "m/s^2", "switching gain in use (NaN for laws without one)"),
    Block("slip", 2, "-", "1 when the traction control flagged the wheel slipping", ("slip_r", "slip_l")),
    Block("bridged", 1, "-", "1 when the pose the controller used was dead-reckoned over a slip"),
    Block("traction_limit", 1, "N m", "the traction control's learned torque limit"),
    Block("seen", N_MEAS, "SI", "the measurement the law used: meas, its pose bridged over slips",
          tuple("seen_" + n for n in MEASUREMENT.columns())),
))
N_REC = RECORD.width

#: "safe-stop": the controller refused its measurement or its own non-finite command and
#: commanded a stop (see `ismc.simulation.kernel.controller`).
STATUS_CODES = {"ok": 0, "diverged": 1, "non-finite": 2, "runaway": 3, "safe-stop": 4}
STATUS_NAMES = {v: k for k, v in STATUS_CODES.items()}

# Index constants for the compiled code (numba folds module-level ints).
X_X, X_Y, X_TH, X_V, X_W, X_PHI_R, X_PHI_L, X_TAU_R, X_TAU_L, X_SPIN_R, X_SPIN_L, X_TREAD_R, X_TREAD_L = (
    PLANT_STATE.index(n) for n in STATE_NAMES)
R_T = RECORD.start("t")
R_STATE = RECORD.start("state")
R_CMD = RECORD.start("cmd")
R_Y = RECORD.start("y")
R_YD = RECORD.start("yd")
R_E = RECORD.start("e")
R_S = RECORD.start("s")
R_MEAS = RECORD.start("meas")
R_SAT = RECORD.start("saturated")
R_GAIN = RECORD.start("gain")
R_SLIP = RECORD.start("slip")
R_BRIDGED = RECORD.start("bridged")
R_TLIMIT = RECORD.start("traction_limit")
R_SEEN = RECORD.start("seen")
STATUS_OK, STATUS_DIVERGED, STATUS_NONFINITE, STATUS_RUNAWAY, STATUS_SAFE_STOP = (
    STATUS_CODES[n] for n in ("ok", "diverged", "non-finite", "runaway", "safe-stop"))
