"""The Monte Carlo parameter space: which scalars a campaign can vary, and the draws.

`draw_configs(base, ranges, runs, seed)` is the Monte Carlo campaign: run i gets its own
generator from `SeedSequence(seed).spawn(runs)[i]`, draws each varied parameter uniformly in its
range, and gets its own config seed (sensor noise, random disturbance) from the same child.
The names that can be varied are the keys of `PARAMETERS`; `vary(config, values)` applies a set
of values with `dataclasses.replace` on the right sub-dataclass: plant parameters change the
plant's true robot and layers only, never the controller's nominal model.

    configs = draw_configs(paper_experiment("ismc"), {"mass": (3.0, 4.5)}, runs=1000, seed=1)
    batch = simulate_batch(configs, record=[0])
    batch.metric("max_error_m")            # (1000,)
    batch.records(0).error                 # (T, 2), as simulate(configs[0]).error
"""
from __future__ import annotations

import dataclasses
import functools
import inspect
import itertools
import math
import re
import types
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ismc.errors import ParameterError, check_int_range
from ismc.simulation.config import SimulationConfig

__all__ = ["PARAMETERS", "Parameter", "ParameterSpace", "vary", "parameter_value", "describe", "law_fields",
           "draw_configs"]


# --------------------------------------------------------------------------- parameter space

@dataclass(frozen=True, kw_only=True)
class Parameter:
    """A scalar that a campaign can vary. `target` is the sub-dataclass it lives in
    ("robot", "friction", "actuator", "sensors", "disturbance": the plant's true values;
    "pid", "law", "controller": the controller's gains; "pose": the initial pose), `fields` the
    field(s) it sets there (two for the "both wheels" names), `unit` its SI unit. A "law" field
    is looked up in the law's parameters, nested ones (an ISMC's PID) included."""

    name: str                # the name a campaign uses (``--vary NAME=lo:hi``), a key of PARAMETERS
    target: str
    fields: tuple[str, ...]
    unit: str
    doc: str                 # one line for help texts and reports


def _p(name, target, fields, unit, doc):
    return Parameter(name=name, target=target, fields=tuple(fields), unit=unit, doc=doc)


_PLANT_PARTS = ("robot", "friction", "actuator", "sensors", "link", "speed_interface", "disturbance", "traction")
_POSE_INDEX = {"x0": 0, "y0": 1, "theta0": 2}
#: Most fields of one sub-dataclass whose ranges are checked together (2**MAX_JOINT corners).
MAX_JOINT = 10

