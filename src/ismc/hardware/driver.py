"""`KoalaDriver`: typed calls to a K-Team Koala over a serial line (pyserial).

    with KoalaDriver("/dev/ttyUSB0", baud=9600) as robot:   # or a pty path, or socket://host:port
        robot.reset_counters()
        robot.set_speeds(10, 10)                             # 45 mm/s on both wheels
        left, right = robot.read_counters()
    # leaving the block sent D,0,0 and read back E until both speeds were 0

At connect the driver asks the firmware version (``B``) and learns from the answer which of
the two dialects the robot speaks (`protocol.KOALA`, the pre-2.5 Koala; `protocol.KOALA25`,
the Koala 2.5): every later call uses that dialect's letters, framing and units. A robot named
with `robot=` that answers as the other one is refused in one line, and so is an answer in
neither dialect.

    with KoalaDriver("/dev/ttyUSB0", robot="koala25") as robot:   # 115200 8-N-1, its default
        robot.set_speeds(100, 100)                                 # 100 x 1.108 mm/s

Every exchange writes one command and reads one reply line before `timeout` [s]; a missing,
late or malformed reply raises `KoalaProtocolError` (one line, saying what was expected and
what came). Bytes found waiting before a command (a late reply to an earlier one) are
discarded and kept in the transcript, so they can never be taken for the new reply.
"""
from __future__ import annotations

import time
import warnings

from ismc.errors import ParameterError, check_positive
from ismc.hardware import protocol as P
from ismc.hardware.protocol import KoalaProtocolError

BATTERY_UNIT = 0.020    # [V] per count of M,0 (a published ROS node's reading of the channel)
BATTERY25_UNIT = 0.1    # [V] per count of the Koala 2.5's V reply's voltage (its manual, "V")
KOALA_BAUD = 9600       # the rate a pre-2.5 Koala is tried at when none is given


