"""The K-Team Koala's ASCII serial protocol as pure functions: framing, parsing, units, timing.

A command is an upper-case letter, optionally followed by comma-separated integers, ended by a
line feed: ``D,20,-20\\n``. The robot answers with the same letter in lower case, the fields of
the answer, and CR LF: ``d\\r\\n``, ``h,1024,-77\\r\\n``. The whole command set the emulator
answers, with the source of each fact, is in docs/hardware.md; the driver uses:

=========  ==================================  ==========================
command    meaning                             reply
=========  ==================================  ==========================
``D,l,r``  set the wheel speeds [units]        ``d``
``E``      read the measured speeds [units]    ``e,l,r``
``G,l,r``  set the position counters [pulses]  ``g``
``H``      read the position counters          ``h,l,r``
``A,p,i,d``  set the on-board speed PID        ``a``
``B``      read the firmware version           ``b,<BIOS>,<protocol>``
``N``      read the 16 proximity sensors       ``n,v1,...,v16``
``M,c``    read status channel c (0: battery)  ``m,v``
=========  ==================================  ==========================

Units: one speed unit is 1 pulse / 10 ms = 4.5 mm/s of rim speed, within -127..127; one pulse
is 0.045 mm of rim travel (5850 pulses per wheel turn: effective wheel radius
5850 * 0.045 mm / 2 pi = 41.9 mm). The counters are 32-bit and wrap around; `counter_delta`
differences them across the wrap. The line is 8 data bits, no parity, 2 stop bits: with the
start bit, 11 bit times per character (`frame_time`).

Two generations speak two dialects of this protocol (`Dialect`, `DIALECTS`): the pre-2.5 Koala
above (`KOALA`), and the Koala 2.5 (`KOALA25`: 115200 8-N-1, commands ended by CR as K-Team's
libkoala sends them, replies ended by CR alone, ``D``/``E`` speeds in pulses / 10 ms of
0.011 mm pulses (1.108 mm/s a unit), ``P`` reads and ``I`` sets the counters, ``H,p,i,d`` sets
the speed PID, ``G`` reads nine ultrasonic distances [cm], ``V`` the battery). The functions
take the dialect where the two differ; their default is `KOALA`. Every fact and its source:
docs/hardware.md.

Nothing here touches a port; `ismc.hardware.driver` does.
"""
from __future__ import annotations

import math

from dataclasses import dataclass, field

from ismc.errors import ParameterError

SPEED_UNIT = 0.0045          # [m/s] of rim speed per speed unit (1 pulse / 10 ms)
MAX_UNITS = 127              # |speed command| limit [units]
PULSES_PER_TURN = 5850       # encoder pulses per wheel turn
PULSE_LENGTH = 0.045e-3      # [m] of rim travel per pulse
EFFECTIVE_WHEEL_RADIUS = PULSES_PER_TURN * PULSE_LENGTH / (2.0 * math.pi)  # [m], 0.04190
BITS_PER_CHAR = 11           # 8-N-2: start + 8 data + 2 stop
COUNTER_BITS = 32
BAUD_RATES = (9600, 19200, 38400, 57600, 115200)

COMMAND_END = b"\n"
REPLY_END = b"\r\n"

#: Number of integer fields of the reply to each command with integer fields only.
REPLY_FIELDS = {"A": 0, "C": 0, "D": 0, "E": 2, "F": 0, "G": 0, "H": 2, "I": 1, "J": 0, "K": 4,
                "L": 0, "M": 1, "N": 16, "O": 16, "P": 0}

#: What a K-Team firmware answers to a command it cannot take (short: K-Team's C clients read
#: replies into 32-byte buffers, libkoala's version reply into 7 bytes).
ERROR_REPLY = b"z,Protocol error\r\n"


