"""Packing configs into what the compiled loop reads: one path for one run or many.

A run is split into

- its **kernel key** (`KernelKey`): the compile-time choices (law module, command mode, speed
  interface mode, traction). Runs with the same key share one compiled kernel; the other
  layers and the reference kind are run-time switches (the plant record's `on_*` fields, the
  reference vector's kind slot);
- its **records**: numpy structured scalars generated from the dataclass fields, read by name
  in the kernel (``pp.robot_mass``, ``cp.kp``): the plant record, the controller record
  (`ismc.control.laws.base.COMMON_FIELDS` then the law's own fields), the reference vector, the
  initial state and the kernel seed;
- its **run scalars**: n_samples, RK4 substeps and speed-loop ticks per sample, the metric
  window's start, the divergence and runaway bounds. They are per-run arrays, so runs that
  differ in Ts, lag or latency still share one compiled call.

`pack(configs)` is the only packer: `simulate` packs a batch of one; `group` splits a mixed
list of configs by kernel key.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ismc.control import registry
from ismc.control.laws.base import COMMON_FIELDS
from ismc.errors import ParameterError
from ismc.models.layers import MAX_DISTURBANCE_COMPONENTS
from ismc.models.plant import PARTS

__all__ = ["KernelKey", "Packed", "kernel_key", "batch_key", "pack", "group", "plant_dtype", "controller_dtype",
           "plant_record", "controller_record", "kernel_seed", "SWITCHES", "switches", "N_REF",
           "reference_vector"]


class KernelKey(NamedTuple):
    """The compile-time choices of a run (see `ismc.simulation.kernel.specialize`): what changes
    the loop's types or its law, and whether any run-time layer is on at all. The layers are
    switched at run time by the plant record's `on_*` fields (`SWITCHES`), except in the nominal
    plant's kernel (every switch off), where they are constants: measured, their branches cost
    the nominal plant 35 % of a run, a plant with layers on 6 % (docs/benchmarks.md, "Kernels
    and switches"), while a kernel per combination cost a compile each."""

    law: str            # module path of the law (its functions are bound into the kernel)
    command: int        # 0 torque, 1 speed set-points from u, 2 a velocity-level law's set-points
    speed: bool         # an on-board speed loop (its mode, PI, lag or the firmware's PID, is run-time)
    traction: bool = False  # wheels that slip (their spin a state: a longer state tuple)
    nominal: bool = False   # no run-time layer on: the switches are constants, their code folded


#: The run-time layer switches in the plant record: field -> what sets it from the Plant (1.0 on, 0.0 off;
#: `on_disturbance` holds the disturbance's kind code, `on_speed` the speed interface's mode). The reference's kind is the reference
#: vector's last slot (`reference_vector`).
SWITCHES = {
    "on_lag": lambda p: p.actuator.has_lag,
    "on_envelope": lambda p: p.actuator.has_envelope,
    "on_friction": lambda p: p.friction.enabled,
    "on_disturbance": lambda p: p.disturbance.code,
    "on_encoders": lambda p: p.sensors.encoders,
    "on_noise": lambda p: p.sensors.noisy,
    "on_delay": lambda p: p.link.delay_samples > 0,
    "on_latency": lambda p: p.link.command_latency > 0.0,
    "on_speed": lambda p: p.speed_interface.mode,
}


def switches(plant) -> dict[str, float]:
    """The plant record's run-time switches for `plant` (see `SWITCHES`)."""
    return {name: float(of(plant)) for name, of in SWITCHES.items()}


#: Width of a packed analytic reference vector: the reference's parameters, then its kind code.
#: A tabulated reference appends its table after these slots (`ismc.references.spline`).
N_REF = 7


def reference_vector(reference) -> np.ndarray:
    """(N_REF + table,) = the reference's first 6 `vector()` entries, its kind code (the kernel
    evaluates the kind at run time: `evaluate_reference(int(rp[6]), rp, t)`), then the rest of
    `vector()` (a tabulated reference's table; nothing for the analytic ones, width N_REF)."""
    v = np.asarray(reference.vector(), dtype=float)
    out = np.empty(len(v) + 1)
    out[:N_REF - 1] = v[:N_REF - 1]
    out[N_REF - 1] = float(reference.kind)
    out[N_REF:] = v[N_REF - 1:]
    return out


class Packed(NamedTuple):
    """B runs of one kernel key: PP (B,) plant records, CP (B,) controller records, RP (B, W)
    reference vectors (`reference_vector`; W = N_REF, or the widest tabulated reference's
    width, narrower rows padded with zeros that no evaluation reads), X0 (B, 5) initial (x, y, theta, v, omega), seeds (B,) int64 kernel
    seeds, and per-run n_samples, substeps, ticks (int64), window_start [s], max_error [m],
    max_speed [m/s] (float64), each (B,)."""

    key: KernelKey
    PP: np.ndarray
    CP: np.ndarray
    RP: np.ndarray
    X0: np.ndarray
    seeds: np.ndarray
    n_samples: np.ndarray
    substeps: np.ndarray
    ticks: np.ndarray
    window_start: np.ndarray
    max_error: np.ndarray
    max_speed: np.ndarray


def kernel_seed(seed: int) -> int:
    """The 32-bit seed of the kernel's random stream for a run with seed `seed`."""
    return int(np.random.SeedSequence(seed).generate_state(1, dtype=np.uint32)[0])


def kernel_key(config) -> KernelKey:
    """The compile-time choices of `config` (a `SimulationConfig`): the runs with equal keys
    share one compiled kernel. A reference kind the kernel does not evaluate raises ParameterError."""
    from ismc.references.trajectories import KINDS

    kind = getattr(config.reference, "kind", None)
    if kind not in KINDS or not isinstance(config.reference, KINDS[kind]):
        raise ParameterError(f"reference {type(config.reference).__name__} has kind {kind!r}, which the kernel does "
                             f"not evaluate; use one of {', '.join(c.__name__ for c in KINDS.values())}, or track "
                             f"it as a table: Reference.from_function(ref, t_end) samples its evaluate")
    p = config.plant
    return KernelKey(
        law=registry.module_of(config.controller.law).__name__,
        command=config.controller.command_mode,
        speed=p.speed_interface.enabled,
        traction=p.has_traction,
        # a controller whose traction control acts runs in the switched kernel: the nominal
        # kernel folds the traction control away, so a switched-off feature costs it nothing
        nominal=not any(switches(p).values()) and not config.controller.traction_control_active,
    )


def batch_key(config) -> KernelKey:
    """The kernel a batch runs `config` in: its kernel key with the run-time switches kept
    (`nominal` False), so a batch of nominal and layered plants shares one kernel. The nominal
    plant's folded kernel is for single runs (`simulate`), where its speed shows; both give the
    same bits (tests/test_architecture.py)."""
    return kernel_key(config)._replace(nominal=False)


# --------------------------------------------------------------------------- records

def _numeric_fields(obj, prefix: str = "") -> dict[str, float]:
    """The numeric fields of a dataclass as {prefix + name: float}; nested dataclasses are
    flattened (without prefix); str fields are encoded by the class's CODES table when it has
    one for them, else skipped (they are compile-time choices, see `kernel_key`); a field named
    in the class's SIMULATED table is packed as the property it names (the value the simulator
    integrates, e.g. the actuator lag raised to its floor)."""
    out: dict[str, float] = {}
    codes = getattr(type(obj), "CODES", {})
    simulated = getattr(type(obj), "SIMULATED", {})
    for f in dataclasses.fields(obj):
        v = getattr(obj, simulated.get(f.name, f.name))
        if dataclasses.is_dataclass(v):
            out.update(_numeric_fields(v, prefix))
        elif isinstance(v, str):
            if f.name in codes:
                out[prefix + f.name] = float(codes[f.name][v])
        elif isinstance(v, (bool, int, float, np.integer, np.floating)):
            out[prefix + f.name] = float(v)
    return out


_K = MAX_DISTURBANCE_COMPONENTS
_PLANT_EXTRA = [(name, "f8") for name in SWITCHES] + [("odo_rr", "f8"), ("odo_rl", "f8"), ("odo_axle", "f8"), ("dist_freqs", "f8", (_K,)),
                ("dist_phase_r", "f8", (_K,)), ("dist_phase_l", "f8", (_K,))]


def _plant_scalars(plant, nominal) -> dict[str, float]:
    d: dict[str, float] = {}
    for name, _ in PARTS:
        d.update(_numeric_fields(getattr(plant, name), name + "_"))
    d.update(switches(plant))
    odo = plant.robot if plant.sensors.odometry == "true" else nominal
    d["odo_rr"] = odo.wheel_radius_right
    d["odo_rl"] = odo.wheel_radius_left
    d["odo_axle"] = odo.axle_length
    return d


_PLANT_DTYPE = None


def plant_dtype() -> np.dtype:
    """The plant record's structured dtype, generated from the layers' dataclass fields."""
    global _PLANT_DTYPE
    if _PLANT_DTYPE is None:
        from ismc.models.plant import Plant
        from ismc.models.robot import RobotParams

        extra = {n for n, *_ in _PLANT_EXTRA}
        names = [n for n in _plant_scalars(Plant(), RobotParams()) if n not in extra]
        _PLANT_DTYPE = np.dtype([(n, "f8") for n in names] + _PLANT_EXTRA)
    return _PLANT_DTYPE


def plant_record(plant, nominal, rng: np.random.Generator | None = None) -> np.ndarray:
    """The plant record (a 0-d structured array of `plant_dtype`). `nominal` is the controller's
    RobotParams, used by odometry when sensors.odometry == "nominal"; rng draws a random
    disturbance."""
    rec = np.zeros((), dtype=plant_dtype())
    for k, v in _plant_scalars(plant, nominal).items():
        rec[k] = v
    freqs, ph_r, ph_l = plant.disturbance.draw(rng)
    k = plant.disturbance.components
    rec["dist_freqs"][:k] = freqs
    rec["dist_phase_r"][:k] = ph_r
    rec["dist_phase_l"][:k] = ph_l
    return rec


def _controller_scalars(ctrl, ts: float) -> dict[str, float]:
    n = ctrl.nominal
    common = dict(zip(COMMON_FIELDS, (ts, ctrl.lookahead, n.mass, n.inertia, n.wheel_radius_right,
                                      n.wheel_radius_left, n.axle_length, ctrl.wheel_torque_limit,
                                      ctrl.speed_limit, ctrl.speed_lead, ctrl.speed_anchor)))
    common.update(ctrl.traction_control.record_fields(ts, 0.5 * (n.wheel_radius_right + n.wheel_radius_left),
                                                      active=ctrl.traction_control_active))
    law = _numeric_fields(ctrl.law)
    clash = set(law) & set(common)
    if clash:
        raise ParameterError(f"law {type(ctrl.law).__name__} has fields {sorted(clash)} that clash "
                             f"with the controller's own; rename them")
    return {**common, **law}


def controller_dtype(ctrl) -> np.dtype:
    """The controller record's dtype for the law of `ctrl`: COMMON_FIELDS, then the law's fields."""
    return np.dtype([(k, "f8") for k in _controller_scalars(ctrl, 1.0)])


def controller_record(ctrl, ts: float) -> np.ndarray:
    """The controller record the kernel reads: a 0-d numpy structured array of float64 fields
    (the law's gains, the nominal model, the limits, named as the kernel reads them, e.g.
    ``cp.kp``) of controller `ctrl` at control period `ts` [s]."""
    vals = _controller_scalars(ctrl, ts)
    rec = np.zeros((), dtype=np.dtype([(k, "f8") for k in vals]))
    for k, v in vals.items():
        rec[k] = v
    return rec


# --------------------------------------------------------------------------- the packer

def pack(configs: Sequence) -> Packed:
    """Pack B configs that share a kernel key into one `Packed`.

    Sub-objects shared by several configs (a plant, a controller, a reference) are packed once.
    Raises ParameterError naming the first config that differs (`group` splits mixed configs)."""
    from ismc.simulation.config import SimulationConfig

    if isinstance(configs, SimulationConfig) or not isinstance(configs, Sequence):
        raise ParameterError(f"configs must be a sequence of SimulationConfig, got {type(configs).__name__}")
    b = len(configs)
    if b == 0:
        raise ParameterError("configs must hold at least one SimulationConfig, got an empty sequence")
    first = configs[0]
    if not isinstance(first, SimulationConfig):
        raise ParameterError(f"configs[0] must be a SimulationConfig, got {type(first).__name__}")
    key = kernel_key(first)
    PP = np.zeros(b, dtype=plant_dtype())
    CP = np.zeros(b, dtype=controller_dtype(first.controller))
    rows = []  # the reference vectors, RP built after the loop at the widest one's width
    X0 = np.empty((b, 5))
    seeds = np.empty(b, dtype=np.int64)
    ints = np.empty((3, b), dtype=np.int64)
    floats = np.empty((3, b))
    plant_cache: dict = {}
    ctrl_cache: dict = {}
    ref_cache: dict = {}
    keep = []  # holds the keyed objects, so their ids stay unique during the loop
    for i, c in enumerate(configs):
        if not isinstance(c, SimulationConfig):
            raise ParameterError(f"configs[{i}] must be a SimulationConfig, got {type(c).__name__}")
        if i and batch_key(c) != key._replace(nominal=False):
            raise ParameterError(
                f"configs[{i}] needs another compiled kernel than configs[0] ({kernel_key(c)} vs "
                f"{key}); use simulate_batch, which groups configs by kernel")
        if c.plant.disturbance.kind == "random":  # drawn from the run's own generator
            rng = np.random.default_rng(np.random.SeedSequence(c.seed).spawn(1)[0])
            PP[i] = plant_record(c.plant, c.controller.nominal, rng)
        else:
            pk = (id(c.plant), id(c.controller.nominal))
            if pk not in plant_cache:
                keep.append((c.plant, c.controller.nominal))
                plant_cache[pk] = plant_record(c.plant, c.controller.nominal, None)
            PP[i] = plant_cache[pk]
        ck = (id(c.controller), c.ts)
        if ck not in ctrl_cache:
            keep.append(c.controller)
            ctrl_cache[ck] = controller_record(c.controller, c.ts)
        CP[i] = ctrl_cache[ck]
        rk = id(c.reference)
        if rk not in ref_cache:
            keep.append(c.reference)
            ref_cache[rk] = reference_vector(c.reference)
        rows.append(ref_cache[rk])
        X0[i, 0:3] = c.initial_pose
        X0[i, 3:5] = c.initial_velocity
        seeds[i] = kernel_seed(c.seed)
        substeps, ticks = c.timing
        ints[:, i] = (c.n_samples, substeps, ticks)
        floats[:, i] = (c.transient_s, c.max_error, c.max_speed)
    RP = np.zeros((b, max(len(r) for r in rows)))
    for i, r in enumerate(rows):
        RP[i, :len(r)] = r
    return Packed(key, PP, CP, RP, X0, seeds, ints[0], ints[1], ints[2], floats[0], floats[1], floats[2])


def group(configs: Sequence) -> dict[KernelKey, list[int]]:
    """Indices of `configs` grouped by the kernel a batch runs them in (`batch_key`), in
    first-seen order."""
    groups: dict[KernelKey, list[int]] = {}
    cache: dict = {}
    keep = []
    for i, c in enumerate(configs):
        ck = (id(c.plant), id(c.controller), id(c.reference))
        if ck not in cache:
            keep.append(c)
            cache[ck] = batch_key(c)
        groups.setdefault(cache[ck], []).append(i)
    return groups
