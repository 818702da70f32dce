"""Traction layer: wheels that can slip, on a six-wheel skid-steer whose three wheels per side
turn together (the Koala: one motor and a gear train per side).

Without this layer the plant has a hard rolling constraint: a wheel's rim speed is the body's
speed at its contact, so a wheel never slips and the encoders count exactly the distance rolled.
With it, each side's wheel train has its own spin phidot [rad/s] (plant state ``phidot_r``,
``phidot_l``), driven by the motor torque tau (after lag, envelope, gearbox friction and
disturbance) and held back by the floor's force F on its treads:

    J phidot' = tau - R F,        m v' = F_r + F_l,        I omega' = (D/2) (F_r - F_l) + M,
    phi' = phidot   (what the encoder counts)

**Along the wheels** a side's treads are one LuGre friction element (Canudas de Wit et al.,
1995): a tread deflection z [m] (state ``tread_r``, ``tread_l``) that the slip s = R phidot -
(v +- (D/2) omega) [m/s] winds up and that relaxes once the force nears the side's grip F_c:

    z' = s - sigma0 |s| z / F_c,       F = sigma0 z + sigma1 z'

Below F_c the tread only deflects (at most F_c / sigma0, a millimetre): the wheel rolls, and the
encoders lose nothing that they do not get back. At F_c the tread slides, s grows without
bound, and the encoders count rim travel the body did not make: odometry drifts exactly while
(and by as much as) the wheels slip. A regularized Coulomb law F = F_c s / sqrt(s^2 + v^2)
would instead creep by v F / F_c at every force, a steady odometry drift in every turn.

**Across the wheels** the outer pairs (at x = +-a from the middle axle) slide sideways at a
omega whenever the robot turns: the skid-steer's turning resistance, a regularized Coulomb
moment M = -4 mu N_o a q, q = a omega / sqrt((a omega)^2 + v_s^2), for both sides' four outer
wheels. The sideways sliding uses up the outer wheels' friction circles, so a side's grip
along the wheels is

    F_c = mu N_m + 2 mu N_o sqrt(1 - q^2)

all three wheels' mu (m g / 2) rolling straight, little more than the middle wheel's mu N_m in a
turn. Normal loads come from the weight split: N_m = middle_share m g on each middle wheel,
N_o = (1 - 2 middle_share) m g / 4 on each outer one. The switch: mu > 0.
"""
from __future__ import annotations

import math
from typing import Annotated

from ismc._jit import jitable
from ismc.schema import Allowed, Field, NonNegative, Positive, field_error, params

GRAVITY = 9.81  # [m/s^2]


@params
class Traction:
    """Tyre-floor contact of a six-wheel skid-steer, three wheels per side geared together.

    mu [-]: tyre-floor friction coefficient (0: the layer is off, wheels roll without slip);
    middle_share [-]: fraction of the weight on each middle wheel, in (0, 0.5] (1/6: six equal
    wheels; 0.5: the outer wheels carry nothing); arm a [m]: distance of the outer wheels ahead
    of and behind the middle axle; wheel_inertia J [kg m^2]: one side's three wheels, gear train
    and motor rotor as seen at the wheel; breakaway_deflection [m]: a side's tread deflection at
    its full grip rolling straight (sigma0 = mu (m g / 2) / breakaway_deflection); tread_damping
    sigma1 [N s/m] per side; slip_speed v_s [m/s]: the regularization of the outer wheels'
    sideways friction; gravity g [m/s^2]."""

    mu: NonNegative = 0.0                    # [-]
    # one of the two middle wheels carries at most half the weight
    middle_share: Annotated[float, Field(gt=0, le=0.5), Allowed("in (0, 0.5]")] = 1.0 / 6.0
    arm: NonNegative = 0.10                  # a [m]
    wheel_inertia: Positive = 1e-3           # J [kg m^2]
    breakaway_deflection: Positive = 1e-3    # [m]
    tread_damping: NonNegative = 100.0       # sigma1 [N s/m]
    slip_speed: Positive = 0.005             # v_s [m/s]
    gravity: Positive = GRAVITY              # g [m/s^2]

    @property
    def enabled(self) -> bool:
        """Compile-time switch: without friction there is no traction law, only the rolling constraint."""
        return self.mu > 0.0

    @property
    def outer_share(self) -> float:
        """Fraction of the weight on each of the four outer wheels [-]."""
        return (1.0 - 2.0 * self.middle_share) / 4.0

    def side_limit(self, mass: float, wheel_radius: float, *, turning: bool = False) -> float:
        """Largest torque [N m] one side's wheel train passes to the floor: mu (m g / 2) R rolling
        straight (all three wheels gripping), mu N_m R in a turn (the outer wheels sliding sideways)."""
        share = self.middle_share if turning else 0.5
        return self.mu * share * mass * self.gravity * wheel_radius

    def time_constant(self, mass: float, inertia: float, wheel_radius: float, axle: float) -> float:
        """The fastest time constant the contact adds [s], for RK4's substep (`plant_max_step`):
        the tread spring against the wheel train and the body (1 / omega_n), the outer wheels'
        sideways friction in its linear range, and the tread's relaxation while sliding at up to
        1 m/s (2.5 times the Koala's top speed) on the middle wheel's grip alone."""
        if not self.enabled:
            return math.inf
        mg = mass * self.gravity
        if not self.mu * self.middle_share * mg > 0.0:  # a middle wheel's grip that underflows to 0
            raise field_error(self, "mu", f"{self.mu:g} with middle_share {self.middle_share:g} and weight "
                              f"{mg:g} N gives a middle wheel no grip: mu must be 0 (no traction layer) or "
                              f"large enough that mu middle_share m g > 0 N")
        sigma0 = self.mu * 0.5 * mg / self.breakaway_deflection
        compliance = wheel_radius ** 2 / self.wheel_inertia + 2.0 / mass + axle ** 2 / (2.0 * inertia)
        spring = math.sqrt(sigma0 * compliance)
        damper = self.tread_damping * compliance
        yaw = 4.0 * self.mu * self.outer_share * mg * self.arm ** 2 / self.slip_speed / inertia
        relax = sigma0 * 1.0 / (self.mu * self.middle_share * mg)
        return 1.0 / max(spring, damper, yaw, relax)


@jitable
def side_grip(mu_n_mid, mu_n_out, lateral, slip_speed):
    """(grip along the wheels F_c [N], sideways share q [-]) of one side whose outer wheels slide
    sideways at `lateral` = a omega [m/s]: F_c = mu N_m + 2 mu N_o sqrt(1 - q^2)."""
    r = (lateral * lateral + slip_speed * slip_speed) ** 0.5
    return mu_n_mid + 2.0 * mu_n_out * slip_speed / r, lateral / r


@jitable
def tread_force(slip, z, grip, stiffness, damping):
    """LuGre tread: (force on the body along the wheel [N], z' [m/s]) for slip = R phidot - v_c
    [m/s], deflection z [m], grip F_c [N], stiffness sigma0 [N/m], damping sigma1 [N s/m]."""
    dz = slip - stiffness * abs(slip) * z / grip
    return stiffness * z + damping * dz, dz
