"""The Koala 2.5's command set, as the emulator's firmware answers it (`--robot koala25`).

`Koala25Firmware.execute(line)` takes one received command line (terminator stripped) and
returns the reply bytes, ended by CR alone, acting on an `EmulatedPlant` built by
`ismc.hardware.robots.plant("koala25")` and a `World` (what the 9 ultrasonic sensors see).
Letters, arguments, replies and units are those of the Koala 2.5 User Manual (rev 1.3, chapter
"Serial communication protocol") and K-Team's libkoala (`koala_robot.c`, `koala_robot.h`),
replies formatted as libkoala parses them (``sscanf("%*c,%d,%d")``, `strtok` on commas, the
version read as exactly 7 bytes); docs/hardware.md gives the source of each.

================================  ===============================================  ==========
command                           meaning                                          reply
================================  ===============================================  ==========
``A,mask``                        auto monitoring: only 0 (off, the default)       ``a``
``B``                             firmware version                                 ``b,A-02``
``C,us_mask,io_dir``              enabled US sensors (0..511), IO directions       ``c``
``D,l,r``                         speed [pulses / 10 ms], closed loop              ``d``
``E``                             measured speeds                                  ``e,l,r``
``F,l,r``                         target position [pulses]                         ``f``
``G``                             9 ultrasonic distances [cm]                      ``g,v1..v9``
``H,Kp,Ki,Kd``                    the speed PID's gains, used from the next tick   ``h``
``I,l,r``                         set the encoders [pulses] (stops a position move) ``i``
``J,inc,div,min,speed,margin,I``  position / ramp profile                          ``j``
``K,l,r``                         speed with the acceleration ramp of ``J``        ``k``
``L,l,r``                         open-loop PWM, -2940..2940                       ``l``
``M`` / ``N``                     accelerometer / gyroscope, 10 x (x, y, z)        30 values
``O``                             motor currents [0.1 A]                           ``o,l,r``
``P``                             encoders [pulses]                                ``p,l,r``
``Q``                             GPS: no fix indoors                              ``q,V,0,...``
``S,pwr,io0..io3`` / ``T``        outputs / IO and input states                    ``s`` / ``t``
``U``                             the two A/D inputs (nothing wired: 0)            ``u,0,0``
``V``                             battery: type, [0.1 V], [0.1 A], charge [10 mA]  ``v,...``
``X,text``                        a line for the GPS module (ignored)              ``x``
``Y``                             control type and on-target flags per motor       ``y,...``
``Z``                             reset the microcontroller                        ``z``
``?``                             scan the I2C bus: no device                      ``!,0``
``&``                             magnetometer [mGauss]                            ``@,x,y,z``
================================  ===============================================  ==========

Not emulated, and answered with the error reply ``#,Protocol error`` (the '#' is libkoala's
KOALA_RS232_MESSAGE_ERROR_CHAR; the rest is the emulator's): a non-zero auto-monitoring mask
(the robot would then send lines unasked), ``R`` and ``W`` (nothing on the I2C bus), any
other letter, a wrong argument count or an argument out of range. ``J``'s current limit is
kept, not modelled. The accelerometer reads 1 g down (16384 counts, libkoala's KOALA_ACCEL_G),
the gyroscope the yaw rate from the wheel speeds (66 mdeg/s a count, KOALA_GYRO_DEG_S), the
magnetometer a horizontal field of 200 mGauss turning with the heading (the emulator's).
Argument ranges no source gives are the emulator's: speeds 16-bit (-32768..32767; the
manual's largest useful order is about 490), positions and encoders 32-bit, ``J``'s first
five values 0..32767, ``S``'s outputs 0..15 and 0..255.
"""
from __future__ import annotations

import math

from ismc.errors import ParameterError
from ismc.hardware import protocol as P
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.firmware import arguments_fit, battery_volts
from ismc.hardware.protocol import KoalaProtocolError
from ismc.hardware.world import US_ALL, World

D = P.KOALA25
VERSION = ("A", "02")          # the manual's example answer, b,A-02
IDLE, SPEED, RAMP, POSITION, OPEN_LOOP = 0, 1, 2, 3, 4   # Y's control types (manual)
DEFAULT_PROFILE = (5, 1, 10, 200, 10, 10)  # J: libkoala's KOALA_MOTOR_ACC_INC ... MAX_CURRENT
ACCEL_1G = 16384               # accelerometer counts per g (libkoala: KOALA_ACCEL_G = 1/16384)
GYRO_UNIT = 0.066              # [deg/s] per gyroscope count (libkoala: KOALA_GYRO_DEG_S)
MAGNET_MGAUSS = 200            # the emulator's horizontal field
INT32 = (-(2 ** 31), 2 ** 31 - 1)
INT16 = (-32768, 32767)
UINT16 = (0, 65535)

