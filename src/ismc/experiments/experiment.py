"""Experiment files: `ismc run EXPERIMENT.toml` runs anything the command line can run.

    kind = "simulate"              # "simulate" | "campaign" | "reproduce" | "compare" | "tune" | "emulate"
    out = "out/lab-gains"          # the result directory (`ismc run --out DIR` overrides it)

    [start]                        # where the config starts: the paper's experiment (section 6)
    scenario = "koala-lab"         # a scenario of experiments.scenarios (koala-speed for a velocity law)
    controller = "ismc"            # a registered law (ismc.control.registry)

    [config]                       # any field of SimulationConfig, as SimulationConfig.to_dict()
    t_end = 4.0                    #   names them; what is not given keeps the start's value
    [config.reference]             # the reference: name = "eight" | "circle" | "line" with its
    name = "circle"                #   fields (radius, period, ...), or data (docs/references.md):
    radius = 0.5                   #   name = "file", path = "track.csv" (relative to the working
    period = 20.0                  #   directory; columns t,x,y, or x,y with speed = M/S), or
                                   #   name = "waypoints", points = [[0, 0], [1, 0]], speed = 0.2
    [config.controller.law]        # the law's gains; `name = "pid"` switches to another law
    gain = 1.5                     #   (from that law's defaults)
    [config.plant.friction]
    coulomb_right = 0.03

    [campaign]                     # kind = "campaign": ismc batch's options
    runs = 200
    seed = 7
    [campaign.vary]                # uniform ranges [lo, hi], names of experiments.parameters
    mass = [3.0, 4.5]
    "law.pid.kp" = [5.0, 10.0]     #   or any numeric field of the law, dotted, quoted

    [reproduce]                    # kind = "reproduce": ismc reproduce's options
    scenario = "koala-lab"

    [compare]                      # kind = "compare": ismc compare's options
    laws = ["pid", "ismc"]         #   (default: every registered law)
    runs = 100
    [compare.vary]                 #   (default: the judging campaign's ranges)
    mass = [2.52, 5.04]

    [emulator]                     # kind = "emulate": ismc koala-emulator's options
    link = "/tmp/koala"            #   the pty's symlink (required)
    robot = "koala25"              #   "koala" (pre-2.5, default) or "koala25"
    faults = ["drop:40"]           #   as --fault
    [world]                        #   what its sensors see (ismc.hardware.world.World) [m]
    walls = [[0.45, -2.0, 0.45, 2.0]]          # segments x1, y1, x2, y2
    obstacles = [[1.0, 1.0, 0.1]]              # discs x, y, radius

    [tune]                         # kind = "tune": ismc tune's options (ismc.experiments.tune)
    law = "ismc"
    trials = 20
    [tune.gains]                   #   the searched box, law.FIELD names
    "law.gain" = [0.5, 3.0]

The [config] table goes through `SimulationConfig.from_dict` after it is merged into the
start's config, so it has the API's own schema and checks; unknown keys anywhere are errors.
Every error is one line naming the file, the line and the key:

    examples/x.toml:12: config.plant.robot.mass must be in (0, inf), got -1

Each run stores the *resolved* experiment (the complete config, every option) as
``experiment.toml`` in its result directory (``_experiment.toml`` in a campaign's, where the
leading underscore keeps Parquet readers from taking it for data, as ``_campaign.json``);
``ismc run DIR`` (or that file) runs it again, bit for bit. A new kind is a table here (its options as a `params` class), a branch in
`resolve` and a runner in `RUNNERS` (see `_KINDS`).
"""
from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from ismc.control import registry
from ismc.errors import ParameterError
from typing import Annotated

from ismc.schema import Allowed, Count, Field, Pair, Positive, build, params, to_data

__all__ = ["Experiment", "load_experiment", "resolve", "run_experiment", "EXPERIMENT_FILE",
           "CAMPAIGN_EXPERIMENT_FILE", "experiment_file"]