PARAMETERS: Mapping[str, Parameter] = types.MappingProxyType({p.name: p for p in (
    _p("mass", "robot", ["mass"], "kg", "true mass m"),
    _p("inertia", "robot", ["inertia"], "kg m^2", "true yaw inertia I"),
    _p("wheel_radius", "robot", ["wheel_radius_right", "wheel_radius_left"], "m",
       "true radius of both wheels (one value)"),
    _p("wheel_radius_right", "robot", ["wheel_radius_right"], "m", "true right wheel radius"),
    _p("wheel_radius_left", "robot", ["wheel_radius_left"], "m", "true left wheel radius"),
    _p("axle_length", "robot", ["axle_length"], "m", "true axle length D"),
    _p("coulomb", "friction", ["coulomb_right", "coulomb_left"], "N m",
       "Coulomb friction of both wheels (one value)"),
    _p("coulomb_right", "friction", ["coulomb_right"], "N m", "Coulomb friction, right wheel"),
    _p("coulomb_left", "friction", ["coulomb_left"], "N m", "Coulomb friction, left wheel"),
    _p("viscous", "friction", ["viscous_right", "viscous_left"], "N m s/rad",
       "viscous friction of both wheels (one value)"),
    _p("viscous_right", "friction", ["viscous_right"], "N m s/rad", "viscous friction, right wheel"),
    _p("viscous_left", "friction", ["viscous_left"], "N m s/rad", "viscous friction, left wheel"),
    _p("lag", "actuator", ["lag"], "s", "motor torque lag"),
    _p("torque_limit", "actuator", ["torque_limit"], "N m",
       "the driver's true torque limit per wheel (the controller's assumed one is "
       "controller_torque_limit)"),
    _p("position_noise", "sensors", ["position_noise"], "m", "std of the x, y measurement noise"),
    _p("heading_noise", "sensors", ["heading_noise"], "rad", "std of the heading noise"),
    _p("speed_noise", "sensors", ["speed_noise"], "m/s", "std of the speed noise"),
    _p("yaw_rate_noise", "sensors", ["yaw_rate_noise"], "rad/s", "std of the yaw-rate noise"),
    _p("command_latency", "link", ["command_latency"], "s",
       "time from the sampling instant to the new command acting, in [0, Ts)"),
    _p("disturbance_amplitude", "disturbance", ["amplitude_right", "amplitude_left"], "N m",
       "amplitude of the disturbance torque on both wheels (the base sets its kind)"),
    _p("mu", "traction", ["mu"], "-",
       "tyre-floor friction coefficient of the traction layer (a plant with traction, e.g. koala-lab-traction)"),
    _p("load_share", "traction", ["middle_share"], "-",
       "share of the weight on each middle wheel, in (0, 0.5] (traction layer; 1/6: six equal wheels)"),
    _p("kp", "law", ["kp"], "1/s^2", "PID proportional gain"),
    _p("ki", "law", ["ki"], "1/s^3", "PID integral gain"),
    _p("kd", "law", ["kd"], "1/s", "PID derivative gain"),
    _p("gain", "law", ["gain"], "m/s^2", "ISMC switching gain M"),
    _p("c1", "law", ["c1"], "1/s", "ISMC sliding-surface weight c1"),
    _p("c2", "law", ["c2"], "-", "ISMC sliding-surface weight c2"),
    _p("boundary_layer", "law", ["boundary_layer"], "m/s", "ISMC boundary layer phi (sat switching)"),
    _p("lookahead", "controller", ["lookahead"], "m", "lookahead L of the output point"),
    _p("controller_torque_limit", "controller", ["torque_limit"], "N m",
       "the torque limit the controller assumes"),
    _p("x0", "pose", ["initial_pose"], "m", "initial x"),
    _p("y0", "pose", ["initial_pose"], "m", "initial y"),
    _p("theta0", "pose", ["initial_pose"], "rad", "initial heading"),
)})


LAW_PREFIX = "law."


def _lookup(name: str) -> Parameter:
    if isinstance(name, str) and name.startswith(LAW_PREFIX) and len(name) > len(LAW_PREFIX):
        path = name[len(LAW_PREFIX):]
        return Parameter(name=name, target="law", fields=(path,), unit="",
                         doc=f"field {path} of the controller's law")
    try:
        return PARAMETERS[name]
    except (KeyError, TypeError):
        hint = _did_you_mean(name, PARAMETERS)
        raise ParameterError(f"unknown parameter {name!r}{hint}; the names that can be varied are: "
                             f"{', '.join(PARAMETERS)}, or law.FIELD for any numeric field of the "
                             f"controller's law (dotted for a nested one, e.g. law.pid.kp)") from None


def _did_you_mean(name, choices) -> str:
    import difflib
    close = difflib.get_close_matches(str(name), list(choices), n=1) if isinstance(name, str) else []
    return f" (did you mean {close[0]!r}?)" if close else ""


def law_fields(law) -> dict[str, float]:
    """{dotted path: value} of every numeric field of a law's parameters, nested dataclasses
    (an ISMC's PID: ``pid.kp``) included, in declaration order. Booleans and strings (a
    switching kind, anti-windup) are not numeric: a campaign cannot draw them.

    Examples
    --------
    >>> from ismc.control.registry import default_law
    >>> list(law_fields(default_law("pid")))
    ['kp', 'ki', 'kd']
    >>> list(law_fields(default_law("ismc")))[:4]
    ['pid.kp', 'pid.ki', 'pid.kd', 'c1']
    """
    out: dict[str, float] = {}
    for f in dataclasses.fields(law):
        v = getattr(law, f.name)
        if dataclasses.is_dataclass(v):
            out.update({f"{f.name}.{k}": x for k, x in law_fields(v).items()})
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[f.name] = float(v)
    return out