@dataclass(frozen=True, kw_only=True)
class Dialect:
    """What one generation of Koala speaks on its serial line.

    name: "koala" (pre-2.5) or "koala25"; title: how messages name it; default_baud [baud];
    stop_bits: 2 (8-N-2) or 1 (8-N-1); command_end / reply_end: the bytes that end a command and
    a reply; speed_unit [m/s of rim speed per unit of D and E]; max_units: |D| limit [units];
    pulses_per_turn, pulse_length [m of rim travel per counter pulse]; axle_length [m] (the
    odometry's wheel distance); letters: the command letter of each role (set_speeds,
    read_speeds, read_counters, set_counters, set_gains, version, sensors, battery);
    reply_fields: the integer fields of each reply; gain_max: the largest PID gain the robot
    takes; default_gains: the speed PID's (Kp, Ki, Kd) after a reset; error_reply: what the
    emulator answers to a command it cannot take."""

    name: str
    title: str
    default_baud: int
    stop_bits: int
    command_end: bytes
    reply_end: bytes
    speed_unit: float
    max_units: int
    pulses_per_turn: int
    pulse_length: float
    axle_length: float
    letters: dict = field(default_factory=dict)
    reply_fields: dict = field(default_factory=dict)
    gain_max: int = 65535
    default_gains: tuple = (0, 0, 0)
    error_reply: bytes = b""

    @property
    def bits_per_char(self) -> int:
        """Bit times per character on the line: start + 8 data + the stop bits."""
        return 9 + self.stop_bits

    @property
    def wheel_radius(self) -> float:
        """Effective wheel radius [m]: pulses_per_turn * pulse_length / 2 pi."""
        return self.pulses_per_turn * self.pulse_length / (2.0 * math.pi)

    def command(self, letter: str, *args: int) -> bytes:
        """`format_command` ended as this dialect ends its commands."""
        return format_command(letter, *args)[:-len(COMMAND_END)] + self.command_end

    def reply(self, letter: str, *values) -> bytes:
        """`format_reply` ended as this dialect ends its replies."""
        return format_reply(letter, *values)[:-len(REPLY_END)] + self.reply_end

    def __repr__(self) -> str:
        return f"<Dialect {self.name}: {self.title}>"


#: The pre-2.5 Koala (K-Team's 1999-2001 manuals and the clients of docs/hardware.md).
KOALA = Dialect(
    name="koala", title="pre-2.5 Koala", default_baud=9600, stop_bits=2, command_end=b"\n",
    reply_end=b"\r\n", speed_unit=SPEED_UNIT, max_units=MAX_UNITS, pulses_per_turn=PULSES_PER_TURN,
    pulse_length=PULSE_LENGTH, axle_length=0.32,
    letters={"set_speeds": "D", "read_speeds": "E", "read_counters": "H", "set_counters": "G",
             "set_gains": "A", "version": "B", "sensors": "N", "battery": "M"},
    reply_fields=REPLY_FIELDS, gain_max=65535, default_gains=(1000, 800, 100), error_reply=ERROR_REPLY)

#: The Koala 2.5 (its User Manual 1.3, chapter "Serial communication protocol", and K-Team's
#: libkoala, src/koala_robot.c and koala_robot.h): the pulse is pi 82.5 mm / 23400 (libkoala's
#: KOALA_PULSE_TO_MM), a speed unit one pulse per 10 ms (KOALA_SPEED_TO_MM_S, 1.108 mm/s; the
#: manual: "an order of 100 will drive the motor to a speed of 110mm/s"), the largest speed
#: order "approximately 490", the wheel distance 250 mm (KOALA_WHEELS_DISTANCE), the PID's
#: defaults 10, 3, 1 (KOALA_MOTOR_P/I/D). The error reply is the emulator's: libkoala names
#: '#' its error character (KOALA_RS232_MESSAGE_ERROR_CHAR) and no source shows the rest.
KOALA25 = Dialect(
    name="koala25", title="Koala 2.5", default_baud=115200, stop_bits=1, command_end=b"\r",
    reply_end=b"\r", speed_unit=math.pi * 0.0825 / 23400 / 0.010, max_units=490,
    pulses_per_turn=23400, pulse_length=math.pi * 0.0825 / 23400, axle_length=0.25,
    letters={"set_speeds": "D", "read_speeds": "E", "read_counters": "P", "set_counters": "I",
             "set_gains": "H", "version": "B", "sensors": "G", "battery": "V"},
    reply_fields={"A": 0, "C": 0, "D": 0, "E": 2, "F": 0, "G": 9, "H": 0, "I": 0, "J": 0, "K": 0,
                  "L": 0, "M": 30, "N": 30, "O": 2, "P": 2, "S": 0, "T": 2, "U": 2, "V": 4, "W": 0,
                  "Y": 4, "Z": 0},
    gain_max=65535, default_gains=(10, 3, 1), error_reply=b"#,Protocol error\r")

