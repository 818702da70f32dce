"""`KoalaEmulator`: a pseudo-terminal that answers like a Koala, backed by `EmulatedPlant`.

    emu = KoalaEmulator("/tmp/koala", baud=9600, faults=[Fault("drop", 40)])
    emu.start()            # a thread; /tmp/koala is now a symlink to the pty's slave end
    ...                    # KoalaDriver("/tmp/koala") talks to it
    emu.stop()

Two robots: `robot="koala"` (default) answers the pre-2.5 Koala's command set
(`ismc.hardware.firmware.KoalaFirmware`, 8-N-2, replies ended by CR LF) on koala-speed's plant;
`robot="koala25"` the Koala 2.5's (`ismc.hardware.firmware25.Koala25Firmware`, 8-N-1, replies
ended by CR alone) on `ismc.hardware.robots.plant("koala25")`.

Timing. A pty moves bytes instantly, so the emulator charges the line time a real serial link
would take at `baud` (8-N-2, 11 bits per character, or the 2.5's 8-N-1, 10 bits,
`protocol.frame_time`): a command of n
characters is executed n * 11 / baud after its bytes arrive (when its last bit would have
arrived), and a reply of m characters is written m * 11 / baud after that. Between commands the
robot runs in real time: before each command the plant is advanced by the wall-clock time
(time.monotonic) elapsed since it was last advanced, and it is also advanced every 20 ms while
the line is idle.

Faults (`Fault`, commands counted from 1 as they arrive):
  drop:N       no reply to command N (it is executed);
  corrupt:N    the reply to command N is garbled (it is executed);
  delay:N:S    every reply from command N on comes S seconds later;
  silent:N     no reply to any command after the N-th (they are still executed: a broken
               robot-to-host line);
  lost:N       command N never reaches the robot: not executed, no reply (noise on the
               host-to-robot line; commands after it are counted from N + 1).

Unknown or malformed commands get the robot's error reply (``z,Protocol error`` on the
pre-2.5 Koala, ``#,Protocol error`` on the 2.5), which the driver reports as a wrong reply.
"""
from __future__ import annotations

import os
import select
import threading
import time
import tty
from dataclasses import dataclass

from ismc.errors import ParameterError, check_choice, check_int_range, check_nonnegative
from ismc.hardware import protocol as P
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.firmware import KoalaFirmware
from ismc.hardware.world import World

FAULT_KINDS = ("drop", "corrupt", "delay", "silent", "lost")
IDLE_STEP = 0.02  # [s] the plant is advanced at least this often while the line is idle
MAX_DELAY = 60.0  # [s] longest delay fault: a longer one would outlive any run's timeout


@dataclass(frozen=True, kw_only=True)
class Fault:
    """One injected fault: kind (drop | corrupt | delay | silent | lost), at = command number N >= 1
    (silent: N >= 0, silent:0 never answers), seconds = the added delay [s] (delay only, in
    (0, 60])."""

    kind: str
    at: int
    seconds: float = 0.0

    def __post_init__(self):
        check_choice("fault kind", self.kind, FAULT_KINDS)
        check_int_range("fault command number", self.at, 0 if self.kind == "silent" else 1, 10**9)
        check_nonnegative("fault delay", self.seconds)
        if self.kind == "delay" and not 0 < self.seconds <= MAX_DELAY:
            raise ParameterError(f"a delay fault needs seconds in (0, {MAX_DELAY:g}], got {self.seconds:g}")

    @classmethod
    def parse(cls, text: str) -> "Fault":
        """'drop:N', 'corrupt:N', 'silent:N', 'lost:N' or 'delay:N:SECONDS'."""
        if not isinstance(text, str):
            raise ParameterError(f"fault must be a string drop:N, corrupt:N, silent:N, lost:N or delay:N:SECONDS, "
                                 f"got {type(text).__name__}")
        parts = text.split(":")
        kind = parts[0]
        want = 3 if kind == "delay" else 2
        if kind not in FAULT_KINDS or len(parts) != want:
            raise ParameterError(f"fault must be drop:N, corrupt:N, silent:N, lost:N or delay:N:SECONDS, got {text!r}")
        try:
            at = int(parts[1])
            seconds = float(parts[2]) if kind == "delay" else 0.0
        except ValueError:
            raise ParameterError(f"fault must be drop:N, corrupt:N, silent:N, lost:N or delay:N:SECONDS "
                                 f"with N an integer and SECONDS a number, got {text!r}") from None
        return cls(kind=kind, at=at, seconds=seconds)


