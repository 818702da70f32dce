"""The two Koala generations as models: the plant each emulated robot runs on, and the one the
drive rehearses against.

- "koala" (pre-2.5): `ismc.experiments.scenarios.koala_speed`, koala-lab behind the firmware
  speed PID, 4.5 mm/s units, 5850 pulses per turn: unchanged.
- "koala25" (Koala 2.5): the same body, motors, friction and loop structure (no document gives
  the 2.5's masses or motor constants: they are koala-lab's), with what K-Team's documents do
  give for the 2.5: 23400 pulses per wheel turn and an 82.5-mm wheel (libkoala's
  KOALA_PULSE_TO_MM), so a speed unit of one pulse per 10 ms is 1.108 mm/s; the wheel
  distance 250 mm (KOALA_WHEELS_DISTANCE); speed orders up to 490 (its manual: "The maximum
  speed order is approximately 490"); the PID's default gains 10, 3, 1 and a PWM of +-2940
  counts (the manual's "L" command). How the 2.5's dsPIC scales its PID sum is not documented:
  the divisor 2**1 is the emulator's choice. The manual says of the 2.5's speed loop "The
  speed modification is made as quick as possible, in an abrupt way"; per m/s of rim-speed
  error this divisor makes Kp = 10 give 10 / (1.108e-3 * 2 * 2940) = 1.5 of full duty and
  Ki = 3 add 0.46 a tick (koala-speed's loop: 0.21 and 0.17): from 100 units a D,0,0 stops
  the emulated wheels within 0.1 s. With 2**2 or 2**3 the wheels creep at 1-3 pulses per
  tick for over 2 s after a D,0,0 while the integral unwinds (0.011-mm pulses show a creep
  the 0.045-mm ones of the older Koala do not), which no description of the 2.5 suggests.
"""
from __future__ import annotations

import dataclasses

from ismc.hardware import protocol as P
from ismc.models.plant import Plant

KOALA25_PID_SHIFT = 1      # the emulator's choice (module doc)
KOALA25_PWM_MAX = 2940     # "L": -2940..2940 is -100..100 % PWM (Koala 2.5 manual)


def plant(robot: str = "koala") -> Plant:
    """The plant the emulated `robot` ("koala" | "koala25") runs on (module doc)."""
    from ismc.experiments.scenarios import koala_speed

    d = P.dialect(robot)
    lab = koala_speed()
    if d is P.KOALA:
        return lab
    r = d.wheel_radius
    body = dataclasses.replace(lab.robot, wheel_radius_right=r, wheel_radius_left=r, axle_length=d.axle_length)
    si = dataclasses.replace(lab.speed_interface, unit=d.speed_unit, max_units=d.max_units,
                             fw_kp=float(d.default_gains[0]), fw_ki=float(d.default_gains[1]),
                             fw_kd=float(d.default_gains[2]), pid_shift=KOALA25_PID_SHIFT,
                             pwm_max=KOALA25_PWM_MAX)
    return dataclasses.replace(lab, robot=body, sensors=dataclasses.replace(lab.sensors, encoder_ppr=d.pulses_per_turn),
                               speed_interface=si)