def _law_path(config: SimulationConfig, par: Parameter) -> str:
    """The dotted path in the law's parameters that `par` sets. A ``law.`` name must give the
    exact path; a short alias (kp, gain, ...) names a leaf that must be unique in the law (the
    ISMC's kp is its PID's)."""
    law = config.controller.law
    paths = law_fields(law)
    field = par.fields[0]
    if par.name.startswith(LAW_PREFIX):
        if field in paths:
            return field
        leaf = [p for p in paths if p.rsplit(".", 1)[-1] == field.rsplit(".", 1)[-1]]
        close = _did_you_mean(field, list(paths))  # on the paths alone: "law." would make all look alike
        hint = f" (did you mean law.{leaf[0]}?)" if len(leaf) == 1 else close.replace("'", "'law.", 1)
        what = _non_numeric(law, field)
        raise ParameterError(f"{par.name} is not a numeric field of the {config.controller.name} law"
                             f"{what}{hint}; its numeric fields are "
                             f"{', '.join(LAW_PREFIX + p for p in paths)}")
    found = [p for p in paths if p.rsplit(".", 1)[-1] == field]
    if len(found) != 1:
        raise ParameterError(f"{par.name} is not a parameter of the {config.controller.name} law; its "
                             f"numeric fields are {', '.join(paths)} (vary them as law.FIELD)")
    return found[0]


def _non_numeric(law, path: str) -> str:
    """' (FIELD is a str)' when `path` exists in the law but is not a number, else ''."""
    obj = law
    for attr in path.split("."):
        if not dataclasses.is_dataclass(obj) or attr not in {f.name for f in dataclasses.fields(obj)}:
            return ""
        obj = getattr(obj, attr)
    return f" ({path} is a {type(obj).__name__}, not a number)"


def _replace_law(law, values: Mapping[str, float]):
    """`law` with `values` ({dotted path: value}) set, each nested dataclass replaced once so
    its own checks (the PID's Routh-Hurwitz condition) see all its new values together."""
    own: dict[str, object] = {}
    nested: dict[str, dict[str, float]] = {}
    for path, v in values.items():
        head, dot, rest = path.partition(".")
        if dot:
            nested.setdefault(head, {})[rest] = v
        else:
            own[head] = v
    for attr, inner in nested.items():
        own[attr] = _replace_law(getattr(law, attr), inner)
    return dataclasses.replace(law, **own)


_UNIT = re.compile(r"^\s+(\w+)\s*:.*#.*?\[([^\]]+)\]")


@functools.lru_cache(maxsize=None)
def _class_units(cls: type) -> dict[str, str]:
    """{field: unit} from the ``# [unit]`` comments of a parameter class's fields (the
    project's convention, e.g. ``kp: NonNegative = 9.17    # [1/s^2]``); {} without source."""
    try:
        lines = inspect.getsource(cls).splitlines()
    except (OSError, TypeError):
        return {}
    return {m.group(1): m.group(2).strip() for m in map(_UNIT.match, lines) if m}


def describe(config: SimulationConfig, name: str) -> Parameter:
    """The `Parameter` `name` stands for in `config`, with its unit and doc: a name of
    `PARAMETERS` as is, a ``law.FIELD`` with the unit of the field's ``# [unit]`` comment in
    its law's class ("" when there is none) and a doc naming the law. ParameterError if the
    name does not exist for this config's law."""
    par = _lookup(name)
    if par.target != "law":
        return par
    path = _law_path(config, par)
    obj = config.controller.law
    *parents, leaf = path.split(".")
    for attr in parents:
        obj = getattr(obj, attr)
    unit = _class_units(type(obj)).get(leaf, par.unit)
    doc = par.doc if not par.name.startswith(LAW_PREFIX) else (
        f"field {path} of the {config.controller.name} law")
    return Parameter(name=name, target="law", fields=(path,), unit=unit or par.unit, doc=doc)


