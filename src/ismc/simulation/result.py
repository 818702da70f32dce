"""The immutable results: one simulation (`SimulationResult`) and a batch (`BatchResult`).

Arrays are read by block name from `ismc.simulation.layout.RECORD`."""
from __future__ import annotations

import types
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ismc.errors import ParameterError
from ismc.simulation import layout as L
from ismc.simulation.config import SimulationConfig
from ismc.simulation.metrics import METRIC_NAMES


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One run: its record (one row per sample, read-only), the config and seed that made it,
    its status and the kernel's metrics. Arrays have time on the first axis, components last.

    Rows k = 0..N hold t_k = k Ts, the plant state at t_k, the command computed at t_k (held on
    [t_k, t_k+1); the last row's is computed but never applied), y, y_d, e = y - y_d (true
    output), s, what the controller measured, and the saturation flag.

    Made by `ismc.simulation.simulate.simulate` (or `simulate_batch` for the runs it records)
    and `ismc.io.store.load_result`; not meant to be built by hand.

    Examples
    --------
    >>> from ismc.experiments.scenarios import paper_experiment
    >>> from ismc.simulation.simulate import simulate
    >>> r = simulate(paper_experiment("pid", "ideal", t_end=1.0))
    >>> r.t[:3], r.state.shape, r.error.shape      # Ts = 0.05 s; 9 state columns; e = y - y_d [m]
    (array([0.  , 0.05, 0.1 ]), (21, 13), (21, 2))
    >>> bool(abs(r.output - r.reference - r.error).max() == 0.0)
    True
    >>> sorted(r.to_arrays())[:4]
    ['command', 'error', 'gain', 'measurement']
    """

    record: np.ndarray     # (N + 1, N_REC), the columns of layout.RECORD, read-only
    config: SimulationConfig   # the complete config (and seed) that made the run
    status: str            # "ok" | "diverged" | "non-finite" | "runaway" (layout.STATUS_NAMES)
    samples_done: int      # control periods completed before the end or the stop
    kernel_metrics: dict = field(default_factory=dict)   # the in-kernel metrics, ismc.simulation.metrics

    def __post_init__(self):
        self.record.flags.writeable = False

    @property
    def seed(self) -> int:
        """The config seed of the run (sensor noise, random disturbance)."""
        return self.config.seed

    @property
    def ts(self) -> float:
        """The control period Ts [s]."""
        return self.config.ts

    @property
    def plant(self):
        """The true plant the run integrated (`ismc.models.plant.Plant`)."""
        return self.config.plant

    @property
    def controller_name(self) -> str:
        """The registry name of the run's law ("pid", "ismc", "ismc-sign", ...)."""
        return self.config.controller.name

    def block(self, name: str) -> np.ndarray:
        """(T, width) columns of the record block `name` (see layout.RECORD)."""
        return self.record[:, L.RECORD.slice(name)]

    @property
    def t(self) -> np.ndarray:
        """(T,) [s]"""
        return self.record[:, L.R_T]

    @property
    def state(self) -> np.ndarray:
        """(T, 13): the true plant state, `ismc.simulation.layout.STATE_NAMES`: x, y, theta, v, omega,
        phi_r, phi_l, tau_r, tau_l, then the traction layer's phidot_r, phidot_l, tread_r, tread_l
        (0 without that layer)."""
        return self.block("state")

    @property
    def pose(self) -> np.ndarray:
        """(T, 3): x [m], y [m], theta [rad] of the axle midpoint P (true)."""
        return self.state[:, 0:3]

    @property
    def velocity(self) -> np.ndarray:
        """(T, 2): v [m/s], omega [rad/s]."""
        return self.state[:, 3:5]

    @property
    def torque(self) -> np.ndarray:
        """(T, 2): torques applied at the wheels at t_k (right, left) [N m]."""
        return self.state[:, L.X_TAU_R:L.X_TAU_L + 1]

    @property
    def command(self) -> np.ndarray:
        """(T, 2): torque commands [N m], or quantized rim-speed commands [m/s]."""
        return self.block("cmd")

    @property
    def output(self) -> np.ndarray:
        """(T, 2): the true output y = h(q) of eq. (14), the point L ahead of P [m]."""
        return self.block("y")

    @property
    def reference(self) -> np.ndarray:
        """(T, 2): the reference y_d(t_k) [m]."""
        return self.block("yd")

    @property
    def error(self) -> np.ndarray:
        """(T, 2): the output error e = y - y_d [m] (true output, not the measured one)."""
        return self.block("e")

    @property
    def sliding(self) -> np.ndarray:
        """(T, 2) sliding variable s [m/s]; NaN for the PID."""
        return self.block("s")

    @property
    def measurement(self) -> np.ndarray:
        """(T, 5): what the controller measured at t_k: x, y, theta, v, omega (after encoders,
        odometry, noise and delay)."""
        return self.block("meas")

    @property
    def seen(self) -> np.ndarray:
        """(T, 5): the measurement the law used: `measurement`, its pose moved by the traction
        control's correction of past slips (docs/traction.md); equal to it while nothing slipped."""
        return self.block("seen")

    @property
    def slip(self) -> np.ndarray:
        """(T, 2) bool: the traction control flagged the wheel (right, left) slipping at t_k."""
        return self.block("slip") > 0.5

    @property
    def traction_limit(self) -> np.ndarray:
        """(T,) the traction control's learned torque limit [N m] at t_k."""
        return self.record[:, L.R_TLIMIT]

    @property
    def saturated(self) -> np.ndarray:
        """(T,) bool: the command computed at t_k was scaled to its limit."""
        return self.record[:, L.R_SAT] > 0.5

    @property
    def gain(self) -> np.ndarray:
        """(T,) switching gain in use [m/s^2] (NaN for laws without one)."""
        return self.record[:, L.R_GAIN]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The named arrays {t, state, command, output, reference, error, sliding, measurement,
        saturated, gain}, time on the first axis (what `ismc.io.store` stores beside the record)."""
        return {"t": self.t, "state": self.state, "command": self.command, "output": self.output,
                "reference": self.reference, "error": self.error, "sliding": self.sliding,
                "measurement": self.measurement, "saturated": self.saturated, "gain": self.gain}


def metrics_dict(values) -> dict:
    """{metric name: float} of a (N_METRICS,) row in the order of `METRIC_NAMES`."""
    return {name: float(v) for name, v in zip(METRIC_NAMES, values)}


@dataclass(frozen=True, eq=False)
class BatchResult:
    """The outcome of B runs. Arrays are read-only, runs on the first axis.

    metrics (B, N_METRICS) in the order of `metric_names` (see `ismc.simulation.metrics`);
    status (B,) "ok" | "diverged" | "non-finite" | "runaway" | "safe-stop"; samples_done (B,) completed
    control periods; recorded: {run index: SimulationResult} for the runs whose records were kept."""

    configs: tuple[SimulationConfig, ...]   # (B,) the runs' complete configs
    metrics: np.ndarray
    status: np.ndarray
    samples_done: np.ndarray
    recorded: Mapping[int, SimulationResult]
    metric_names: tuple[str, ...] = METRIC_NAMES

    def __post_init__(self):
        for a in (self.metrics, self.status, self.samples_done):
            a.flags.writeable = False
        object.__setattr__(self, "recorded", types.MappingProxyType(dict(self.recorded)))

    def __len__(self) -> int:
        return len(self.configs)

    @property
    def seeds(self) -> np.ndarray:
        """(B,) each run's config seed."""
        return np.array([c.seed for c in self.configs], dtype=np.int64)

    @property
    def ok(self) -> np.ndarray:
        """(B,) bool: the run finished."""
        return self.status == "ok"

    @property
    def n_failed(self) -> int:
        """Runs stopped early (diverged, non-finite, runaway or safe-stop)."""
        return int(np.count_nonzero(~self.ok))

    def metric(self, name: str) -> np.ndarray:
        """(B,) one metric over the runs."""
        if name not in self.metric_names:
            raise ParameterError(f"metric must be one of {', '.join(self.metric_names)}; got {name!r}")
        return self.metrics[:, self.metric_names.index(name)]

    def run_metrics(self, i: int) -> dict:
        """Run i's metrics as a dict, as `SimulationResult.kernel_metrics`."""
        return metrics_dict(self.metrics[i])

    def records(self, i: int) -> SimulationResult:
        """The full result of recorded run i, equal to `simulate(configs[i])`."""
        try:
            return self.recorded[i]
        except KeyError:
            kept = ", ".join(map(str, sorted(self.recorded))) or "none"
            raise ParameterError(f"run {i} was not recorded (recorded: {kept}); pass record=[{i}] "
                                 f"to simulate_batch") from None

    def to_columns(self) -> dict[str, np.ndarray]:
        """Flat columns, one row per run: run, seed, every metric, status, samples_done."""
        cols = {"run": np.arange(len(self), dtype=np.int64), "seed": self.seeds}
        cols.update({n: self.metrics[:, j] for j, n in enumerate(self.metric_names)})
        cols["status"] = self.status
        cols["samples_done"] = self.samples_done
        return cols
