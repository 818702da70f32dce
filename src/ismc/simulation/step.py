"""The controller one sample at a time, for an external loop (a real robot, another simulator).

    stepper = StepController(controller, reference, ts=0.05)
    state = stepper.init(t0, measurement)            # measurement: (x, y, theta, v, omega)
    command, state, info = stepper.update(t, measurement, state)

`update` calls the very compiled functions the simulation kernel calls (the law's own init,
update and commit, through the same command stage), so the same measurements give the same
commands, bit for bit, for every registered law. The state is an immutable NamedTuple
(optax-style): the law's own state (`State` of its module) and the integrated speed command.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ismc.control import registry
from ismc.control.controller import Controller
from ismc.control.traction_control import N_TRACTION, TRACTION_LIMIT
from ismc.errors import ParameterError, check_positive, fmt_value
from ismc.references.trajectories import Reference
from ismc.simulation import layout as L
from ismc.simulation.kernel import kernel
from ismc.simulation.packing import KernelKey, controller_record, kernel_key, reference_vector


class ControllerState(NamedTuple):
    """law: the law's state (a NamedTuple of its module, e.g. ``State(sigma1, sigma2, mu1, mu2)``
    for the ISMC); speed_command: the integrated (v [m/s], omega [rad/s]) set-points (speed
    robots; for a velocity-level law, the set-point last sent); traction: the traction
    control's state (`ismc.control.traction_control`, N_TRACTION numbers: last rim speeds and
    commands, the learned limit, the odometry's correction)."""

    law: tuple
    speed_command: tuple[float, float]
    traction: tuple = ()


def _measurement(measurement) -> tuple:
    if isinstance(measurement, (str, bytes)) or (isinstance(measurement, (list, tuple)) and any(
            isinstance(v, (str, bytes, bool)) for v in measurement)):  # no strings or bools for numbers
        raise ParameterError(f"measurement must be 5 numbers (x, y, theta, v, omega), got {measurement!r}")
    try:
        raw = np.asarray(measurement)
    except (TypeError, ValueError):
        raise ParameterError(f"measurement must be 5 numbers (x, y, theta, v, omega), got {fmt_value(measurement)}") from None
    if raw.dtype.kind not in "iuf":  # complex (its imaginary part would be dropped), bool, str, object
        raise ParameterError(f"measurement must be 5 real numbers (x, y, theta, v, omega), got "
                             f"{fmt_value(measurement)} ({raw.dtype.kind == 'c' and 'complex' or raw.dtype.name})")
    m = raw.astype(float)
    if m.shape != (L.N_MEAS,):
        raise ParameterError(f"measurement must have shape (5,) = (x, y, theta, v, omega), got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"measurement must be finite, got {m.tolist()}")
    return tuple(float(v) for v in m)


def _time(t) -> float:
    if isinstance(t, (bool, str, bytes)):
        raise ParameterError(f"t must be a finite number of seconds, got {t!r}")
    try:
        x = float(t)
    except (TypeError, ValueError):
        raise ParameterError(f"t must be a finite number of seconds, got {t!r}") from None
    if not math.isfinite(x):
        raise ParameterError(f"t must be a finite number of seconds, got {x}")
    return x


def _check_state(state: ControllerState, law_state: type) -> None:
    """The state is this law's (`law_state`, its module's State) and its numbers are finite
    floats (a state from init/update always is: the law's state is not advanced on a safe
    stop); anything else was built or edited by hand, or comes from another law's stepper."""
    if isinstance(state.law, tuple) and hasattr(type(state.law), "_fields") and type(state.law) is not law_state:
        raise ParameterError(f"state.law is a {type(state.law).__module__}.{type(state.law).__name__}, the "
                             f"state of another law; this stepper's law takes {law_state.__module__}."
                             f"{law_state.__name__}: pass the state its own init or update returned")
    if len(state.traction) != N_TRACTION:
        raise ParameterError(f"state.traction must be the {N_TRACTION} numbers that init or update returned, "
                             f"got {len(state.traction)}")
    for part, values in (("law", state.law), ("speed_command", state.speed_command), ("traction", state.traction)):
        if not isinstance(values, tuple):
            raise ParameterError(f"state.{part} must be the tuple that init or update returned, "
                                 f"got {type(values).__name__}")
        for i, v in enumerate(values):
            unlimited = part == "traction" and i == TRACTION_LIMIT and v == math.inf  # no torque limit
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) or unlimited):
                raise ParameterError(f"state.{part}[{i}] must be a finite number, got {v!r}; pass the "
                                     f"state that init or update returned")