EXPERIMENT_FILE = "experiment.toml"
#: In a campaign directory: pyarrow / pandas read every file of DIR as Parquet except those
#: starting with "_" or ".".
CAMPAIGN_EXPERIMENT_FILE = "_experiment.toml"


def experiment_file(kind: str) -> str:
    """The name of the resolved experiment in a result directory of `kind`."""
    return CAMPAIGN_EXPERIMENT_FILE if kind == "campaign" else EXPERIMENT_FILE
_TOP_KEYS = ("kind", "out", "start", "config", "campaign", "reproduce", "compare", "tune", "emulator", "world")


# --------------------------------------------------------------------------- the tables

@params
class Start:
    """Where [config] starts: `paper_experiment(controller, scenario, speed_lead=...)`;
    speed_lead (speed scenarios): the set-points' lead, seconds or an identification file
    (`ismc identify --out`, a path relative to the working directory); the resolved
    experiment keeps the seconds."""

    scenario: str = "koala-lab"
    controller: str = "ismc"
    speed_lead: float | str | None = None

    def __post_init__(self):
        from ismc.experiments.scenarios import SCENARIOS
        if self.scenario not in SCENARIOS:
            from ismc.schema import field_error
            raise field_error(self, "scenario", f"must be one of {', '.join(SCENARIOS)}; got {self.scenario!r}")
        if self.controller not in registry.law_names():
            from ismc.schema import field_error
            raise field_error(self, "controller", f"must be one of {', '.join(registry.law_names())}; "
                                                  f"got {self.controller!r}")


@params
class CampaignOptions:
    """`ismc batch`'s options: runs, seed, time series kept (record), chunk size (None: sized
    from the measured time per run), and the varied ranges {name: (lo, hi)}."""

    runs: Count(1, 10**9 - 1) = 100
    seed: Count(0, 2**63 - 1) = 0
    record: Count(0, 10**9 - 1) = 0
    chunk_size: Count(1, 10**9) | None = None
    vary: dict[str, Pair] = field(default_factory=dict)

    def __post_init__(self):
        if self.record > self.runs:
            from ismc.schema import field_error
            raise field_error(self, "record", f"must be in [0, runs = {self.runs}], got {self.record}")


@params
class ReproduceOptions:
    """`ismc reproduce`'s options: the plant scenario, and (to shorten it) t_end and the start
    of the metric window transient_s [s]."""

    scenario: Literal["ideal", "koala-lab"] = "koala-lab"
    t_end: Positive | None = None
    transient_s: Positive | None = None


@params
class CompareOptions:
    """`ismc compare`'s options (`ismc.experiments.compare.CompareSpec`): the laws (None: every
    registered one), the varied ranges (None: the judging campaign's), runs, seed, the
    campaign's scenario, t_end [s] and the after-transient window's start transient_s [s]
    (None: 40 s, or half a shorter run)."""

    laws: list[str] | None = None
    vary: dict[str, Pair] | None = None
    runs: Count(1, 10**7) = 1000
    seed: Count(0, 2**63 - 1) = 11
    scenario: str = "koala-lab"
    t_end: Positive = 80.0
    transient_s: Positive | None = None

    def spec(self):
        """The `CompareSpec` (which checks the laws, the scenario and every range)."""
        from ismc.experiments import compare as C
        kwargs = {"runs": self.runs, "seed": self.seed, "scenario": self.scenario, "t_end": self.t_end,
                  "transient_s": self.transient_s}
        if self.laws is not None:
            kwargs["laws"] = tuple(self.laws)
        ranges = {k: tuple(v) for k, v in self.vary.items()} if self.vary is not None else C.JUDGING_RANGES
        return C.CompareSpec.from_mapping(ranges, **kwargs)