def vary(config: SimulationConfig, values: Mapping[str, float], *,
         seed: int | None = None) -> SimulationConfig:
    """`config` with the parameters `values` ({name: value}, names from `PARAMETERS` or
    ``law.FIELD``) set, and its seed replaced when `seed` is given. Each sub-dataclass is
    replaced once, so its `__post_init__` checks every new value (a bad one raises
    ParameterError naming the field). Plant parameters change `config.plant` only: the
    controller's nominal model stays. A "both wheels" name and a one-wheel name for the same
    field: the later in `values` wins.

    Examples
    --------
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> base = paper_experiment("ismc", "ideal")
    >>> c = vary(base, {"mass": 4.0, "gain": 2.0, "theta0": 0.5})
    >>> c.plant.robot.mass, c.controller.nominal.mass     # the true robot changes, the model stays
    (4.0, 3.6)
    >>> c.controller.law.gain, c.initial_pose
    (2.0, (0.0, 0.0, 0.5))
    >>> vary(base, {"mass": -1.0})
    Traceback (most recent call last):
    ...
    ismc.errors.ParameterError: RobotParams.mass must be in (0, inf), got -1
    """
    if not isinstance(config, SimulationConfig):
        raise ParameterError(f"config must be a SimulationConfig, got {type(config).__name__}")
    groups: dict[str, dict[str, float]] = {}
    pose = None
    for name, value in values.items():
        par = _lookup(name)
        if isinstance(value, bool):
            raise ParameterError(f"{name} must be a number, got {value!r}")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number, got {value!r}") from None
        if par.target == "pose":
            pose = list(config.initial_pose) if pose is None else pose
            pose[_POSE_INDEX[name]] = value
            continue
        if par.target == "law":
            groups.setdefault("law", {})[_law_path(config, par)] = value
            continue
        for f in par.fields:
            groups.setdefault(par.target, {})[f] = value
    changes = {}
    plant = config.plant
    parts = {part: dataclasses.replace(getattr(plant, part), **groups[part])
             for part in _PLANT_PARTS if part in groups}
    if parts:
        changes["plant"] = dataclasses.replace(plant, **parts)
    ctrl = config.controller
    if "law" in groups or "controller" in groups:
        law = _replace_law(ctrl.law, groups["law"]) if "law" in groups else ctrl.law
        changes["controller"] = dataclasses.replace(ctrl, law=law, **groups.get("controller", {}))
    if pose is not None:
        changes["initial_pose"] = tuple(pose)
    if seed is not None:
        changes["seed"] = seed
    return dataclasses.replace(config, **changes) if changes else config


def parameter_value(config: SimulationConfig, name: str) -> float:
    """The value of parameter `name` in `config` (for a "both wheels" name, the right one's)."""
    par = _lookup(name)
    if par.target == "pose":
        return float(config.initial_pose[_POSE_INDEX[name]])
    if par.target in _PLANT_PARTS:
        obj = getattr(config.plant, par.target)
    elif par.target == "law":
        return law_fields(config.controller.law)[_law_path(config, par)]
    else:
        obj = config.controller
    return float(getattr(obj, par.fields[0]))