DIALECTS = {d.name: d for d in (KOALA, KOALA25)}
ROBOTS = tuple(DIALECTS)


def dialect(name) -> Dialect:
    """The `Dialect` named `name` ("koala" or "koala25"; a Dialect passes through), or a
    one-line ParameterError listing them."""
    if isinstance(name, Dialect):
        return name
    if not isinstance(name, str) or name not in DIALECTS:
        raise ParameterError(f"robot must be one of {', '.join(ROBOTS)}, got {name!r}")
    return DIALECTS[name]


class KoalaProtocolError(ParameterError):
    """The robot's link failed: a timeout, a reply that is not the one expected, garbage, or a
    stop that could not be verified. A ValueError (through ParameterError): a reply is input at
    the boundary, checked like a user's argument. `kind` says which: "timeout", "reply" (wrong
    or garbled reply), "link" (the port itself failed), "stop" (stop not verified), "protocol" (the robot speaks
    a protocol this driver does not). The message
    is one line and names what was expected and what came."""

    def __init__(self, message: str, *, kind: str = "reply"):
        super().__init__(message)
        self.kind = kind


# --------------------------------------------------------------------------- commands

def format_command(letter: str, *args: int) -> bytes:
    """``letter,arg1,arg2,...\\n`` as ASCII bytes. letter: one upper-case A-Z; args: integers.

    >>> format_command("D", 20, -20)
    b'D,20,-20\\n'
    >>> format_command("H")
    b'H\\n'
    """
    if not (isinstance(letter, str) and len(letter) == 1 and "A" <= letter <= "Z"):
        raise ParameterError(f"command letter must be one upper-case letter A-Z, got {letter!r}")
    for i, a in enumerate(args):
        if isinstance(a, bool) or not isinstance(a, int):
            raise ParameterError(f"argument {i + 1} of command {letter} must be an integer, got {a!r}")
    return (",".join([letter, *map(str, args)])).encode("ascii") + COMMAND_END


def set_speeds_command(left: int, right: int) -> bytes:
    """``D,l,r``: wheel speeds [units], each an integer in -127..127 (checked, not clipped)."""
    return format_command("D", check_units("left", left), check_units("right", right))


def set_counters_command(left: int, right: int) -> bytes:
    """``G,l,r``: position counters [pulses], each a signed 32-bit integer."""
    return format_command("G", check_counter("left", left), check_counter("right", right))


def parse_command(line: bytes, symbols: str = "") -> tuple[str, tuple[int, ...]]:
    """A received command line (terminator already stripped) -> (letter, integer args), for the
    emulator; `symbols`: characters besides A-Z that start a command (the Koala 2.5's ``?`` and
    ``&``). Raises KoalaProtocolError for anything else."""
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise KoalaProtocolError(f"command must be ASCII, got {line!r}") from None
    # as the robots' firmware does: spaces anywhere and one trailing comma (``D,0,0,``, as a
    # published Java client sends) are ignored
    parts = text.replace(" ", "").replace("\t", "").split(",")
    if len(parts) > 1 and parts[-1] == "":
        parts = parts[:-1]
    letter = parts[0]
    if not (len(letter) == 1 and ("A" <= letter <= "Z" or letter in symbols)):
        raise KoalaProtocolError(f"command must start with one upper-case letter, got {line!r}")
    try:
        args = tuple(int(p) for p in parts[1:])
    except ValueError:
        raise KoalaProtocolError(f"command arguments must be integers, got {line!r}") from None
    return letter, args


# --------------------------------------------------------------------------- replies

def format_reply(letter: str, *values) -> bytes:
    """The robot's answer to command `letter`: lower-case letter, fields, CR LF.

    >>> format_reply("H", 12, -3)
    b'h,12,-3\\r\\n'
    """
    return (",".join([letter.lower(), *map(str, values)])).encode("ascii") + REPLY_END