@params
class TuneOptions:
    """`ismc tune`'s options (`ismc.experiments.tune.TuneSpec`): the law, the searched gains
    {law.FIELD: [lo, hi]}, the uncertainty ranges (None: the judging campaign's), runs per
    trial, trials, seed, scenario, t_end [s], transient_s [s], quantile, tv_max [N m]."""

    law: str = "ismc"
    gains: dict[str, Pair] = field(default_factory=dict)
    vary: dict[str, Pair] | None = None
    runs: Count(1, 10**6) = 100
    trials: Count(1, 10**5) = 20
    seed: Count(0, 2**63 - 1) = 0
    scenario: str = "koala-lab"
    t_end: Positive = 80.0
    transient_s: Positive | None = None
    quantile: Positive = 95.0
    tv_max: Positive | None = None

    def spec(self):
        """The `TuneSpec` (which checks the law, the gains' box and the ranges)."""
        from ismc.experiments import tune as T
        kwargs = {"ranges": {k: tuple(v) for k, v in self.vary.items()}} if self.vary is not None else {}
        return T.TuneSpec(law=self.law, gains={k: tuple(v) for k, v in self.gains.items()}, runs=self.runs,
                          trials=self.trials, seed=self.seed, scenario=self.scenario, t_end=self.t_end,
                          transient_s=self.transient_s, quantile=self.quantile, tv_max=self.tv_max, **kwargs)


@params
class EmulatorOptions:
    """`ismc koala-emulator`'s options: the pty's symlink `link`, the robot ("koala" pre-2.5 or
    "koala25"), the modelled baud (None: the robot's), the battery voltage [V] it reports, and
    the injected faults (`ismc.hardware.emulator.Fault.parse` strings)."""

    link: str
    robot: Literal["koala", "koala25"] = "koala"
    baud: Literal[9600, 19200, 38400, 57600, 115200] | None = None
    battery: Annotated[float, Field(ge=0, le=30), Allowed("in [0, 30] V")] = 12.0
    faults: list[str] = field(default_factory=list)

    def __post_init__(self):
        from ismc.schema import field_error
        if not self.link.strip():
            raise field_error(self, "link", "must be a path, got ''")
        from ismc.hardware.emulator import Fault
        for i, f in enumerate(self.faults):
            try:
                Fault.parse(f)
            except ParameterError as exc:
                raise field_error(self, "faults", f"[{i}]: {exc}") from None


@dataclass(frozen=True)
class Experiment:
    """A resolved experiment: `kind`, its output directory, and its complete data (`data`,
    what `experiment.toml` holds), with the objects it makes: the config (simulate, campaign),
    the campaign options or the reproduce options."""

    kind: str
    out: str    # the result directory (the file's `out`, or `ismc run --out DIR`)
    data: dict
    config: object = None
    campaign: CampaignOptions | None = None
    reproduce: ReproduceOptions | None = None
    compare: object = None    # a compare.CompareSpec
    tune: object = None       # a tune.TuneSpec
    emulator: EmulatorOptions | None = None   # kind emulate: ismc koala-emulator's options ([emulator])
    world: object = None      # an ismc.hardware.world.World (kind emulate)


# --------------------------------------------------------------------------- resolving

