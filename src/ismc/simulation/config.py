"""A complete, serializable description of one simulation."""
from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Annotated

import numpy as np

from ismc.control.controller import Controller
from ismc.errors import ParameterError
from ismc.models.plant import Plant
from ismc.references.trajectories import TABLE, FigureEight, Reference, reference_class
from ismc.schema import Count, Pair, Positive, PositiveOrInf, Tagged, Triple, build, params, to_data
from ismc.simulation.timing import plant_max_step, substep_plan, whole_multiple

ReferenceField = Annotated[Reference, Tagged(reference_class, lambda r: r.name, "reference (eight, circle, line, table)")]


@params
class SimulationConfig:
    """Everything that determines a run: plant, controller, reference, timing, start, seed.

    ts: control period Ts [s]; t_end [s] (None: the reference's natural length) must be a whole
    number of samples; max_step: largest RK4 substep [s]; initial_pose (x, y, theta) [m, m, rad]
    and initial_velocity (v, omega); seed: the run's random stream (sensor noise, random
    disturbance); transient_s: start of the after-transient metric window [s]; max_error: an
    output error beyond this [m] stops the run as diverged; max_speed: a linear speed or a
    rim speed from the yaw rate beyond this [m/s] stops it as a runaway (default 10 m/s, 25
    times the Koala's top speed: no real robot of this kind gets there). The number of samples
    and of RK4 substeps is bounded (`ismc.simulation.timing`), so a config that would run for
    hours is refused here, with the reason."""

    plant: Plant = field(default_factory=Plant)
    controller: Controller = field(default_factory=Controller)
    reference: ReferenceField = field(default_factory=FigureEight)
    ts: Positive = 0.05
    t_end: Positive | None = None
    max_step: Positive = 0.01
    initial_pose: Triple = (0.0, 0.0, 0.0)
    initial_velocity: Pair = (0.0, 0.0)
    seed: Count(0, 2**63 - 1) = 0
    transient_s: PositiveOrInf = 40.0
    max_error: Positive = 100.0
    max_speed: Positive = 10.0

    def __post_init__(self):
        self.n_samples  # t_end: a whole number of Ts, and not more samples than allowed
        if getattr(self.reference, "kind", None) == TABLE and self.end_time > self.reference.duration * (1 + 1e-12):
            detail = (f"= {self.end_time:g} s is beyond the reference's last sample at {self.reference.duration:g} s "
                      f"(after it the table holds its end point at rest): give t_end <= {self.reference.duration:g}")
            raise ParameterError(f"t_end {detail}", path=("t_end",), detail=detail)
        if not self.plant.link.command_latency < self.ts:
            raise ParameterError(f"command_latency must be in [0, Ts) = [0, {self.ts:g}) s, got "
                                 f"{self.plant.link.command_latency:g}; use delay_samples for whole samples",
                                 path=("plant", "link", "command_latency"),
                                 detail=f"must be in [0, Ts) = [0, {self.ts:g}) s, got "
                                        f"{self.plant.link.command_latency:g}; use delay_samples for whole samples")
        speed_plant = self.plant.speed_interface.enabled
        if speed_plant != (self.controller.command == "speed"):
            detail = (f"= {self.controller.command!r} does not match the plant's speed_interface.enabled = "
                      f"{speed_plant}: use command='speed' with a speed interface")
            raise ParameterError(f"controller.command {detail}", path=("controller", "command"), detail=detail)
        self.timing  # Ts fits the on-board loop; the substeps per sample are bounded

    @property
    def end_time(self) -> float:
        return self.reference.duration if self.t_end is None else self.t_end

    @property
    def n_samples(self) -> int:
        return whole_multiple("t_end", self.end_time, self.ts, "ts", limit=MAX_SAMPLES)

    @property
    def timing(self) -> tuple[int, int]:
        """(RK4 substeps per sample, on-board loop ticks per sample)."""
        si = self.plant.speed_interface
        inner = si.loop_period if si.ticks_on_board else None
        h = plant_max_step(self.plant, self.max_step)
        why = ("max_step" if h == self.max_step else
               f"the plant's fastest time constant (h <= lag / 2: actuator.lag = {self.plant.actuator.lag:g} s"
               f"{', speed_interface.lag_time = %g s' % si.lag_time if si.enabled and si.loop == 'lag' else ''})")
        try:
            return substep_plan(self.ts, h, inner, why=why)
        except ParameterError as exc:  # point at the field that set the bound
            where = ("max_step",) if h == self.max_step else (
                ("plant", "actuator", "lag") if h == 0.5 * self.plant.actuator.simulated_lag
                else ("plant", "speed_interface", "lag_time"))
            raise ParameterError(str(exc), path=where if exc.path == ("max_step",) else exc.path,
                                 detail=exc.detail) from None

    def initial_state(self) -> np.ndarray:
        return np.array(tuple(self.initial_pose) + tuple(self.initial_velocity), dtype=float)

    def replace(self, **changes) -> "SimulationConfig":
        return dataclasses.replace(self, **changes)

    # ---------------------------------------------------------------- serialization
    def to_dict(self) -> dict:
        """Plain data (JSON-able: infinities as "inf"): every field, the law and the reference
        with their registry ``name``; `from_dict` inverts it exactly."""
        return to_data(self)

    @classmethod
    def from_dict(cls, d: dict, *, path: tuple[str, ...] = ()) -> "SimulationConfig":
        """The config of `to_dict`'s plain data, through the same validated constructors. Every
        field must be there (a stored config is complete: a missing key is an error, not a
        default), unknown keys and unknown law or reference names are errors: one
        ParameterError line naming the key's path (``path`` prefixes it, e.g. ("config",))."""
        return build(cls, d, path=tuple(path))


#: At most this many samples per run (1e8 samples is 5.8 days of Ts = 5 ms; its record alone
#: would take 27 GB): beyond it a config is refused rather than left to run for hours.
MAX_SAMPLES = 10**8


def start_on_reference(reference: Reference, lookahead: float) -> tuple[tuple, tuple]:
    """(pose, velocity) at t = 0 with y(0) = y_d(0) and y'(0) = y_d'(0): heading along the
    tangent, P = y_d - L (cos, sin), (v, omega) = D(q)^-1 y_d'(0) = (|y_d'(0)|, 0)."""
    q, _ = reference.desired_pose(0.0, lookahead)
    _, yd1, _ = reference.evaluate(0.0)
    th = float(q[2])
    v = float(np.cos(th) * yd1[0] + np.sin(th) * yd1[1])
    w = float((np.cos(th) * yd1[1] - np.sin(th) * yd1[0]) / lookahead)
    return (float(q[0]), float(q[1]), th), (v, w)