class StepController:
    """A `Controller` tracking `reference`, sampled every ts [s]. Immutable.

    Examples
    --------
    >>> from ismc.control.controller import make_controller
    >>> from ismc.references.trajectories import FigureEight
    >>> step = StepController(make_controller("ismc"), FigureEight(), ts=0.05)
    >>> state = step.init(0.0, (0.0, 0.0, 0.0, 0.0, 0.0))
    >>> tau, state, info = step.update(0.0, (0.0, 0.0, 0.0, 0.0, 0.0), state)
    >>> tau.shape, bool(abs(info["s"]).max() < 1e-12)
    ((2,), True)
    """

    __slots__ = ("controller", "reference", "ts", "_cp", "_rp", "_kernel", "_law_state")

    def __init__(self, controller: Controller, reference: Reference, *, ts: float = 0.05):
        if not isinstance(controller, Controller):
            raise ParameterError(f"controller must be a Controller, got {type(controller).__name__}")
        if not isinstance(reference, Reference):
            raise ParameterError(f"reference must be a Reference, got {type(reference).__name__}")
        ts = check_positive("ts", ts)
        # the controller's code depends only on the law, the command mode and the reference
        from ismc.simulation.config import SimulationConfig
        key = kernel_key(SimulationConfig(controller=controller, reference=reference, ts=ts,
                                          plant=_plant_for(controller)))
        key = KernelKey(law=key.law, command=key.command, speed=False)
        for name, value in (("controller", controller), ("reference", reference), ("ts", ts),
                            ("_cp", controller_record(controller, ts)[()]), ("_rp", reference_vector(reference)),
                            ("_kernel", kernel(key)),
                            ("_law_state", registry.module_of(controller.law).State)):
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise AttributeError("StepController is immutable")

    def init(self, t: float, measurement) -> ControllerState:
        """State at the first sample: s(t) = 0 for the sliding-mode laws, speed command = the
        measured velocity."""
        st, cs = self._kernel.step_init(self._cp, self._rp, _time(t), _measurement(measurement))
        return ControllerState(law=st, speed_command=cs[:2], traction=cs[2:])

    def update(self, t: float, measurement, state: ControllerState):
        """-> (command (2,), new state, info). command: wheel torques (right, left) [N m], or rim
        speeds [m/s] when controller.command == "speed" (round them to the robot's units before
        sending). info: e (2,) [m], s (2,) [m/s] (NaN for laws without one), z (2,) [m/s^2],
        saturated (bool), gain [m/s^2] (NaN for laws without one), safe_stop (bool: the
        measurement was physically impossible or the command not finite, so the command is a
        safe stop, zero torques / zero speeds, and the law's state was not advanced)."""
        if not isinstance(state, ControllerState):
            raise ParameterError(f"state must be the ControllerState that init or update returned, "
                                 f"got {type(state).__name__}")
        _check_state(state, self._law_state)
        cmd_r, cmd_l, st, cs, info = self._kernel.step_update(
            self._cp, self._rp, state.law, tuple(state.speed_command) + tuple(state.traction), _time(t),
            _measurement(measurement))
        info = np.array(info)
        return (np.array([cmd_r, cmd_l]), ControllerState(law=st, speed_command=cs[:2], traction=cs[2:]),
                {"e": info[L.INFO.slice("e")], "s": info[L.INFO.slice("s")],
                 "z": info[L.INFO.slice("z")], "saturated": bool(info[L.INFO.index("saturated")]),
                 "gain": float(info[L.INFO.index("gain")]),
                 "safe_stop": bool(info[L.INFO.index("safe_stop")]),
                 "slip": info[L.INFO.slice("slip")].astype(bool), "bridged": bool(info[L.INFO.index("bridged")]),
                 "traction_limit": float(info[L.INFO.index("traction_limit")]),
                 "seen": info[L.INFO.slice("seen")]})


def record_info(row: np.ndarray, measurement, info: dict) -> None:
    """Write the controller's part of a record row (layout.RECORD) from the measurement it was
    given and `update`'s info, as the simulation kernel writes it: meas, s, saturated, gain,
    slip, bridged, traction_limit and seen (the measurement the law used). For loops outside
    the kernel (MuJoCo, a real robot)."""
    row[L.R_S:L.R_S + 2] = info["s"]
    row[L.R_MEAS:L.R_MEAS + L.N_MEAS] = measurement
    row[L.R_SEEN:L.R_SEEN + L.N_MEAS] = info["seen"]
    row[L.R_SAT] = float(info["saturated"])
    row[L.R_GAIN] = info["gain"]
    row[L.R_SLIP:L.R_SLIP + 2] = info["slip"]
    row[L.R_BRIDGED] = float(info["bridged"])
    row[L.R_TLIMIT] = info["traction_limit"]


def _plant_for(controller: Controller):
    from ismc.models.layers import SpeedInterface
    from ismc.models.plant import Plant

    return Plant(speed_interface=SpeedInterface(enabled=controller.command == "speed"))