def _merge(base: dict, over: Mapping, tagged: frozenset = frozenset({"law", "reference"})) -> dict:
    """`over` merged into a copy of `base`, table by table. A law or reference table whose
    ``name`` differs from the base's replaces it (its other fields start from that class's
    defaults, which `_defaults_for` fills in)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            if key in tagged and "name" in value and value["name"] != out[key].get("name"):
                out[key] = _defaults_for(key, value["name"], out[key])
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _defaults_for(key: str, name, current: dict) -> dict:
    try:
        if key == "law":
            return {"name": name, **to_data(registry.default_law(name), json=False)}
        from ismc.references.trajectories import reference_class
        return {"name": name, **to_data(reference_class(name)(), json=False)}
    except ParameterError:
        return {"name": name}  # the build names the bad name, with its line


def _table(data: Mapping, key: str) -> Mapping:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise ParameterError(f"{key} must be a table ([{key}]), got {type(value).__name__}", path=(key,),
                             detail=f"must be a table ([{key}]), got {type(value).__name__}")
    return value


def resolve(data: Mapping, *, out: str | None = None) -> Experiment:
    """The `Experiment` of an experiment file's data (see the module doc); `out` overrides the
    file's. ParameterError (with `path` set to the key) for anything wrong."""
    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.config import SimulationConfig

    if not isinstance(data, Mapping):
        raise ParameterError(f"an experiment must be a table, got {type(data).__name__}")
    for key in data:
        if key not in _TOP_KEYS:
            raise ParameterError(f"unknown key {key!r}; an experiment's keys are {', '.join(_TOP_KEYS)}",
                                 path=(key,), detail=f"is not a key of an experiment ({', '.join(_TOP_KEYS)})")
    kind = data.get("kind")
    if kind not in _KINDS:
        detail = f"must be one of {', '.join(_KINDS)}; got {kind!r}"
        raise ParameterError(f"kind {detail}", path=("kind",), detail=detail)
    for key in ("start", "config", "campaign", "reproduce", "compare", "tune", "emulator", "world"):  # every table
        if key in data and key not in _KINDS[kind]:
            detail = f"is not used by kind = {kind!r} (its tables: {', '.join(_KINDS[kind]) or 'none'})"
            raise ParameterError(f"[{key}] {detail}", path=(key,), detail=detail)
    out = out if out is not None else data.get("out")
    if not isinstance(out, str) or not out.strip():
        detail = f"must be the result directory, a non-empty string (or ismc run --out DIR); got {out!r}"
        raise ParameterError(f"out {detail}", path=("out",), detail=detail)
    resolved: dict = {"kind": kind, "out": out}
    exp = {"kind": kind, "out": out}
    if "start" in _KINDS[kind]:
        start = build(Start, _table(data, "start"), path=("start",), complete=False)
        if start.speed_lead is not None:
            from ismc.control.identify import lead_seconds
            try:
                start = dataclasses.replace(start, speed_lead=lead_seconds(start.speed_lead))
                base = paper_experiment(start.controller, start.scenario, speed_lead=start.speed_lead)
            except ParameterError as exc:
                msg = str(exc).removeprefix("speed_lead ")
                raise ParameterError(f"start.speed_lead {msg}" if msg != str(exc) else f"start.speed_lead: {msg}",
                                     path=("start", "speed_lead")) from None
        else:
            base = paper_experiment(start.controller, start.scenario)
        over = _table(data, "config")
        if isinstance(over.get("reference"), Mapping):  # name = "file" / "waypoints": the table's samples
            from ismc.references.tabulated import expand_reference_data
            over = {**over, "reference": expand_reference_data(over["reference"])}
        merged = _merge(to_data(base, json=False), over)
        if merged["reference"].get("name") == "table" and "t_end" not in over:
            merged["t_end"] = None  # a table runs for its own length (the start's 80 s may pass its end)
        config = SimulationConfig.from_dict(merged, path=("config",))
        config = _window(config, over)
        from ismc.references.trajectories import check_feasible
        try:  # before any run, as on the command line
            check_feasible(config.reference, config.plant.robot, L=config.controller.lookahead,
                           t_end=config.end_time, torque_limit=config.plant.actuator.torque_limit,
                           what=f"the start's scenario {start.scenario}")
        except ParameterError as exc:
            raise ParameterError(f"config.reference: {exc}", path=("config", "reference"), detail=str(exc)) from None
        resolved["start"] = to_data(start, json=False)
        resolved["config"] = to_data(config, json=False)
        exp["config"] = config
    if kind == "campaign":
        options = build(CampaignOptions, _table(data, "campaign"), path=("campaign",), complete=False)
        _check_ranges(options.vary, exp["config"])
        resolved["campaign"] = to_data(options, json=False)
        exp["campaign"] = options
    if kind == "reproduce":
        options = build(ReproduceOptions, _table(data, "reproduce"), path=("reproduce",), complete=False)
        from ismc.experiments.reproduce import configs
        try:  # the runs it will make: t_end and transient_s checked before any work
            configs(options.scenario, t_end=options.t_end, transient_s=options.transient_s)
        except ParameterError as exc:
            raise ParameterError(str(exc), path=("reproduce",) + (exc.path or ("t_end",)),
                                 detail=exc.detail) from None
        resolved["reproduce"] = to_data(options, json=False)
        exp["reproduce"] = options
    if kind == "compare":
        options = build(CompareOptions, _table(data, "compare"), path=("compare",), complete=False)
        try:
            spec = options.spec()
        except ParameterError as exc:  # the spec's own checks: laws, scenario, ranges for every law
            raise ParameterError(str(exc), path=("compare",) + _compare_key(str(exc))) from None
        d = spec.to_dict()
        resolved["compare"] = {"laws": d["laws"], "vary": d["ranges"], "runs": d["runs"], "seed": d["seed"],
                               "scenario": d["scenario"], "t_end": d["t_end"], "transient_s": d["transient_s"]}
        exp["compare"] = spec
    if kind == "tune":
        options = build(TuneOptions, _table(data, "tune"), path=("tune",), complete=False)
        try:
            spec = options.spec()
        except ParameterError as exc:
            raise ParameterError(str(exc), path=("tune", _tune_key(str(exc)))) from None
        resolved["tune"] = to_data(options, json=False)
        exp["tune"] = spec
    if kind == "emulate":
        from ismc.hardware.world import World
        options = build(EmulatorOptions, _table(data, "emulator"), path=("emulator",), complete=False)
        world = World.from_dict(_table(data, "world"), path=("world",))
        resolved["emulator"] = to_data(options, json=False)
        resolved["world"] = to_data(world, json=False)
        exp["emulator"], exp["world"] = options, world
    return Experiment(data=resolved, **exp)


