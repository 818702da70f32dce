"""The emulator against what software nobody here wrote sends to a Koala.

The command sequences below are protocol facts taken from published clients that ran on real
pre-2.5 Koalas (named in docs/hardware.md): a ROS 1 C++ node, a ROS 2 Python node, a Java client
(the trailing comma), and K-Team's own first diagnostic ("type B"). Each reply is parsed here the
way that client parses it, through a real pseudo-terminal. A test also compiles K-Team's C
library and its koala_test when their sources are given (ISMC_KTEAM_KOALA_SRC), else skips
saying so: fetched code is never committed."""
from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from ismc.hardware import protocol as P
from ismc.hardware.emulator import KoalaEmulator
from ismc.hardware.firmware import KoalaFirmware
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.world import World


def _raw(emu_port, commands, *, end=b"\r\n"):
    """Write each command to the pty and read its reply line, as the clients do."""
    import serial
    out = []
    with serial.serial_for_url(emu_port, baudrate=38400, stopbits=serial.STOPBITS_TWO, timeout=1.0) as s:
        for c in commands:
            s.write(c)
            out.append(s.read_until(end))
    return out


@pytest.fixture(scope="module")
def emulator():
    emu = KoalaEmulator(baud=38400, world=World(walls=[(0.25, -1.0, 0.25, 1.0)])).start()
    yield emu
    emu.stop()


# the ROS 2 Python node's timer tick (N, O, E, H, M,0) and its configuration calls
ROS2 = [b"N\n", b"O\n", b"E\n", b"H\n", b"M,0\n", b"A,1000,800,100\n", b"F,400,0,0\n", b"G,0,0\n",
        b"I,0\n", b"D,10,-10\n", b"D,0,0\n"]
# the ROS 1 C++ node: G at start, M,0..M,5 every status tick, N, J with four values, C, P
ROS1 = [b"G,0,0\n", *(b"M,%d\n" % i for i in range(6)), b"N\n", b"H\n", b"E\n", b"J,40,2,40,2\n",
        b"C,100,100\n", b"P,0,0\n", b"D,0,0\n"]


def test_the_ros2_node_sequence_parses_as_the_node_parses_it(emulator):
    replies = dict(zip(ROS2, _raw(emulator.port, ROS2)))
    for cmd, r in replies.items():
        assert r.endswith(b"\r\n") and r[:1] == cmd[:1].lower(), (cmd, r)
    # readProximitySensors / readLightSensors: split(','), int() of fields 1..16
    for c in (b"N\n", b"O\n"):
        fields = replies[c].decode().split(",")
        values = [int(fields[i]) for i in range(1, 17)]
        assert len(fields) == 17 and all(0 <= v <= 1023 for v in values)
    prox = [int(v) for v in replies[b"N\n"].decode().split(",")[1:]]
    assert prox[0] > 0 and max(prox[4:13]) == 0   # the wall 9 cm ahead of the rim, nothing behind
    # readWheelSpeed: strip, split, float(fields 1, 2); readStatus: float(field 1) * mV
    e = replies[b"E\n"].decode().strip().split(",")
    assert (float(e[1]), float(e[2])) == (0.0, 0.0)
    volts = float(replies[b"M,0\n"].decode().strip().split(",")[1]) * 0.020
    assert volts == pytest.approx(12.0)
    # configureSpeedPID compares the line (without its end) with 'a'
    assert replies[b"A,1000,800,100\n"].strip() == b"a" and emulator.state()["gains"] == (1000, 800, 100)


def test_the_ros1_node_sequence_parses_as_the_node_parses_it(emulator):
    replies = _raw(emulator.port, ROS1)
    status = [int(r.decode().split(",")[1]) for r in replies[1:7]]   # atoi after the first comma
    assert status[0] * 20 / 1000 == pytest.approx(12.0)              # battery [V], 20 mV a count
    assert all(v >= 0 for v in status)
    assert len(replies[7].decode().split(",")) == 17                 # N: the letter + 16 values
    for cmd, r in zip(ROS1, replies):
        assert r[:1] == cmd[:1].lower() and r.endswith(b"\r\n"), (cmd, r)


def test_k_teams_first_diagnostic_and_a_java_clients_trailing_comma(emulator):
    b, d, d2, bad, q = _raw(emulator.port, [b"B\r", b"D,0,0,\n", b"D, 0 ,0\n", b"D,1\n", b"Q\n"])
    # libkorebot-style clients read the version into a 16-byte buffer: the reply must fit
    assert b == b"b,6.00,5.01\r\n" and len(b) <= 16
    assert P.parse_version(b) == (P.KOALA, ("6.00", "5.01"))
    assert d == d2 == b"d\r\n"
    # errors are short, no Python repr, and fit K-Team's 32-byte buffers
    assert bad == q == P.ERROR_REPLY and len(P.ERROR_REPLY) <= 32


def test_every_error_reply_is_the_short_one():
    fw = KoalaFirmware(EmulatedPlant())
    for line in (b"x", b"D,1,a", b"\xff\xfe", b"D,1,2,3", b"A,-1,0,0", b"M,9", b"L,5,1", b"L,0,3",
                 b"I,16", b"S", b"Y", b"Z", b"D,99999999999,0"):
        assert fw.execute(line) == P.ERROR_REPLY, line


def test_a_gains_are_used_by_the_emulated_firmware_and_kept():
    """A with Kp = 0 leaves the firmware PID with only its integral term: the wheels come up to
    speed far more slowly than with the default gains; the gains stay until reset."""
    reached = {}
    for gains in ((1000, 800, 100), (0, 50, 0)):
        plant = EmulatedPlant()
        fw = KoalaFirmware(plant)
        assert fw.execute(b"A,%d,%d,%d" % gains) == b"a\r\n"
        fw.execute(b"D,40,40")
        plant.advance(0.3)
        reached[gains] = plant.speeds()[0]
        assert plant.speed_gains() == gains
    assert reached[(1000, 800, 100)] >= 35 and reached[(0, 50, 0)] < 20, reached


def test_position_mode_moves_to_the_target_and_k_reports_it():
    plant = EmulatedPlant()
    fw = KoalaFirmware(plant)
    assert fw.execute(b"J,40,2,40,2") == b"j\r\n" and fw.execute(b"C,1500,-1500") == b"c\r\n"
    plant.advance(0.2)
    k = fw.execute(b"K").decode().strip().split(",")
    assert k[2] == "1" and k[4] == "1"            # position mode on both wheels
    plant.advance(4.0)
    left, right = plant.counters()
    assert abs(left - 1500) < 60 and abs(right + 1500) < 60
    assert max(abs(s) for s in plant.speeds()) <= 40


KTEAM_SRC = os.environ.get("ISMC_KTEAM_KOALA_SRC")


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler (gcc) on this machine")
@pytest.mark.skipif(not KTEAM_SRC or not (Path(KTEAM_SRC) / "koala.c").exists(),
                    reason="K-Team's pre-2.5 Koala C library (koala.c, koala_test.c) not given: set "
                           "ISMC_KTEAM_KOALA_SRC to its source directory (see docs/hardware.md)")
def test_k_teams_koala_test_runs_unchanged_against_the_emulator(tmp_path):
    src = Path(KTEAM_SRC)
    exe = tmp_path / "koala_test"
    subprocess.run(["gcc", "-O0", "-w", "-I", str(src), "-o", str(exe), str(src / "koala.c"),
                    str(src / "koala_test.c"), "-lm"], check=True, capture_output=True)
    with KoalaEmulator(baud=38400) as emu:
        proc = subprocess.run([str(exe), emu.port], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert emu.state()["commands"] > 0
