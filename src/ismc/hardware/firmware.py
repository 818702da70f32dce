"""The pre-2.5 Koala's command set, as the emulator's firmware answers it.

`KoalaFirmware.execute(line)` takes one received command line (terminator stripped) and returns
the reply bytes, acting on an `EmulatedPlant` (the motors, encoders, speed loop) and a `World`
(what the 16 infra-red sensors see). The command letters, their arguments, reply letters and
units are those of the sources named in docs/hardware.md (K-Team's FAQ and manuals, and
published clients that ran on real Koalas); where no source gives a detail, the choice is the
emulator's and is marked so here and there.

=========================  ========================================  ==================
command                    meaning                                   reply
=========================  ========================================  ==================
``A,Kp,Ki,Kd``             speed PID gains, kept until reset         ``a``
``B``                      firmware version                          ``b,6.00,5.01``
``C,l,r``                  move to position (position mode) [pulses] ``c``
``D,l,r``                  wheel speeds (speed mode) [units]         ``d``
``E``                      measured speeds [units]                   ``e,l,r``
``F,Kp,Ki,Kd``             position PID gains                        ``f``
``G,l,r``                  set the position counters [pulses]        ``g``
``H``                      read the position counters [pulses]       ``h,l,r``
``I,c``                    A/D input c (0..15; nothing wired: 0)     ``i,v``
``J,max_l,acc_l,max_r,acc_r``  position-mode speed profile           ``j``
``K``                      motion status                             ``k,Tl,Ml,Tr,Mr``
``L,n,action``             LED n (0, 1): 0 off, 1 on, 2 toggle       ``l``
``M,c``                    status channel c (0..5, below)            ``m,v``
``N``                      the 16 proximity sensors, 0..1023         ``n,v1,...,v16``
``O``                      the 16 ambient light sensors, 0..1023     ``o,v1,...,v16``
``P,l,r``                  open-loop PWM [counts, +-pwm_max]         ``p``
=========================  ========================================  ==================

``M`` channels (a published ROS node's reading of them): 0 battery voltage [20 mV], 1 current
consumption [8 mA], 2 ambient temperature [0.1 degC], 3 and 4 left and right motor currents
[4 mA], 5 battery temperature [0.1 degC]. ``K`` (the emulator's layout, no source gives one):
per wheel, T = 1 when the position target is reached (or in speed mode), M = 0 speed mode,
1 position mode, 2 open loop. Any other letter (including S, Y, Q, which no source found
describes for this generation), a wrong argument count or an argument out of range gets
`protocol.ERROR_REPLY`, ``z,Protocol error``: 18 bytes, within K-Team's 32-byte buffers.
"""
from __future__ import annotations

import math

from ismc.errors import ParameterError, check_finite
from ismc.hardware import protocol as P
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.protocol import KoalaProtocolError
from ismc.hardware.world import World

VERSION = ("6.00", "5.01")   # BIOS (the emulator's own number), protocol (K-Team FAQ's example)
PID_DIVISOR = 4096           # position PID output scaling (the speed PID's 2**12), emulator's choice
ON_TARGET = 5                # [pulses] within this the position controller counts as arrived
DEFAULT_POSITION_GAINS = (400, 0, 0)      # F: v [units] = Kp * error [pulses] / 4096
DEFAULT_PROFILE = (60, 2, 60, 2)          # J: max speed [units], acceleration [units per 10 ms]
BATTERY_UNIT = 0.020         # [V] per M,0 count
CURRENT_UNIT = 0.008         # [A] per M,1 count
MOTOR_CURRENT_UNIT = 0.004   # [A] per M,3 / M,4 count
INT32 = (-(2 ** 31), 2 ** 31 - 1)
UINT16 = (0, 65535)

#: (argument count, (lo, hi) of every argument) of each command
ARGS = {"A": (3, UINT16), "B": (0, None), "C": (2, INT32), "D": (2, INT32), "E": (0, None),
        "F": (3, UINT16), "G": (2, INT32), "H": (0, None), "I": (1, (0, 15)),
        "J": (4, (0, 127)), "K": (0, None), "L": (2, (0, 2)), "M": (1, (0, 5)), "N": (0, None),
        "O": (0, None), "P": (2, INT32)}


def arguments_fit(spec, args) -> bool:
    """Whether a command's integer arguments fit its (count, (lo, hi) or None) entry of an ARGS
    table; a letter with no entry (spec None) takes nothing."""
    if spec is None or len(args) != spec[0]:
        return False
    return spec[1] is None or all(spec[1][0] <= a <= spec[1][1] for a in args)


def battery_volts(volts) -> float:
    """An emulated battery's voltage [V], checked: finite and in [0, 30]."""
    v = check_finite("battery", volts)
    if not 0.0 <= v <= 30.0:
        raise ParameterError(f"battery must be in [0, 30] V, got {v:g}")
    return v