def _window(config, table: Mapping):
    """`config` with its after-transient window checked ([config] transient_s must be below
    the run's end) or, when the file does not set it, the commands' default
    (`ismc.simulation.metrics.default_transient`: 40 s, or half a run of up to 40 s)."""
    from ismc.simulation.metrics import check_window, default_transient

    if "transient_s" not in table:
        return config.replace(transient_s=default_transient(config.end_time))
    try:
        check_window(config.transient_s, config.end_time)
    except ParameterError as exc:
        detail = str(exc).removeprefix("transient_s ")
        raise ParameterError(f"config.transient_s {detail}", path=("config", "transient_s"), detail=detail) from None
    return config


def _tune_key(message: str) -> str:
    """The [tune] key a TuneSpec message is about (its messages start with the name)."""
    first = message.split(" ", 1)[0]
    if first in ("runs", "trials", "seed", "scenario", "t_end", "transient_s", "quantile", "tv_max"):
        return first
    if first == "controller":
        return "law"
    if first in ("range", "ranges") and not message.split(" ")[2].startswith("law."):
        return "vary"   # "range of mass [..]": a drawn parameter
    return "gains"


def _compare_key(message: str) -> tuple[str, ...]:
    """The [compare] key a CompareSpec message is about (its messages start with the name)."""
    for key in ("laws", "runs", "seed", "scenario", "t_end", "transient_s"):
        if message.startswith(key):
            return (key,)
    if message.startswith(("controller", "law ")):
        return ("laws",)
    return ("vary",)


def _check_ranges(ranges: Mapping, config) -> None:
    """Every varied name exists and every value of its range is valid for `config` (the
    campaign's own check, with the key's path so the error points at its line)."""
    from ismc.experiments.parameters import ParameterSpace

    for name, rng in ranges.items():
        try:
            ParameterSpace({name: tuple(rng)}).check(config)
        except ParameterError as exc:
            raise ParameterError(str(exc), path=("campaign", "vary", name)) from None
    try:  # the ranges together (the PID's kd kp > ki over the box of its varied gains)
        ParameterSpace({k: tuple(v) for k, v in ranges.items()}).check(config)
    except ParameterError as exc:
        raise ParameterError(str(exc), path=("campaign", "vary") + tuple(exc.path or ())) from None