def corrupt(reply: bytes, end: bytes = P.REPLY_END) -> bytes:
    """A garbled reply, as line noise makes them: a wrong first byte, one non-ASCII byte, the
    separators mangled; still ended by `end` (the dialect's reply end, default CR LF), so the
    host sees garbage rather than silence."""
    body = reply[:-len(end)]
    return b"#" + body[1:].replace(b",", b"\xb7") + b"\xff" + end


class KoalaEmulator:
    """A Koala on a pseudo-terminal, running in a thread.

    Parameters
    ----------
    link : str or None
        Path of a symlink to create to the pty's slave end (removed by `stop`); None: no link,
        use `port`.
    baud : int or None
        The line rate whose bit time is modelled; None (default): the robot's (9600 for the
        pre-2.5 Koala, 115200 for the Koala 2.5).
    robot : "koala" or "koala25"
        Which generation it is (default "koala"), `protocol.DIALECTS`.
    faults : sequence of Fault
    plant : EmulatedPlant, optional
        The physics; default `EmulatedPlant(robots.plant(robot))` (koala-lab with its speed
        loop; for the 2.5, with the 2.5's wheels, encoders, units and PID).
    world : World, optional
        What the proximity and light sensors see; default an empty floor.
    battery : float
        Battery voltage [V] the robot reports (``M,0``); `set_battery` changes it while running.
    """

    def __init__(self, link: str | None = None, *, baud: int | None = None, robot: str = "koala",
                 faults=(), plant: EmulatedPlant | None = None, world: World | None = None,
                 battery: float = 12.0):
        self.dialect = P.dialect(robot)
        self.robot = self.dialect.name
        self.baud = self.dialect.default_baud if baud is None else P.check_baud(baud)
        self.link = None if link is None else os.fspath(link)
        self.faults = tuple(faults)
        for f in self.faults:
            if not isinstance(f, Fault):
                raise ParameterError(f"faults must be Fault objects, got {type(f).__name__}")
        if plant is None:
            from ismc.hardware.robots import plant as robot_plant
            plant = EmulatedPlant(robot_plant(self.robot))
        self.plant = plant
        if self.dialect is P.KOALA25:
            from ismc.hardware.firmware25 import Koala25Firmware
            self.firmware = Koala25Firmware(self.plant, world, battery)
        else:
            self.firmware = KoalaFirmware(self.plant, world, battery)
        self.lock = threading.Lock()
        self.commands = 0                     # commands received so far
        self.log: list[tuple[float, bytes, bytes]] = []  # (t received, command, reply written)
        self.error: str | None = None  # why the thread died, if it did
        self._thread = None
        self._stop = threading.Event()
        self._master = self._slave = None
        self.port = None

    # ---------------------------------------------------------------- life cycle
    def start(self) -> "KoalaEmulator":
        """Open the pty, create the link, start the thread. Returns self."""
        if self._thread is not None:
            raise ParameterError("this emulator is already started")
        if self.link is not None and (os.path.lexists(self.link)):
            if not os.path.islink(self.link):
                raise ParameterError(f"link {self.link!r} exists and is not a symlink: choose another path")
            os.unlink(self.link)  # a stale link from an earlier emulator
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: bytes pass as sent
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        if self.link is not None:
            os.symlink(self.port, self.link)
            self.port = self.link
        self._last_advance = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="koala-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread, close the pty, remove the link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None
        if self.link is not None and os.path.islink(self.link):
            os.unlink(self.link)

    def __enter__(self) -> "KoalaEmulator":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def serve_forever(self) -> None:
        """Start if needed and serve until interrupted (the caller handles SIGINT/SIGTERM)."""
        if self._thread is None:
            self.start()
        try:
            while self._thread.is_alive():
                self._thread.join(0.5)
        finally:
            self.stop()
        if self.error is not None:
            raise RuntimeError(f"the emulator's thread failed: {self.error}")

    # ---------------------------------------------------------------- inspection
    def state(self) -> dict:
        """A consistent snapshot: held set-point, measured speeds, counters (left, right), true
        pose, commands received, the last motion command taken (D, C or P line, or None), the
        speed PID's gains, the battery voltage [V] — advanced to now."""
        fw = self.firmware
        with self.lock:
            self._advance_to(time.monotonic())
            return {"set_point": fw.set_point, "speeds": self.plant.speeds(),
                    "counters": self.plant.counters(), "pose": self.plant.pose(),
                    "commands": self.commands, "last_motion": fw.last_motion,
                    "gains": self.plant.speed_gains(), "battery": fw.battery}

    def set_battery(self, volts: float) -> None:
        """Change the battery voltage [V] the robot reports from now on."""
        with self.lock:
            self.firmware.set_battery(volts)

    def wait_stopped(self, timeout: float = 3.0) -> dict | None:
        """The first `state` snapshot, within timeout [s], whose set-point is (0, 0) and whose
        measured speeds read (0, 0); None if there is none (a snapshot is truthy).

        Check a stop on the snapshot itself, not on a second `state()`: after ``D,0,0`` the
        firmware PID's sum still holds the duty it had while driving and bleeds it out over a
        few seconds (the wheels creep about 2 mm), so a later tick may measure one pulse."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            s = self.state()
            if s["set_point"] == (0, 0) and s["speeds"] == (0, 0):
                return s
            time.sleep(0.02)
        return None

    # ---------------------------------------------------------------- the thread
    def _advance_to(self, now: float) -> None:
        dt = now - self._last_advance
        if dt > 0:
            self.plant.advance(dt)
            self._last_advance = now

    def _run(self) -> None:
        try:
            self._loop()
        except Exception as exc:  # noqa: BLE001 - kept for the owner, never a thread traceback
            if not self._stop.is_set():
                self.error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"

    def _loop(self) -> None:
        buf = b""
        master = self._master
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master], [], [], IDLE_STEP)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            if not ready:
                with self.lock:
                    self._advance_to(now)
                continue
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                continue
            except OSError:  # EIO: no process has the slave open (it stays open here, so rare)
                time.sleep(IDLE_STEP)
                continue
            buf += data
            while True:
                cut = [i for i in (buf.find(b"\n"), buf.find(b"\r")) if i >= 0]
                if not cut:
                    break
                i = min(cut)
                line, buf = buf[:i], buf[i + 1:]
                if line:
                    self._serve(line, now)
                if self._stop.is_set():
                    return

    def _serve(self, line: bytes, t_rx: float) -> None:
        # the last bit of the command arrives one frame time after the bytes were handed over
        bits = self.dialect.bits_per_char
        _sleep_until(t_rx + P.frame_time(len(line) + 1, self.baud, bits))
        with self.lock:
            self.commands += 1
            n = self.commands
            self._advance_to(time.monotonic())
            if any(f.kind == "lost" and n == f.at for f in self.faults):
                self.log.append((t_rx, line, b""))
                return
            reply = self._execute(line)
        for f in self.faults:
            if (f.kind == "drop" and n == f.at) or (f.kind == "silent" and n > f.at):
                self.log.append((t_rx, line, b""))
                return
        delay = sum(f.seconds for f in self.faults if f.kind == "delay" and n >= f.at)
        if any(f.kind == "corrupt" and n == f.at for f in self.faults):
            reply = corrupt(reply, self.dialect.reply_end)
        _sleep_until(time.monotonic() + delay + P.frame_time(len(reply), self.baud, bits))
        fd = self._master
        if fd is None:  # stopped meanwhile
            return
        try:
            os.write(fd, reply)
        except OSError:
            return
        self.log.append((t_rx, line, reply))

    def _execute(self, line: bytes) -> bytes:
        """Carry out one command (lock held) and return the reply."""
        return self.firmware.execute(line)


def _sleep_until(t: float) -> None:
    dt = t - time.monotonic()
    if dt > 0:
        time.sleep(dt)
