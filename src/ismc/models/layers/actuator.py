"""Actuator layer: first-order torque lag, the driver's torque limit, the DC-motor envelope."""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from ismc._jit import jitable
from ismc.schema import NonNegative, PositiveOrInf, params

#: A lag in (0, NEGLIGIBLE_LAG) [s] is simulated as NEGLIGIBLE_LAG (0.1 ms). Resolving a lag
#: takes RK4 substeps h <= lag / 2 (1000 per 50-ms sample at 0.1 ms, 10 000 at 10 us, 1e8 at
#: 1 ns), and below 0.1 ms the lag's effect is under the integrator's own: on koala-lab, lags of
#: 10-100 us move the max error by 50-80 um and the error after the transient by at most 41 um
#: against no lag, as much as RK4 itself moves when its step goes from 10 ms to 5 us (measured
#: for pid, ismc and discrete-ismc-fast; docs/koala-lab.md). So a campaign may draw the lag
#: from 0 up, and such draws share the lag kernel (no extra compile) at a bounded cost.
NEGLIGIBLE_LAG = 1e-4


@params
class Actuator:
    """Motor and driver: first-order torque lag, torque saturation, DC-motor envelope.

    tau' = (tau_cmd_sat - tau) / lag with tau_cmd_sat = clip(tau_cmd, +-torque_limit); the
    delivered torque is then held inside the DC-motor torque-speed envelope
    tau in [-T0 (1 + phi'/w0), T0 (1 - phi'/w0)] (stall torque T0 [N m], no-load speed w0
    [rad/s]). lag = 0 means no lag; a lag in (0, `NEGLIGIBLE_LAG`) is simulated as 0.1 ms
    (`simulated_lag`); inf limits mean no limit."""

    SIMULATED: ClassVar[dict] = {"lag": "simulated_lag"}   # what the kernel is given (packing)

    lag: NonNegative = 0.0                   # [s]
    torque_limit: PositiveOrInf = math.inf   # per wheel [N m]
    stall_torque: PositiveOrInf = math.inf   # T0 [N m]
    no_load_speed: PositiveOrInf = math.inf  # w0 [rad/s]

    @property
    def has_lag(self) -> bool:
        return self.lag > 0.0

    @property
    def simulated_lag(self) -> float:
        """The time constant the simulator integrates [s]: lag, raised to NEGLIGIBLE_LAG if smaller."""
        return max(self.lag, NEGLIGIBLE_LAG) if self.lag > 0.0 else 0.0

    @property
    def has_envelope(self) -> bool:
        return math.isfinite(self.stall_torque)


@jitable
def clip_symmetric(x, limit):
    """clip(x, -limit, limit)."""
    if x > limit:
        return limit
    if x < -limit:
        return -limit
    return x


@jitable
def motor_envelope(tau, phidot, stall, no_load):
    """Clamp tau [N m] to the DC-motor torque-speed envelope at wheel speed phidot [rad/s]."""
    if stall == np.inf:
        return tau
    ratio = phidot / no_load
    hi = stall * (1.0 - ratio)
    lo = -stall * (1.0 + ratio)
    if tau > hi:
        return hi
    if tau < lo:
        return lo
    return tau


@jitable
def lag_rate(target, tau, lag):
    """tau' [N m/s] of the first-order lag towards `target` with time constant lag [s]."""
    return (target - tau) / lag