def load_experiment(path, *, out: str | None = None) -> Experiment:
    """Read and resolve the experiment file `path`: one ParameterError line
    ``FILE:LINE: key.path what is wrong`` for anything wrong in it."""
    from ismc.io.tomlfile import key_line, read_toml

    p = Path(path)
    if p.is_dir():  # a result directory: its resolved experiment
        found = [p / n for n in (EXPERIMENT_FILE, CAMPAIGN_EXPERIMENT_FILE) if (p / n).is_file()]
        if not found:
            raise ParameterError(f"{str(p)!r} is a directory without {EXPERIMENT_FILE} or "
                                 f"{CAMPAIGN_EXPERIMENT_FILE}; give an experiment file")
        path = found[0]
    data, text = read_toml(path)
    try:
        return resolve(data, out=out)
    except ParameterError as exc:
        line = key_line(text, exc.path) if exc.path else None
        where = f"{path}:{line}" if line else str(path)
        if exc.path and exc.detail:
            message = f"{_dotted(exc.path)} {exc.detail}"
        else:
            message = str(exc)
        raise ParameterError(f"{where}: {message}", path=exc.path, detail=exc.detail) from None


def _dotted(path) -> str:
    from ismc.schema import _dotted as dotted
    return dotted(path)


# --------------------------------------------------------------------------- running

def _header(exp: Experiment) -> str:
    import ismc
    return (f"The resolved experiment (ismc {ismc.__version__}): every option and the complete config.\n"
            f"`ismc run {Path(exp.out) / experiment_file(exp.kind)}` runs it again, bit for bit.")


def _write_experiment(exp: Experiment) -> Path:
    from ismc.io.tomlfile import write_toml
    return write_toml(Path(exp.out) / experiment_file(exp.kind), exp.data, header=_header(exp))


def _run_simulate(exp: Experiment, *, echo: Callable[[str], object], **_) -> int:
    from ismc.experiments.tables import metric_table
    from ismc.io.store import save_result
    from ismc.simulation.metrics import compute_metrics
    from ismc.simulation.simulate import simulate

    from ismc.references.options import describe
    from ismc.references.trajectories import feasibility_line

    cfg = exp.config
    feasible = feasibility_line(cfg.reference.feasibility(cfg.plant.robot, L=cfg.controller.lookahead,
                                                          t_end=cfg.end_time,
                                                          torque_limit=cfg.plant.actuator.torque_limit))
    result = simulate(cfg)
    metrics = compute_metrics(result)
    name = cfg.controller.name
    echo(feasible)
    echo(f"{name} on {describe(cfg.reference)}, {cfg.end_time:g} s, Ts = {cfg.ts:g} s: {result.status}")
    echo(metric_table({name: metrics}, window_s=cfg.transient_s))
    save_result(result, exp.out)
    path = _write_experiment(exp)
    echo(f"wrote {exp.out} (arrays.npz, config.json, {path.name})")
    return 0 if result.status == "ok" else 1


def _campaign_spec(exp: Experiment):
    from ismc.experiments import campaign as C
    from ismc.references.options import describe
    opt = exp.campaign
    return C.CampaignSpec.from_config(exp.config, {k: tuple(v) for k, v in opt.vary.items()}, runs=opt.runs,
                                      seed=opt.seed, record=opt.record, chunk_size=opt.chunk_size,
                                      labels={"prog": "ismc run", "scenario": exp.data["start"]["scenario"],
                                              "reference": describe(exp.config.reference)})


