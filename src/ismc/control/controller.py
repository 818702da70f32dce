"""The controller configuration: a law, the controller's nominal model, its actuator interface.

A `Controller` bundles a law's parameters (any registered law, `ismc.control.registry`) with
the controller's own *nominal* robot model (distinct from the plant's true one), the lookahead
L, its torque limit and whether it commands torques or wheel speeds.
"""
from __future__ import annotations

import math
from dataclasses import field
from typing import Annotated, Literal

from ismc.control import registry
from ismc.control.traction_control import TractionControl
from ismc.errors import ParameterError
from ismc.models.layers.traction import GRAVITY
from ismc.models.robot import RobotParams
from ismc.schema import Allowed, Field, NonNegative, PositiveOrInf, Tagged, params

#: L > 0: the output point ahead of the axle. det D(q) = L, so any L != 0 linearizes, but with
#: L < 0 the heading's zero dynamics theta' = (|y_d'| / L) sin(phi_d - theta) turn a robot that
#: tracks forward around (it ends up driving backwards), and L = 0 is singular. A negative L in
#: a config is far more likely a typo than that intent; refusing it also keeps every accepted
#: set of values an interval, so a varied range is valid when its ends are.
Lookahead = Annotated[float, Field(gt=0), Allowed("in (0, inf) m (the output point ahead of the axle; "
                                                  "L = 0 is singular, L < 0 makes the robot turn around)")]
Law = Annotated[object, Tagged(registry.law_class, registry.name_of, "registered law")]
Fraction = Annotated[float, Field(ge=0, le=1)]
DrivenShare = Annotated[float, Field(gt=0, le=0.5), Allowed("in (0, 0.5] (a wheel of one side)")]


@params
class Controller:
    """What the robot's computer runs: a law, its nominal model and its actuator interface.

    lookahead L [m]: distance of the output point ahead of the axle (the paper does not give it;
    0.1 m is our default, a third of the Koala's axle). torque_limit [N m per wheel]: the limit
    the controller assumes; commands are scaled (both wheels alike, so the direction of the
    acceleration is kept) to respect it. command: "torque", or "speed" for robots that take
    wheel-speed set-points (the only one a velocity-level law accepts, its module's ``COMMANDS``), in which case speed_limit [m/s of rim speed] bounds the command,
    and speed_lead [s] (the on-board loop's ramp lag the set-points lead by) and speed_anchor
    in [0, 1] (0: integrate from the previous set-point, 1: from the measured velocity) say how
    the pseudo-acceleration becomes set-points (`ismc.control.command.speed_command`).

    traction_mu [-] and driven_share [-]: what the controller assumes of the floor's grip, the
    tyre-floor friction coefficient and the share of the nominal weight on the wheels that a
    motor can count on to push (the middle wheel of a side: in a turn the outer wheels spend
    their grip sliding sideways). With traction_mu > 0 every wheel torque is kept within
    `traction_torque_limit` = mu share m g R (nominal m, R), both wheels scaled alike, on top
    of torque_limit. traction_mu = 0 (default): no traction limit. (A speed controller's
    set-points are bounded by speed_limit alone: its robot's own speed loop sets the torques.)

    traction_control: what the controller does when it does not know the floor
    (`ismc.control.traction_control`, docs/traction.md): a soft start whose torque limit is
    learned, slip detected from the encoders against the robot's own identified rolling
    response, the torque cut below the level a slip began at, odometry bridged over the slip.
    Torque robots only. Mode "auto" (default): on unless traction_mu > 0 (the controller is
    told the floor); "on" or "off" to force it."""

    law: Law = field(default_factory=lambda: registry.default_law("pid"))
    nominal: RobotParams = field(default_factory=RobotParams)
    lookahead: Lookahead = 0.1                  # L [m]
    torque_limit: PositiveOrInf = math.inf      # [N m]
    command: Literal["torque", "speed"] = "torque"
    speed_limit: PositiveOrInf = math.inf       # [m/s] rim speed
    speed_lead: NonNegative = 0.0               # [s]
    speed_anchor: Fraction = 0.0                # [-] in [0, 1]
    traction_mu: NonNegative = 0.0              # [-], 0: no traction limit
    driven_share: DrivenShare = 1.0 / 6.0       # [-] of the weight, per driven wheel
    traction_control: TractionControl = field(default_factory=TractionControl)

    def __post_init__(self):
        mod = registry.module_of(self.law)
        commands = registry.commands_of(mod)
        if self.command not in commands:
            # a velocity-level law sets (v, omega): only a robot with an on-board speed loop takes that
            detail = (f"= {self.command!r}, but law {registry.name_of(self.law)!r} sets velocity set-points and "
                      f"needs a plant with a speed interface (command {' or '.join(map(repr, commands))}, e.g. "
                      f"scenario koala-speed)")
            raise ParameterError(f"Controller.command {detail}", path=("command",), detail=detail)

    @property
    def traction_torque_limit(self) -> float:
        """mu share m g R [N m] of the nominal model (the smaller radius); inf when traction_mu = 0."""
        if self.traction_mu == 0.0:
            return math.inf
        n = self.nominal
        return (self.traction_mu * self.driven_share * n.mass * GRAVITY
                * min(n.wheel_radius_right, n.wheel_radius_left))

    @property
    def traction_control_active(self) -> bool:
        """Does the traction control act (`TractionControl.active`: its mode, whether the
        controller is told the floor, and whether it has a torque limit to learn within)?"""
        return self.traction_control.active(self.traction_mu > 0.0, self.wheel_torque_limit)

    @property
    def wheel_torque_limit(self) -> float:
        """The limit the command stage keeps each wheel's torque within [N m]: the smaller of
        torque_limit and traction_torque_limit."""
        return min(self.torque_limit, self.traction_torque_limit)

    @property
    def pid(self):
        """The law's nominal PID (the law itself for a PID; None for laws without one)."""
        from ismc.control.laws.pid import PID

        if isinstance(self.law, PID):
            return self.law
        return getattr(self.law, "pid", None)

    @property
    def command_mode(self) -> int:
        """The kernel's command stage (`ismc.simulation.kernel.flags`): 0 torques (eq. 4), 1 speed
        set-points integrated from the law's pseudo-acceleration, 2 the (v, omega) set-points of a
        velocity-level law (its module's ``OUTPUT == "velocity"``)."""
        if self.command == "torque":
            return 0
        return 2 if registry.output_of(registry.module_of(self.law)) == "velocity" else 1

    @property
    def name(self) -> str:
        """The law's registry name ("pid", "ismc", "ismc-sign", ...)."""
        return registry.name_of(self.law)


def make_controller(name: str, **kwargs) -> Controller:
    """Controller with the default parameters of the registered law `name` (command "speed" by
    default for a law that only runs on speed robots)."""
    law = registry.default_law(name)
    commands = registry.commands_of(registry.module_of(law))
    if "command" not in kwargs and "torque" not in commands:
        kwargs["command"] = commands[0]
    return Controller(law=law, **kwargs)