#: (argument count, (lo, hi) of every argument) of each command with integer arguments only
ARGS = {"A": (1, (0, 511)), "B": (0, None), "C": (2, (0, 511)), "D": (2, INT16), "E": (0, None),
        "F": (2, INT32), "G": (0, None), "H": (3, UINT16), "I": (2, INT32), "J": (6, (0, 32767)),
        "K": (2, INT16), "L": (2, (-2940, 2940)), "M": (0, None), "N": (0, None),
        "O": (0, None), "P": (0, None), "Q": (0, None), "S": (5, (0, 255)), "T": (0, None),
        "U": (0, None), "V": (0, None), "Y": (0, None), "Z": (0, None), "?": (0, None), "&": (0, None)}


class Koala25Firmware:
    """The Koala 2.5 firmware's state (mode, gains, profile, US mask, outputs) over `plant`
    and `world`.

    Parameters
    ----------
    plant : EmulatedPlant
        Built on `ismc.hardware.robots.plant("koala25")` (23400 pulses a turn, 1.108 mm/s a unit).
    world : World, optional
        What the ultrasonic sensors see; default an empty floor.
    battery : float
        Battery voltage [V] that ``V`` reports (default 12.0; `set_battery` changes it).
    """

    def __init__(self, plant: EmulatedPlant, world: World | None = None, battery: float = 12.0):
        self.plant = plant
        self.world = World() if world is None else world
        if not isinstance(self.world, World):
            raise ParameterError(f"world must be a World, got {type(self.world).__name__}")
        self.set_battery(battery)
        self._power_on()
        plant.tick_hook = self._tick

    def _power_on(self) -> None:
        self.set_point = (0, 0)          # speed set-point held (left, right) [units]
        self.mode = IDLE
        self.target = (0, 0)             # position target [pulses] (F)
        self.ramp_target = (0, 0)        # K's speed order [units]
        self.profile = DEFAULT_PROFILE
        self.us_mask, self.io_dir = US_ALL, 0
        self.outputs = (0, 0, 0, 0, 0)
        self.last_motion: bytes | None = None
        self._ramp = [0.0, 0.0]
        self._ticks = 0

    def set_battery(self, volts) -> None:
        """The battery voltage [V] that ``V`` reports, 0..30."""
        self.battery = battery_volts(volts)

    # ---------------------------------------------------------------- commands
    def execute(self, line: bytes) -> bytes:
        """One command line -> its reply (``#,Protocol error`` for anything it cannot take)."""
        if line[:1] == b"X" and line[1:2] in (b",", b""):
            return D.reply("X")   # the text goes to the GPS module, which the emulator lacks
        try:
            letter, args = P.parse_command(line, symbols="?&")
        except KoalaProtocolError:
            return D.error_reply
        if not arguments_fit(ARGS.get(letter), args):
            return D.error_reply
        name = {"?": "scan", "&": "magnetometer"}.get(letter, letter)
        return getattr(self, f"_cmd_{name}")(*args)

    def _motion(self, letter, *args):
        self.last_motion = P.format_command(letter, *args)[:-1]

    def _cmd_A(self, mask):
        if mask != 0:
            return D.error_reply  # auto monitoring is not emulated (module doc)
        return D.reply("A")

    def _cmd_B(self):
        return f"b,{VERSION[0]}-{VERSION[1]}".encode("ascii") + D.reply_end

    def _cmd_C(self, us_mask, io_dir):
        if io_dir > 255:
            return D.error_reply
        self.us_mask, self.io_dir = us_mask, io_dir
        return D.reply("C")

    def _cmd_D(self, left, right):
        self.mode = SPEED
        self.set_point = (left, right)
        self.plant.set_speed_command(left, right)
        self._motion("D", left, right)
        return D.reply("D")

    def _cmd_E(self):
        return D.reply("E", *self.plant.speeds())

    def _cmd_F(self, left, right):
        if self.mode not in (POSITION, RAMP):
            self._ramp = [float(s) for s in self.plant.speeds()]
        self.target = (left, right)
        self.mode = POSITION
        self._motion("F", left, right)
        return D.reply("F")

    def _cmd_G(self):
        return D.reply("G", *self.world.ultrasonic(self.plant.pose(), self.us_mask))

    def _cmd_H(self, kp, ki, kd):
        self.plant.set_speed_gains(kp, ki, kd)
        return D.reply("H")

    def _cmd_I(self, left, right):
        if self.mode == POSITION:  # "the motors will be stopped to avoid an incorrect behaviour"
            self.mode, self.set_point = SPEED, (0, 0)
            self.plant.set_speed_command(0, 0)
        self.plant.set_counters(left, right)
        return D.reply("I")

    def _cmd_J(self, acc_inc, acc_div, min_speed, cst_speed, pos_margin, max_current):
        if max_current > 30:  # the manual: max 30 (= 3 A)
            return D.error_reply
        self.profile = (acc_inc, acc_div, min_speed, cst_speed, pos_margin, max_current)
        return D.reply("J")

    def _cmd_K(self, left, right):
        if self.mode not in (POSITION, RAMP):
            self._ramp = [float(s) for s in self.plant.speeds()]
        self.ramp_target = (left, right)
        self.mode = RAMP
        self._motion("K", left, right)
        return D.reply("K")

    def _cmd_L(self, left, right):
        self.plant.set_pwm(left, right)
        self.mode = IDLE if (left, right) == (0, 0) else OPEN_LOOP
        self.set_point = (0, 0) if (left, right) == (0, 0) else (None, None)
        self._motion("L", left, right)
        return D.reply("L")

    def _cmd_M(self):
        return D.reply("M", *((0, 0, ACCEL_1G) * 10))

    def _cmd_N(self):
        left, right = self.plant.speeds()
        w = (right - left) * D.speed_unit / D.axle_length          # [rad/s]
        z = int(round(math.degrees(w) / GYRO_UNIT))
        return D.reply("N", *((0, 0, z) * 10))

    def _currents(self):
        return [0.1 + 0.6 * min(1.0, abs(s) / D.max_units) for s in self.plant.speeds()]  # [A] the emulator's

    def _cmd_O(self):
        return D.reply("O", *(int(round(a / 0.1)) for a in self._currents()))

    def _cmd_P(self):
        return D.reply("P", *self.plant.counters())

    def _cmd_Q(self):
        return b"q,V,0,0.0000,N,0.0000,E,00:00:00,01.01.00,0.0,0" + D.reply_end

    def _cmd_S(self, pwr, io0, io1, io2, io3):
        if pwr > 15:
            return D.error_reply
        self.outputs = (pwr, io0, io1, io2, io3)
        return D.reply("S")

    def _cmd_T(self):
        io = 0
        for i, v in enumerate(self.outputs[1:]):
            if (self.io_dir >> (2 * i)) & 3 == 0 and v:  # an output reads what S set
                io |= 1 << i
        return D.reply("T", io, 0)

    def _cmd_U(self):
        return D.reply("U", 0, 0)

    def _cmd_V(self):
        current = 0.3 + sum(self._currents())   # [A] the emulator's load model
        return D.reply("V", 0, int(round(self.battery * 10)), int(round(current * 10)), 0)

    def _cmd_Y(self):
        c = self.plant.counters()
        on = [int(self.mode == POSITION and abs(P.counter_delta(self.target[i], c[i])) <= self.profile[4])
              for i in range(2)]
        return D.reply("Y", self.mode, self.mode, on[0], on[1])

    def _cmd_Z(self):
        self.plant.reset(self.plant.pose())
        self._power_on()
        self.plant.tick_hook = self._tick
        return D.reply("Z")

    def _cmd_scan(self):
        return b"!,0" + D.reply_end

    def _cmd_magnetometer(self):
        th = self.plant.pose()[2]
        return b"@,%d,%d,%d" % (round(MAGNET_MGAUSS * math.cos(th)), round(-MAGNET_MGAUSS * math.sin(th)), 0) + D.reply_end

    # ---------------------------------------------------------------- ramp and position
    def _tick(self) -> None:
        """Every loop tick in ramp (K) or position (F) mode: the speed order moves toward its
        goal by Acc_Inc every Acc_Div + 1 ticks (J); in position mode the goal is the speed
        from which that deceleration stops on the target (at least Min_Speed, at most the
        travel speed), 0 within Pos_Margin pulses."""
        if self.mode not in (RAMP, POSITION):
            return
        inc, div, vmin, vcst, margin, _ = self.profile
        self._ticks += 1
        step = inc if self._ticks % (div + 1) == 0 else 0
        rate = inc / (div + 1)             # [units per tick] the ramp's mean slope
        c = self.plant.counters()
        cmd = []
        for i in range(2):
            if self.mode == RAMP:
                goal = float(self.ramp_target[i])
            else:
                err = P.counter_delta(self.target[i], c[i])
                if abs(err) <= margin:
                    goal = 0.0
                else:
                    # pulses per tick = units: a ramp of `rate` units per tick stops in v^2 / (2 rate)
                    stop = math.sqrt(2.0 * max(rate, 1e-9) * abs(err))
                    goal = math.copysign(max(vmin, min(vcst, stop)), err)
            v = self._ramp[i]
            if self.mode == POSITION and goal == 0.0:
                v = 0.0
            elif v < goal:
                v = min(goal, v + step)
            else:
                v = max(goal, v - step)
            self._ramp[i] = v
            cmd.append(int(v))
        self.set_point = (cmd[0], cmd[1])
        self.plant.set_speed_command(cmd[0], cmd[1])