def _run_campaign(exp: Experiment, *, echo, overwrite: bool = False, progress: bool = True, **_) -> int:
    from ismc.experiments import campaign as C

    plan = C.prepare(_campaign_spec(exp), exp.out, overwrite=overwrite)
    echo(f"ismc run: {plan.line()}")
    stop = C.StopRequest()
    with C.stop_signals(stop):
        outcome = C.execute(plan, progress=progress, stop=stop, echo=lambda m: echo(f"ismc run: {m}"))
    if outcome.stopped_by:
        echo(f"ismc run: stopped by {outcome.stopped_by}: {outcome.stored} of {outcome.runs} runs stored in "
             f"{exp.out}; run the same command again to resume")
        return outcome.exit_code
    path = _write_experiment(exp)
    echo(f"wrote {exp.out}: {outcome.runs} runs in {outcome.parts} parts ({outcome.computed} computed now), "
         f"{path.name}; report: ismc report {exp.out}")
    return 0


def _run_reproduce(exp: Experiment, *, echo, progress: bool = True, command: str | None = None, **_) -> int:
    import sys

    from ismc.experiments.reproduce import reproduce

    opt = exp.reproduce
    say = (lambda line: print(line, file=sys.stderr, flush=True)) if progress else None
    reproduce(exp.out, scenario=opt.scenario, t_end=opt.t_end, transient_s=opt.transient_s, echo=echo,
              progress=say, command=command)
    path = _write_experiment(exp)
    echo(f"wrote {path}")
    return 0


def _run_compare(exp: Experiment, *, echo, progress: bool = True, command: str | None = None, **_) -> int:
    import sys

    from ismc.experiments import compare as C

    say = (lambda line: print(f"ismc run: {line}", file=sys.stderr, flush=True)) if progress else None
    result = C.run_comparison(exp.compare, progress=say, command=command)
    echo(C.format_table(result))
    paths = C.write_outputs(result, exp.out)
    path = _write_experiment(exp)
    echo(f"wrote {paths['json']}, {paths['html']} and {path}")
    return 0


def _run_tune(exp: Experiment, *, echo, progress: bool = True, **_) -> int:
    import sys

    from ismc.experiments import tune as T

    say = (lambda line: print(f"ismc run: {line}", file=sys.stderr, flush=True)) if progress else None
    result = T.tune(exp.tune, exp.out, echo=say)
    path = _write_experiment(exp)
    best = result["best"]
    if best is None:
        echo(f"{result['trials']} trials, none feasible; wrote {Path(exp.out) / T.TRIALS_FILE} and {path}")
        return 1
    echo(f"best of {result['trials']} trials: " + ", ".join(f"{k} = {v:.4g}" for k, v in best.items())
         + f": error p{exp.tune.quantile:g} {100 * result['score_m']:.2f} cm, median TV {result['tv']:.3g} N m")
    echo(f"wrote {Path(exp.out) / T.TRIALS_FILE} and {path}")
    return 0


def _run_emulate(exp: Experiment, *, echo, **_) -> int:
    """The emulator until SIGINT or SIGTERM (as `ismc koala-emulator`); then experiment.toml
    and commands.csv (every command received and the reply written) in `out`."""
    import csv
    import os
    import signal

    from ismc.hardware.emulator import Fault, KoalaEmulator
    from ismc.interrupts import Terminated, raise_on_signal

    opt = exp.emulator
    emu = KoalaEmulator(opt.link, baud=opt.baud, robot=opt.robot, faults=[Fault.parse(f) for f in opt.faults],
                        world=exp.world, battery=opt.battery)

    old = signal.signal(signal.SIGTERM, raise_on_signal)
    try:
        try:
            emu.start()
        except OSError as exc:
            raise ParameterError(f"emulator.link: cannot create the emulator at {opt.link!r}: "
                                 f"{' '.join(str(exc).split())}") from None
        echo(f"koala emulator: {opt.link} -> {os.readlink(opt.link)}, a {emu.dialect.title}, {emu.baud} baud "
             f"modelled, {len(exp.world.walls)} walls, {len(exp.world.obstacles)} obstacles; Ctrl-C to stop")
        code = 0
        try:
            emu.serve_forever()
        except (KeyboardInterrupt, Terminated):
            pass
        except RuntimeError as exc:
            echo(f"koala emulator: {exc}")
            code = 1
    finally:
        emu.stop()
        signal.signal(signal.SIGTERM, old)
    Path(exp.out).mkdir(parents=True, exist_ok=True)
    with open(Path(exp.out) / "commands.csv", "w", newline="", encoding="ascii") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "command", "reply"])
        t0 = emu.log[0][0] if emu.log else 0.0
        for t, c, r in emu.log:
            w.writerow([f"{t - t0:.6f}", c.decode("ascii", "backslashreplace"),
                        r.decode("ascii", "backslashreplace").rstrip("\r\n")])
    path = _write_experiment(exp)
    echo(f"koala emulator: stopped after {emu.commands} commands; wrote {Path(exp.out) / 'commands.csv'} and {path}")
    return code