class KoalaFirmware:
    """The pre-2.5 firmware's state (gains, mode, targets, LEDs) over `plant` and `world`.

    Parameters
    ----------
    plant : EmulatedPlant
    world : World, optional
        What the sensors see; default an empty floor.
    battery : float
        Battery voltage [V] read by ``M,0`` (default 12.0; `set_battery` changes it).
    """

    def __init__(self, plant: EmulatedPlant, world: World | None = None, battery: float = 12.0):
        self.plant = plant
        self.world = World() if world is None else world
        if not isinstance(self.world, World):
            raise ParameterError(f"world must be a World, got {type(self.world).__name__}")
        self.set_battery(battery)
        self.set_point = (0, 0)              # speed mode set-point (left, right) [units]
        self.mode = 0                        # 0 speed, 1 position, 2 open loop
        self.target = (0, 0)                 # position mode target [pulses]
        self.position_gains = DEFAULT_POSITION_GAINS
        self.profile = DEFAULT_PROFILE
        self.leds = [0, 0]
        self.last_motion: bytes | None = None  # the last D, C or P line taken
        self._pos_speed = [0, 0]
        plant.tick_hook = self._position_tick

    def set_battery(self, volts) -> None:
        """The battery voltage [V] that ``M,0`` reports, 0..30."""
        self.battery = battery_volts(volts)

    # ---------------------------------------------------------------- commands
    def execute(self, line: bytes) -> bytes:
        """One command line -> its reply (``z,Protocol error`` for anything it cannot take)."""
        try:
            letter, args = P.parse_command(line)
        except KoalaProtocolError:
            return P.ERROR_REPLY
        if not arguments_fit(ARGS.get(letter), args):
            return P.ERROR_REPLY
        return getattr(self, f"_cmd_{letter}")(*args)

    def _cmd_A(self, kp, ki, kd):
        self.plant.set_speed_gains(kp, ki, kd)
        return P.format_reply("A")

    def _cmd_B(self):
        return P.format_reply("B", *VERSION)

    def _cmd_C(self, left, right):
        self.target = (left, right)
        if self.mode != 1:
            self._pos_speed = list(self.plant.speeds())
        self.mode = 1
        self.last_motion = P.format_command("C", left, right)[:-1]
        return P.format_reply("C")

    def _cmd_D(self, left, right):
        left, right = (P.clip_units(a)[0] for a in (left, right))
        self.set_point = (left, right)
        self.mode = 0
        self.plant.set_speed_command(left, right)
        self.last_motion = P.format_command("D", left, right)[:-1]
        return P.format_reply("D")

    def _cmd_E(self):
        return P.format_reply("E", *self.plant.speeds())

    def _cmd_F(self, kp, ki, kd):
        self.position_gains = (kp, ki, kd)
        return P.format_reply("F")

    def _cmd_G(self, left, right):
        self.plant.set_counters(left, right)
        return P.format_reply("G")

    def _cmd_H(self):
        return P.format_reply("H", *self.plant.counters())

    def _cmd_I(self, channel):
        return P.format_reply("I", 0)  # no analog input wired on the emulated robot

    def _cmd_J(self, max_l, acc_l, max_r, acc_r):
        self.profile = (max_l, acc_l, max_r, acc_r)
        return P.format_reply("J")

    def _cmd_K(self):
        if self.mode == 1:
            c = self.plant.counters()
            t = [int(abs(P.counter_delta(self.target[i], c[i])) <= ON_TARGET) for i in range(2)]
        else:
            t = [1, 1]
        return P.format_reply("K", t[0], self.mode, t[1], self.mode)

    def _cmd_L(self, n, action):
        if n > 1:
            return P.ERROR_REPLY
        self.leds[n] = (1 - self.leds[n]) if action == 2 else action
        return P.format_reply("L")

    def _cmd_M(self, channel):
        speeds = self.plant.speeds()
        moving = [abs(s) / P.MAX_UNITS for s in speeds]
        motor = [0.1 + 0.6 * m for m in moving]  # [A] the emulator's load model, not a measurement
        values = (self.battery / BATTERY_UNIT, (0.3 + sum(motor)) / CURRENT_UNIT, 250,
                  motor[0] / MOTOR_CURRENT_UNIT, motor[1] / MOTOR_CURRENT_UNIT, 250)
        return P.format_reply("M", int(round(values[channel])))

    def _cmd_N(self):
        return P.format_reply("N", *self.world.proximity(self.plant.pose()))

    def _cmd_O(self):
        return P.format_reply("O", *self.world.light(self.plant.pose()))

    def _cmd_P(self, left, right):
        self.mode = 2
        self.plant.set_pwm(left, right)
        self.set_point = (0, 0) if (left, right) == (0, 0) else (None, None)
        self.last_motion = P.format_command("P", left, right)[:-1]
        return P.format_reply("P")

    # ---------------------------------------------------------------- position mode
    def _position_tick(self) -> None:
        """Every loop tick in position mode: a P controller on the pulse error gives the speed
        set-point, limited by the J profile's maximum speed and acceleration per tick."""
        if self.mode != 1:
            return
        c = self.plant.counters()
        kp = self.position_gains[0]
        cmd = []
        for i, (vmax, acc) in enumerate(((self.profile[0], self.profile[1]), (self.profile[2], self.profile[3]))):
            err = P.counter_delta(self.target[i], c[i])
            want = 0 if abs(err) <= ON_TARGET else int(math.copysign(min(vmax, abs(err) * kp // PID_DIVISOR), err))
            prev = self._pos_speed[i]
            step = max(1, acc)
            want = max(prev - step, min(prev + step, want))
            self._pos_speed[i] = want
            cmd.append(want)
        self.set_point = (cmd[0], cmd[1])
        self.plant.set_speed_command(cmd[0], cmd[1])  # taken by this very tick