def parse_reply(command: bytes | str, reply: bytes, n_fields: int | None = None,
                dialect: Dialect | None = None) -> tuple[int, ...]:
    """Check `reply` against the `command` it answers and return its integer fields.

    The reply must be ASCII, end as the dialect ends replies (`KOALA`, the default: CR LF;
    `KOALA25`: CR), start with the command's letter in lower case, and carry `n_fields` integers
    (default: the dialect's `reply_fields` for the letter); a Koala 2.5 may put spaces around
    its fields (its manual's examples: ``p,5520, -4500 \r``). Anything else raises a
    KoalaProtocolError whose message shows the command, what was expected and what came.

    >>> parse_reply(b"H\\n", b"h,1024,-77\\r\\n")
    (1024, -77)
    """
    d = KOALA if dialect is None else dialect
    cmd = command.decode("ascii", "replace") if isinstance(command, bytes) else command
    cmd = cmd.strip()
    letter = cmd[:1]
    if n_fields is None:
        n_fields = d.reply_fields.get(letter, 0)
    end = d.reply_end
    end_text = end.decode().replace("\r", "\\r").replace("\n", "\\n")
    want = letter.lower() + "".join(",<int>" for _ in range(n_fields)) + end_text
    head = f"reply to {cmd!r}: expected '{want}'"
    if not reply:
        raise KoalaProtocolError(f"{head}, got nothing", kind="timeout")
    if not reply.endswith(end) or (end == b"\r" and reply.endswith(b"\n")):
        what = "CR LF" if end == b"\r\n" else "CR"
        raise KoalaProtocolError(f"{head}, got {reply!r} (no {what} at the end)")
    try:
        text = reply[:-len(end)].decode("ascii")
    except UnicodeDecodeError:
        raise KoalaProtocolError(f"{head}, got {reply!r} (not ASCII)") from None
    parts = text.split(",")
    if d is not KOALA:
        parts = [p.strip(" ") for p in parts]
    if parts[0] != letter.lower():
        raise KoalaProtocolError(f"{head}, got {reply!r} (wrong echo letter {parts[0]!r})")
    if len(parts) - 1 != n_fields:
        raise KoalaProtocolError(f"{head}, got {reply!r} ({len(parts) - 1} fields, not {n_fields})")
    try:
        values = tuple(int(p) for p in parts[1:])
    except ValueError:
        raise KoalaProtocolError(f"{head}, got {reply!r} (a field is not an integer)") from None
    if letter == d.letters["read_counters"]:
        lo, hi = -(2 ** (COUNTER_BITS - 1)), 2 ** (COUNTER_BITS - 1) - 1
        for v in values:
            if not lo <= v <= hi:
                raise KoalaProtocolError(f"{head}, got {reply!r} (counter {v} outside the signed "
                                         f"32-bit range [{lo}, {hi}])")
    return values


# --------------------------------------------------------------------------- version

def parse_version(reply: bytes) -> tuple[Dialect, tuple[str, str]]:
    """Which robot answered ``B``, and its version: (`KOALA`, (BIOS, protocol)) for a pre-2.5
    Koala's ``b,6.00,5.01\\r\\n`` (two dotted numbers, as K-Team's FAQ shows for its robots),
    (`KOALA25`, (version, revision)) for a Koala 2.5's ``b,A-02\\r`` (a letter, a dash, a
    number, CR alone: its manual's example; libkoala reads exactly these 7 bytes). Anything
    else is a one-line KoalaProtocolError (kind "protocol" when it is an answer to B in
    neither dialect, "timeout" when nothing came)."""
    head = ("reply to 'B' (firmware version): expected 'b,<BIOS>,<protocol>\\r\\n' (pre-2.5 Koala) "
            "or 'b,<letter>-<revision>\\r' (Koala 2.5)")
    if not reply:
        raise KoalaProtocolError(f"{head}, got nothing", kind="timeout")
    text = reply.decode("ascii", "replace")
    parts = text.rstrip("\r\n").split(",")

    def _number(p):
        try:
            float(p)
        except ValueError:
            return False
        return True

    if (reply.endswith(b"\r") and not reply.endswith(b"\n") and len(parts) == 2 and parts[0] == "b"
            and len(parts[1]) >= 3 and parts[1][0].isalpha() and parts[1][1] == "-" and parts[1][2:].isdigit()):
        return KOALA25, (parts[1][0], parts[1][2:])
    if reply.endswith(REPLY_END) and parts[0] == "b" and len(parts) == 3 and all(_number(p) for p in parts[1:]):
        return KOALA, (parts[1], parts[2])
    raise KoalaProtocolError(f"{head}, got {reply!r}: not a protocol this driver speaks", kind="protocol")