class ParameterSpace:
    """Validated uniform ranges {name: (lo, hi)} over names of `PARAMETERS`; lo == hi fixes a
    value. Immutable; `names` keeps the order given, which is the order of the draws.

    Examples
    --------
    >>> import numpy as np
    >>> space = ParameterSpace({"mass": (3.0, 4.5), "coulomb": (0.0, 0.1)})
    >>> space, len(space)
    (ParameterSpace(mass=(3, 4.5), coulomb=(0, 0.1)), 2)
    >>> values = space.draw(np.random.default_rng(0))
    >>> list(values), 3.0 <= values["mass"] <= 4.5
    (['mass', 'coulomb'], True)
    >>> ParameterSpace({"mass": (4.5, 3.0)})
    Traceback (most recent call last):
    ...
    ismc.errors.ParameterError: range of mass is empty: lo = 4.5 > hi = 3; give lo <= hi
    """

    __slots__ = ("names", "low", "high")

    def __init__(self, ranges: Mapping[str, tuple[float, float]]):
        if not isinstance(ranges, Mapping):
            raise ParameterError(f"ranges must be a dict {{name: (lo, hi)}}, got {type(ranges).__name__}")
        names, low, high = [], [], []
        for name, rng in ranges.items():
            _lookup(name)
            try:
                if any(isinstance(x, (bool, np.bool_, str, bytes)) for x in rng):
                    raise TypeError  # float('3') and float(True) would take them as numbers
                lo, hi = (float(x) for x in rng)
            except (TypeError, ValueError):
                raise ParameterError(f"range of {name} must be a pair (lo, hi) of numbers, "
                                     f"got {rng!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise ParameterError(f"range of {name} must be finite, got ({lo:g}, {hi:g})")
            if lo > hi:
                raise ParameterError(f"range of {name} is empty: lo = {lo:g} > hi = {hi:g}; give lo <= hi")
            names.append(name)
            low.append(lo)
            high.append(hi)
        object.__setattr__(self, "names", tuple(names))
        object.__setattr__(self, "low", np.array(low, dtype=float))
        object.__setattr__(self, "high", np.array(high, dtype=float))
        self.low.flags.writeable = False
        self.high.flags.writeable = False

    def __setattr__(self, name, value):
        raise AttributeError("ParameterSpace is immutable")

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}=({lo:g}, {hi:g})" for n, lo, hi in zip(self.names, self.low, self.high))
        return f"ParameterSpace({inner})"

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        """{name: (lo, hi)} as plain floats, in the order of the draws."""
        return {n: (float(lo), float(hi)) for n, lo, hi in zip(self.names, self.low, self.high)}

    def check(self, base: SimulationConfig) -> None:
        """Raise ParameterError unless every value of every range is accepted by `base`.

        Each parameter's accepted set is an interval (open or closed at its ends), except that
        0 can be special inside it: a layer switched off at exactly 0 (an actuator lag of 0 is
        no lag), a singular value. So the
        probes are both ends, the floats next to them inside the range, and 0 with its two
        neighbours when the range contains it: every value is accepted iff the probes are."""
        for name, lo, hi in zip(self.names, self.low, self.high):
            parameter_value(base, name)  # the parameter exists in base (an ISMC gain needs an ISMC)
            for value in _probes(float(lo), float(hi)):
                try:
                    vary(base, {name: value})
                except ParameterError as err:
                    inside = "" if value in (lo, hi) else f" (it contains {value:g})"
                    raise ParameterError(f"range of {name} [{lo:g}, {hi:g}] is not allowed{inside}: {err}",
                                         path=(name,), detail=f"[{lo:g}, {hi:g}]{inside}: {err}") from None
        self._check_together(base)

    def _check_together(self, base: SimulationConfig) -> None:
        """The cross-field checks of a sub-dataclass (the PID's kd kp > ki, an adaptive law's
        gain_max >= gain_min) over the box of its varied fields: every corner is tried. Those
        conditions are monotone in each field, so the box is allowed iff its corners are."""
        groups: dict[str, list[int]] = {}
        for i, name in enumerate(self.names):
            target = _lookup(name).target
            if target != "pose":
                groups.setdefault(target, []).append(i)
        for idx in groups.values():
            if len(idx) < 2 or len(idx) > MAX_JOINT:
                continue
            for corner in itertools.product(*[(float(self.low[i]), float(self.high[i])) for i in idx]):
                values = {self.names[i]: v for i, v in zip(idx, corner)}
                try:
                    vary(base, values)
                except ParameterError as err:
                    at = ", ".join(f"{n} = {v:g}" for n, v in values.items())
                    rngs = " and ".join(f"{self.names[i]} [{self.low[i]:g}, {self.high[i]:g}]" for i in idx)
                    raise ParameterError(f"ranges {rngs} are not allowed together (at {at}): {err}",
                                         path=(self.names[idx[0]],),
                                         detail=f"not allowed with the other ranges (at {at}): {err}") from None

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """One uniform value per name, in order, one `rng.random()` each (also for lo == hi)."""
        u = rng.random(len(self.names))
        x = np.where(self.low == self.high, self.low,
                     np.minimum(self.low + (self.high - self.low) * u, self.high))
        return {n: float(v) for n, v in zip(self.names, x)}


