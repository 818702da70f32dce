"""The one place where the control period becomes an integer number of plant substeps.

Both counts are bounded, so a config that would take hours is refused before any work, with
the reason: at most `MAX_SUBSTEPS` RK4 substeps per sample (h >= Ts / 10 000: 5 us at Ts =
50 ms, far below any time constant of a wheeled robot's drive; an actuator lag under 0.1 ms is
simulated as 0.1 ms, `ismc.models.layers.actuator.NEGLIGIBLE_LAG`) and the caller's bound on the number of samples.
"""
from __future__ import annotations

import math

from ismc.errors import ParameterError, check_positive

_REL_TOL = 1e-9
#: Largest number of RK4 substeps per control period.
MAX_SUBSTEPS = 10_000


def whole_multiple(name: str, value: float, period: float, period_name: str, *,
                   limit: int | None = None) -> int:
    """n such that value = n * period (1 <= n <= limit), or a one-line error. Tolerates float
    rounding (1e-9 relative)."""
    ratio = value / period
    if limit is not None and not ratio <= limit + 0.5:  # also catches inf (1e308 / 1e-7)
        raise ParameterError(f"{name} = {value:g} is {ratio:.3g} samples of {period_name} = {period:g}; at "
                             f"most {limit:.0e} are allowed (a longer run would take hours): shorten "
                             f"{name} or lengthen {period_name}", path=(name,),
                             detail=f"= {value:g} is {ratio:.3g} samples of {period_name} = {period:g}; "
                                    f"at most {limit:.0e} are allowed")
    n = round(ratio) if math.isfinite(ratio) else 0
    if n < 1 or abs(ratio - n) > _REL_TOL * max(1.0, ratio):
        detail = (f"= {value:g} must be a whole number (>= 1) of {period_name} = {period:g}; "
                  f"{value:g} / {period:g} = {ratio:g}")
        raise ParameterError(f"{name} {detail}", path=(name,), detail=detail)
    return int(n)


def substep_plan(ts: float, max_step: float, inner_period: float | None = None, *,
                 why: str = "max_step") -> tuple[int, int]:
    """(substeps per sample, inner-loop ticks per sample) for control period `ts` [s].

    The plant is integrated with RK4 in n equal substeps h = ts / n <= max_step. If an on-board
    loop runs every `inner_period` (which must divide ts), n is a multiple of the tick count so
    that ticks fall on substep boundaries. n > MAX_SUBSTEPS is refused; `why` names what set
    `max_step` (the message says it)."""
    check_positive("ts", ts)
    check_positive("max_step", max_step)
    ticks = 1 if inner_period is None else whole_multiple("ts", ts, inner_period, "the on-board loop period",
                                                          limit=MAX_SUBSTEPS)
    per_tick = (ts / ticks) / max_step
    if not per_tick * ticks <= MAX_SUBSTEPS:
        # ts / max_step overflows to inf for an absurd ts: the line says a number, and names ts
        # (which the command line calls --ts), since either can be what is wrong
        n = per_tick * ticks
        count = f"{n:.3g}" if math.isfinite(n) else "more than 1e+308"
        raise ParameterError(f"{why} asks for RK4 substeps h <= {max_step:g} s, and ts = {ts:g} s would need {count} "
                             f"per sample; at most {MAX_SUBSTEPS} are allowed (h >= {ts / MAX_SUBSTEPS:g} s; a ts of at most "
                             f"{max_step * MAX_SUBSTEPS:g} s keeps h <= {max_step:g} s): a run would take hours", path=("max_step",),
                             detail=f"asks for {count} RK4 substeps per sample; at most {MAX_SUBSTEPS} are allowed")
    per_tick = max(1, math.ceil(per_tick - _REL_TOL))
    return ticks * per_tick, ticks


def plant_max_step(plant, max_step: float) -> float:
    """The substep bound the plant needs: max_step, tightened to half the fastest time constant
    (actuator lag, speed-loop lag) so RK4 stays well inside its stability region, and to the
    traction layer's slip mode (h <= its time constant: |h lambda| <= 1)."""
    h = max_step
    if plant.actuator.has_lag:
        h = min(h, 0.5 * plant.actuator.simulated_lag)
    if plant.speed_interface.enabled and plant.speed_interface.loop == "lag":
        h = min(h, 0.5 * plant.speed_interface.lag_time)
    if plant.has_traction:
        r = plant.robot
        h = min(h, plant.traction.time_constant(r.mass, r.inertia, min(r.wheel_radius_right, r.wheel_radius_left),
                                                r.axle_length))
    return h