# --------------------------------------------------------------------------- units

def check_units(name: str, units, dialect: Dialect | None = None) -> int:
    """An integer speed command in -max_units..max_units [units] of the dialect (default
    `KOALA`: -127..127 of 4.5 mm/s), or a ParameterError naming `name`."""
    d = KOALA if dialect is None else dialect
    if isinstance(units, bool) or not isinstance(units, int):
        raise ParameterError(f"{name} speed must be an integer number of units "
                             f"({d.speed_unit * 1e3:.4g} mm/s), got {units!r}")
    if not -d.max_units <= units <= d.max_units:
        raise ParameterError(f"{name} speed must be in [-{d.max_units}, {d.max_units}] units, got {units}")
    return units


def check_counter(name: str, value) -> int:
    """A signed 32-bit counter value [pulses], or a ParameterError naming `name`."""
    lo, hi = -(2 ** (COUNTER_BITS - 1)), 2 ** (COUNTER_BITS - 1) - 1
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(f"{name} counter must be an integer in [{lo}, {hi}], got {value!r}")
    return value


def clip_units(units: int, max_units: int = MAX_UNITS) -> tuple[int, bool]:
    """(units clipped to -max_units..max_units (default 127), whether clipping happened)."""
    c = max(-max_units, min(max_units, int(units)))
    return c, c != units


def speed_to_units(speed: float, unit: float = SPEED_UNIT) -> int:
    """Rim speed [m/s] -> nearest whole speed unit of `unit` [m/s] (default the pre-2.5 Koala's
    4.5 mm/s; a `Dialect.speed_unit`), round half away from zero, NOT clipped. The same
    rounding as `ismc.models.layers.quantize_speed`."""
    if not math.isfinite(speed):
        raise ParameterError(f"speed must be a finite number [m/s], got {speed!r}")
    return int(math.copysign(math.floor(abs(speed) / unit + 0.5), speed))


def units_to_speed(units: int, unit: float = SPEED_UNIT) -> float:
    """Speed units of `unit` [m/s] (default 4.5 mm/s) -> rim speed [m/s]."""
    return units * unit


def pulses_to_distance(pulses: int, *, wheel_radius: float = EFFECTIVE_WHEEL_RADIUS,
                       ppr: int = PULSES_PER_TURN) -> float:
    """Counter pulses -> rim travel [m]: pulses * 2 pi R / ppr (0.045 mm per pulse on the Koala)."""
    return pulses * (2.0 * math.pi * wheel_radius / ppr)


def wrap_counter(value: int) -> int:
    """An integer reduced to a signed 32-bit counter value (two's complement wrap-around)."""
    half = 2 ** (COUNTER_BITS - 1)
    return (int(value) + half) % (2 * half) - half


def counter_delta(new: int, old: int) -> int:
    """Pulses travelled from counter value `old` to `new`, across a 32-bit wrap-around.
    Exact as long as a wheel moves less than 2^31 pulses (96 km) between two reads.

    >>> counter_delta(-2**31 + 5, 2**31 - 5)
    10
    """
    return wrap_counter(int(new) - int(old))


# --------------------------------------------------------------------------- timing

def check_baud(baud) -> int:
    """baud if it is one of `BAUD_RATES` (an int, not a bool), else a ParameterError listing them."""
    if isinstance(baud, bool) or not isinstance(baud, int) or baud not in BAUD_RATES:
        raise ParameterError(f"baud must be one of {', '.join(map(str, BAUD_RATES))}; got {baud!r}")
    return baud


def frame_time(n_chars: int, baud: int, bits: int = BITS_PER_CHAR) -> float:
    """Time [s] to transmit n_chars characters at `baud`, `bits` bit times each (default 11:
    8-N-2; the Koala 2.5's 8-N-1 is 10, `Dialect.bits_per_char`).

    >>> round(frame_time(20, 9600) * 1e3, 3)
    22.917
    """
    return n_chars * bits / check_baud(baud)


def exchange_time(command: bytes, reply: bytes, baud: int, bits: int = BITS_PER_CHAR) -> float:
    """Line time [s] of one command and its reply: the floor of what an exchange costs."""
    return frame_time(len(command) + len(reply), baud, bits)