#: Most varied names whose box corners `ParameterSpace.check` tries jointly (2^k configs).
MAX_CORNER_NAMES = 10


def _probes(lo: float, hi: float) -> list[float]:
    """The values `ParameterSpace.check` tries for the range [lo, hi] (see there)."""
    out = [lo, hi, math.nextafter(lo, hi), math.nextafter(hi, lo)]
    if lo <= 0.0 <= hi:
        out += [0.0, max(lo, math.nextafter(0.0, -1.0)), min(hi, math.nextafter(0.0, 1.0))]
    return list(dict.fromkeys(out))


def _run_seed(child: np.random.SeedSequence) -> int:
    """The integer config seed of a run, from its SeedSequence child (a stream apart from the
    one its parameter values are drawn from)."""
    grandchild = np.random.SeedSequence(child.entropy, spawn_key=child.spawn_key + (0,),
                                        pool_size=child.pool_size)
    return int(grandchild.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def draw_configs(base: SimulationConfig, ranges: Mapping[str, tuple[float, float]], runs: int,
                 seed: int) -> list[SimulationConfig]:
    """`runs` configurations around `base` for a Monte Carlo campaign.

    Run i draws from its own generator `default_rng(SeedSequence(seed).spawn(runs)[i])` one
    uniform value in [lo, hi] per name of `ranges`, in the order given, and takes as its config
    seed (its sensor noise, its random disturbance) an integer derived from the same child.
    The result depends only on (base, ranges, runs, seed); run i's values and seed do not
    depend on `runs`.

    Runs may differ in their timing (Ts, the RK4 substeps an actuator lag needs, the command
    latency): `simulate_batch` runs them together anyway, each with its own substep plan, so
    `simulate(configs[i])` is run i.

    Parameters
    ----------
    base : SimulationConfig
        The config every run starts from.
    ranges : dict or ParameterSpace
        {name: (lo, hi)} over names of `PARAMETERS` (or ``law.FIELD``), in the draws' order.
    runs : int
        Number of configs, in [1, 1e9].
    seed : int
        The campaign's seed, in [0, 2**63 - 1].

    Returns
    -------
    list of SimulationConfig
        `runs` configs, each with its own seed.

    Examples
    --------
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> base = paper_experiment("ismc", "koala-lab", t_end=2.0)
    >>> configs = draw_configs(base, {"mass": (3.0, 4.5)}, runs=3, seed=7)
    >>> [round(c.plant.robot.mass, 4) for c in configs]
    [4.1968, 3.7209, 3.9481]
    >>> more = draw_configs(base, {"mass": (3.0, 4.5)}, runs=5, seed=7)
    >>> more[:3] == configs                  # run i does not depend on how many runs there are
    True
    >>> len({c.seed for c in more})          # each run its own noise stream
    5
    """
    if not isinstance(base, SimulationConfig):
        raise ParameterError(f"base must be a SimulationConfig, got {type(base).__name__}")
    space = ranges if isinstance(ranges, ParameterSpace) else ParameterSpace(ranges)
    runs = check_int_range("runs", runs, 1, 10**9)
    seed = check_int_range("seed", seed, 0, 2**63 - 1)
    space.check(base)
    configs = []
    for child in np.random.SeedSequence(seed).spawn(runs):
        values = space.draw(np.random.default_rng(child))
        configs.append(vary(base, values, seed=_run_seed(child)))
    return configs