class KoalaDriver:
    """A Koala on the serial port `port` (any pyserial URL), in the dialect it answers ``B`` in.
    After connect, `dialect` is the robot's `protocol.Dialect`, `baud` the line's rate and
    `version` its answer to ``B``.

    Parameters
    ----------
    port : str
        Device (``/dev/ttyS0``, ``/dev/ttyUSB0``), pty path, or pyserial URL (``socket://h:p``).
    baud : int or None
        One of `protocol.BAUD_RATES`; it must be the robot's. None (default): the robot's
        (`koala_baud` for a pre-2.5 Koala, 115200 for a Koala 2.5); with robot None too, the
        Koala 2.5's 115200 8-N-1 is tried first, then `koala_baud` 8-N-2.
    robot : "koala", "koala25" or None
        The dialect the robot must speak; None (default): whichever it answers ``B`` in.
    timeout : float
        Longest wait for a complete reply [s] (default 0.25 s: five line times of the longest
        reply at 9600 baud).
    transcript : bool
        Keep every exchange in `self.transcript` as (t [s, time.monotonic], sent, received,
        seconds the exchange took); stale bytes discarded before a command appear with sent b"".
    stop_timeout : float
        How long `stop` waits for the read-back speeds to reach 0 [s].
    check_version : bool
        Ask ``B`` at connect (default True); the answer is kept in `self.version`. False needs
        `robot` (the dialect cannot be learnt then).
    koala_baud : int
        The pre-2.5 Koala's rate when `baud` is None (default 9600, its factory setting).

    Examples
    --------
    Against the emulator on a pseudo-terminal (`ismc.hardware.emulator`), as on a robot:

    >>> import time
    >>> from ismc.hardware.emulator import KoalaEmulator
    >>> with KoalaEmulator(baud=38400) as emu, KoalaDriver(emu.port, baud=38400) as robot:
    ...     robot.reset_counters()
    ...     robot.set_speeds(10, 10)            # (left, right) units of 4.5 mm/s: 45 mm/s
    ...     time.sleep(0.2)
    ...     moved = min(robot.read_counters()) > 0
    ...     stopped = robot.stop()              # D,0,0 then E until both speeds read 0
    >>> moved, stopped, robot.dialect.name
    (True, (0, 0), 'koala')
    """

    def __init__(self, port: str, *, baud: int | None = None, robot: str | None = None,
                 timeout: float = 0.25, transcript: bool = False, stop_timeout: float = 2.0,
                 check_version: bool = True, koala_baud: int = KOALA_BAUD):
        import serial  # pyserial

        want = None if robot is None else P.dialect(robot)
        if baud is not None:
            P.check_baud(baud)
        P.check_baud(koala_baud)
        self.timeout = check_positive("timeout", timeout)
        self.stop_timeout = check_positive("stop_timeout", stop_timeout)
        if not check_version and want is None:
            raise ParameterError("check_version=False needs robot ('koala' or 'koala25'): "
                                 "without B the dialect cannot be learnt")
        if baud is not None:
            tries = ((baud, want or (P.KOALA25 if baud == 115200 else P.KOALA)),)
        elif want is not None:
            tries = ((koala_baud if want is P.KOALA else want.default_baud, want),)
        else:
            tries = ((P.KOALA25.default_baud, P.KOALA25), (koala_baud, P.KOALA))
        self.port = port
        self.transcript: list[tuple[float, bytes, bytes, float]] | None = [] if transcript else None
        self._serial = serial
        self._serial_error = serial.SerialException
        self.dialect = tries[0][1]
        self.baud = tries[0][0]
        try:
            self._ser = serial.serial_for_url(port, baudrate=self.baud, bytesize=serial.EIGHTBITS,
                                              parity=serial.PARITY_NONE, stopbits=self._stop_bits(self.dialect),
                                              timeout=self.timeout, write_timeout=self.timeout)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise KoalaProtocolError(f"cannot open port {port!r}: {_one_line(exc)}", kind="link") from None
        self.version = None
        if not check_version:
            return
        try:
            self._connect(tries, want)
        except BaseException:
            self._ser.close()
            raise

    def _stop_bits(self, d: P.Dialect):
        return self._serial.STOPBITS_TWO if d.stop_bits == 2 else self._serial.STOPBITS_ONE

    def _connect(self, tries, want) -> None:
        """Ask B at each (baud, framing) of `tries` until an answer in a dialect comes; keep
        that dialect (refused if `want` is another), its framing, and the version."""
        errors = []
        for n, (baud, d) in enumerate(tries):
            try:
                self._ser.baudrate = baud
                self._ser.stopbits = self._stop_bits(d)
            except (self._serial_error, ValueError, OSError) as exc:
                raise KoalaProtocolError(f"cannot set {baud} baud on {self.port!r}: {_one_line(exc)}",
                                         kind="link") from None
            if n:  # end whatever the last try's bytes left in the robot's line buffer
                try:
                    self._ser.write(d.command_end)
                    time.sleep(min(self.timeout, 0.05))
                    self._ser.reset_input_buffer()
                except (self._serial_error, OSError) as exc:
                    raise KoalaProtocolError(f"serial link failed: {_one_line(exc)}", kind="link") from None
            try:
                got, version = self._read_version(d)
            except KoalaProtocolError as exc:
                if exc.kind == "link" or len(tries) == 1:
                    raise
                errors.append(f"at {baud} baud: {exc}")
                continue
            if want is not None and got is not want:
                raise KoalaProtocolError(f"the robot on {self.port!r} answered B as a {got.title} "
                                         f"({got.name}), not the {want.title} asked for (robot "
                                         f"{want.name!r}); give robot {got.name!r} or none to use "
                                         "what it answers", kind="protocol")
            self.dialect, self.baud, self.version = got, baud, version
            if got.stop_bits != d.stop_bits:
                self._ser.stopbits = self._stop_bits(got)
            return
        raise KoalaProtocolError("no Koala answered B in either dialect: " + "; ".join(errors),
                                 kind="timeout" if all("got nothing" in e for e in errors) else "protocol")

    def _read_version(self, d: P.Dialect) -> tuple[P.Dialect, tuple[str, str]]:
        """``B`` ended as `d` ends commands, read to the first CR (both dialects end their
        replies with it), then an LF if one follows within a few character times:
        `protocol.parse_version` judges what came."""
        command = d.command("B")
        t0 = time.monotonic()
        try:
            self._ser.reset_input_buffer()
            self._ser.write(command)
            reply = self._ser.read_until(b"\r")
            if reply.endswith(b"\r"):
                self._ser.timeout = max(0.02, P.frame_time(8, self._ser.baudrate, d.bits_per_char))
                try:
                    reply += self._ser.read(1)
                finally:
                    self._ser.timeout = self.timeout
        except (self._serial_error, OSError) as exc:
            raise KoalaProtocolError(f"serial link failed on 'B': {_one_line(exc)}", kind="link") from None
        self._log(t0, command, reply, time.monotonic() - t0)
        if not reply:
            raise KoalaProtocolError(f"serial timeout: no reply to 'B' (firmware version) within "
                                     f"{self.timeout:g} s (got nothing)", kind="timeout")
        return P.parse_version(reply)

    # ---------------------------------------------------------------- plumbing
    def close(self) -> None:
        """Close the serial port (the robot keeps its last command: `stop` first)."""
        self._ser.close()

    def __enter__(self) -> "KoalaDriver":
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.stop()
        finally:
            self.close()

    def command(self, letter: str, *args: int) -> bytes:
        """The command `letter,args` framed in this robot's dialect."""
        return self.dialect.command(letter, *args)

    def exchange(self, command: bytes, n_fields: int | None = None) -> tuple[int, ...]:
        """Send `command` (bytes ended as the dialect ends commands) and return the reply's
        integer fields."""
        end = self.dialect.reply_end
        t0 = time.monotonic()
        try:
            waiting = self._ser.in_waiting
            if waiting:
                stale = self._ser.read(waiting)
                self._log(t0, b"", stale, 0.0)
            self._ser.write(command)
            reply = self._ser.read_until(end)
        except (self._serial_error, OSError) as exc:
            raise KoalaProtocolError(f"serial link failed on {command.strip().decode()!r}: "
                                     f"{_one_line(exc)}", kind="link") from None
        dt = time.monotonic() - t0
        self._log(t0, command, reply, dt)
        if not reply.endswith(end) and dt >= self.timeout:
            got = f"only {reply!r}" if reply else "nothing"
            raise KoalaProtocolError(f"serial timeout: no complete reply to "
                                     f"{command.strip().decode()!r} within {self.timeout:g} s "
                                     f"(got {got})", kind="timeout")
        return P.parse_reply(command, reply, n_fields, self.dialect)

    def _log(self, t, sent, received, seconds) -> None:
        if self.transcript is not None:
            self.transcript.append((t, sent, received, seconds))

    def _letter(self, role: str) -> str:
        return self.dialect.letters[role]

    # ---------------------------------------------------------------- typed calls
    def set_speeds(self, left: int, right: int) -> None:
        """``D,l,r``: wheel speed set-points [units of the dialect: 4.5 mm/s on a pre-2.5
        Koala, 1.108 mm/s on a Koala 2.5]. Integers beyond the dialect's limit (127, 490) are
        clipped to it with a warning; anything but an integer is a ParameterError."""
        d = self.dialect
        lr = []
        for name, u in (("left", left), ("right", right)):
            if isinstance(u, bool) or not isinstance(u, int):
                P.check_units(name, u, d)  # raises: not an integer
            c, clipped = P.clip_units(u, d.max_units)
            if clipped:
                warnings.warn(f"{name} speed {u} units is outside [-{d.max_units}, {d.max_units}]: "
                              f"clipped to {c}", stacklevel=2)
            lr.append(c)
        self.exchange(self.command(self._letter("set_speeds"), *lr))

    def read_speeds(self) -> tuple[int, int]:
        """``E``: (left, right) speeds the robot measures [units]."""
        return self.exchange(self.command(self._letter("read_speeds")))

    def set_speed_gains(self, kp: int, ki: int, kd: int) -> None:
        """The on-board speed PID's gains (integers 0..65535), kept by the robot until it is
        reset: ``A,Kp,Ki,Kd`` on a pre-2.5 Koala, ``H,Kp,Ki,Kd`` on a Koala 2.5."""
        hi = self.dialect.gain_max
        for name, g in (("kp", kp), ("ki", ki), ("kd", kd)):
            if isinstance(g, bool) or not isinstance(g, int) or not 0 <= g <= hi:
                raise ParameterError(f"speed PID gain {name} must be an integer in [0, {hi}], got {g!r}")
        self.exchange(self.command(self._letter("set_gains"), kp, ki, kd))

    def read_proximity(self) -> tuple[int, ...]:
        """``N`` (pre-2.5 Koala): the 16 infra-red proximity readings (10-bit, larger = nearer)."""
        if self.dialect is not P.KOALA:
            raise ParameterError(f"a {self.dialect.title} has no infra-red proximity sensors: "
                                 "read_distances reads its ultrasonic ones")
        return self.exchange(self.command("N"))

    def read_distances(self) -> tuple[int, ...]:
        """``G`` (Koala 2.5): the 9 ultrasonic sensors, left rear first: 0 an obstacle nearer
        than 25 cm, 25..250 its distance [cm], 1000 nothing seen, 2000 sensor disabled."""
        if self.dialect is not P.KOALA25:
            raise ParameterError(f"a {self.dialect.title} has no ultrasonic sensors: read_proximity "
                                 "reads its infra-red ones")
        return self.exchange(self.command("G"))

    def read_battery(self) -> float:
        """The battery voltage [V]: ``M,0`` (20 mV a count) on a pre-2.5 Koala, the second
        field of ``V`` (0.1 V a count) on a Koala 2.5."""
        if self.dialect is P.KOALA25:
            return self.exchange(self.command("V"))[1] * BATTERY25_UNIT
        return self.exchange(self.command("M", 0))[0] * BATTERY_UNIT

    def read_counters(self) -> tuple[int, int]:
        """(left, right) position counters [pulses], signed 32-bit: ``H`` on a pre-2.5 Koala
        (0.045 mm a pulse), ``P`` on a Koala 2.5 (0.011 mm)."""
        return self.exchange(self.command(self._letter("read_counters")))

    def set_counters(self, left: int, right: int) -> None:
        """Set the position counters [pulses]: ``G,l,r`` (pre-2.5), ``I,l,r`` (Koala 2.5)."""
        self.exchange(self.command(self._letter("set_counters"), P.check_counter("left", left),
                                   P.check_counter("right", right)))

    def reset_counters(self) -> None:
        """The counters to 0, 0."""
        self.set_counters(0, 0)

    def stop(self) -> tuple[int, int]:
        """``D,0,0``, then ``E`` until both speeds read 0; returns the last speeds read (0, 0).

        D,0,0 is sent up to three times if its acknowledgement fails. Raises KoalaProtocolError
        (kind "stop") if the stop cannot be verified within `stop_timeout`; its message says
        whether D,0,0 was acknowledged."""
        acked, last_err = False, None
        for _ in range(3):
            try:
                self.exchange(self.command("D", 0, 0))
                acked = True
                break
            except KoalaProtocolError as exc:
                last_err = exc
        deadline = time.monotonic() + self.stop_timeout
        speeds = None
        while True:
            try:
                speeds = self.read_speeds()
                if speeds == (0, 0):
                    return speeds
            except KoalaProtocolError as exc:
                last_err = exc
            if time.monotonic() > deadline:
                break
            time.sleep(0.02)
        sent = "D,0,0 acknowledged" if acked else "D,0,0 sent but not acknowledged"
        why = (f"speeds still read {speeds} after {self.stop_timeout:g} s" if speeds is not None
               else f"no valid E reply ({last_err})")
        raise KoalaProtocolError(f"robot stop NOT verified: {sent}, {why}", kind="stop")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