#: kind -> the tables it reads, and its runner.
_KINDS = {"simulate": ("start", "config"), "campaign": ("start", "config", "campaign"),
          "reproduce": ("reproduce",), "compare": ("compare",), "tune": ("tune",),
          "emulate": ("emulator", "world")}
RUNNERS = {"simulate": _run_simulate, "campaign": _run_campaign, "reproduce": _run_reproduce,
           "compare": _run_compare, "tune": _run_tune, "emulate": _run_emulate}


def check_experiment(exp: Experiment, *, overwrite: bool = False) -> str:
    """Every refusal `run_experiment(exp, overwrite=overwrite)` makes before its work, with
    nothing computed, compiled or written (``ismc run FILE --check``; the file itself was checked
    by `load_experiment`): the output directory, a simulation's record and packing, a campaign's
    plan (its directory, what is stored there, memory and disk). Returns what the run would do,
    in words."""
    from ismc.references.options import describe
    from ismc.resources import check_output_dir

    check_output_dir("out", exp.out, campaign=exp.kind == "campaign")
    if exp.kind == "simulate":
        from ismc.simulation.simulate import check_run
        cfg = exp.config
        check_run(cfg)
        return (f"run {cfg.controller.name} on {describe(cfg.reference)}, {cfg.end_time:g} s, Ts = {cfg.ts:g} s "
                f"({cfg.n_samples} samples), into {exp.out}")
    if exp.kind == "campaign":
        from ismc.experiments import campaign as C
        return f"run the campaign into {exp.out}: {C.prepare(_campaign_spec(exp), exp.out, overwrite=overwrite).line()}"
    if exp.kind == "reproduce":
        return f"reproduce the paper on scenario {exp.reproduce.scenario}, into {exp.out}"
    if exp.kind == "compare":
        laws = exp.compare.laws
        return f"compare {len(laws)} laws ({', '.join(laws)}) on {exp.compare.runs} runs each, into {exp.out}"
    if exp.kind == "tune":
        t = exp.tune
        return f"search {', '.join(t.gains)} of {t.law} over {t.trials} trials of {t.runs} runs, into {exp.out}"
    opt = exp.emulator
    return (f"serve a {opt.robot} emulator at {opt.link} ({len(exp.world.walls)} walls, "
            f"{len(exp.world.obstacles)} obstacles, faults {', '.join(opt.faults) or 'none'}) until a signal")


def run_experiment(exp: Experiment, *, echo: Callable[[str], object] = print, overwrite: bool = False,
                   progress: bool = True, command: str | None = None) -> int:
    """Run a resolved experiment; returns the exit code (0 done, 1 a run failed, 130 / 143
    stopped by a signal). Checks the output directory before any work."""
    from ismc.resources import check_output_dir

    check_output_dir("out", exp.out, campaign=exp.kind == "campaign")
    return RUNNERS[exp.kind](exp, echo=echo, overwrite=overwrite, progress=progress, command=command)
