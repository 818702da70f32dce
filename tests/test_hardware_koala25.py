"""The Koala 2.5 dialect: its units and framing against K-Team's numbers, the emulated
firmware's replies parsed as K-Team's libkoala parses them, through a real pty at 8-N-1, and
(when libkoala's sources are given) a C client compiled against libkoala's own parsing code.

Facts checked here, with their sources (docs/hardware.md): the Koala 2.5 User Manual 1.3
("Serial communication protocol": letters, replies, units, 115200 8N1, answers ended by CR)
and libkoala (koala_robot.c, koala_robot.h: KOALA_PULSE_TO_MM = pi 82.5 / 23400 mm,
KOALA_TIME_BTWN = 10 ms, KOALA_US_SENSORS_NUMBER = 9, the version read as exactly 7 bytes)."""
from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from ismc.hardware import protocol as P
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.emulator import KoalaEmulator
from ismc.hardware.robots import plant as robot_plant
from ismc.hardware.world import World

K = P.KOALA25


# --------------------------------------------------------------------------- units and framing

def test_units_are_libkoalas_and_agree_with_the_manual():
    # libkoala: KOALA_PULSE_TO_MM = M_PI * 82.5 / 23400, KOALA_SPEED_TO_MM_S = that / 0.010 s
    assert K.pulse_length == pytest.approx(math.pi * 82.5e-3 / 23400, rel=1e-15)
    assert K.speed_unit * 1e3 == pytest.approx(1.10761, abs=1e-5)
    # the manual: "an order of 100 will drive the motor to a speed of 110mm/s" (rounded), and
    # "a position of 1000 will correspond to 11mm"
    assert 100 * K.speed_unit == pytest.approx(0.110, rel=0.01)
    assert 1000 * K.pulse_length == pytest.approx(0.011, rel=0.01)
    assert K.wheel_radius == pytest.approx(0.04125, rel=1e-12)          # 82.5-mm wheel
    assert K.max_units * K.speed_unit == pytest.approx(0.55, rel=0.02)  # "approximately 490 (=550mm/s)"
    assert (K.default_baud, K.stop_bits, K.bits_per_char) == (115200, 1, 10)
    assert P.frame_time(10, 115200, K.bits_per_char) == pytest.approx(100 / 115200)


def test_commands_end_in_cr_and_replies_parse_as_the_manual_prints_them():
    assert K.command("D", 100, -100) == b"D,100,-100\r" and K.command("P") == b"P\r"
    # the manual's examples carry spaces around fields: "p,5520, -4500 \r", "o, 150,-100 \r"
    assert P.parse_reply(b"P\r", b"p,5520, -4500 \r", dialect=K) == (5520, -4500)
    assert P.parse_reply(b"O\r", b"o, 150,-100 \r", dialect=K) == (150, -100)
    assert P.parse_reply(b"G\r", b"g,50,60,180,250,200,1000,2000,0,0\r", dialect=K) == (
        50, 60, 180, 250, 200, 1000, 2000, 0, 0)
    with pytest.raises(P.KoalaProtocolError, match=r"expected 'e,<int>,<int>\\r', got b'e,1,2\\r\\n' \(no CR at the end\)"):
        P.parse_reply(b"E\r", b"e,1,2\r\n", dialect=K)
    with pytest.raises(P.KoalaProtocolError, match=r"counter 4294967296 outside the signed 32-bit range"):
        P.parse_reply(b"P\r", b"p,4294967296,0\r", dialect=K)
    assert P.parse_version(b"b,A-02\r") == (K, ("A", "02"))
    assert P.parse_version(b"b,6.00,5.01\r\n") == (P.KOALA, ("6.00", "5.01"))
    for bad in (b"b,A-02\r\n", b"b,A02\r", b"z,Protocol error\r\n"):
        with pytest.raises(P.KoalaProtocolError, match="not a protocol this driver speaks"):
            P.parse_version(bad)


def test_the_emulated_2_5_drives_100_units_at_110_mm_per_s():
    """D,100,100 for 2 s on the 2.5's model: E reads 100 pulses per 10 ms, the counters move
    100 a tick, and the body 2 s x 110.8 mm/s (less the start-up)."""
    plant = EmulatedPlant(robot_plant("koala25"))
    plant.set_speed_command(100, 100)
    plant.advance(1.0)
    c0, x0 = plant.counters(), plant.pose()[0]
    plant.advance(1.0)
    c1, x1 = plant.counters(), plant.pose()[0]
    assert plant.speeds() in {(100, 100), (99, 100), (100, 99), (101, 100), (100, 101)}
    assert [c1[i] - c0[i] for i in range(2)] == pytest.approx([10000, 10000], abs=30)
    assert x1 - x0 == pytest.approx(1.0 * 100 * K.speed_unit, rel=0.005)
    plant.set_speed_command(0, 0)
    plant.advance(0.15)
    assert plant.speeds() == (0, 0)   # the 2.5's "abrupt" loop (ismc.hardware.robots)


# --------------------------------------------------------------------------- the firmware on a pty

def _raw(port, commands):
    """Write each command and read its reply up to its CR, at 115200 8-N-1 as libkoala opens
    the line, and check nothing is left behind (libkoala reads line by line)."""
    import serial
    out = []
    with serial.serial_for_url(port, baudrate=115200, stopbits=serial.STOPBITS_ONE, timeout=1.0) as s:
        for c in commands:
            s.write(c)
            out.append(s.read_until(b"\r").decode("ascii"))
            time.sleep(0.002)
            assert s.in_waiting == 0, (c, s.read(s.in_waiting))
    return out


def _sscanf_ints(reply, n):
    """libkoala's sscanf("%*c,%d,%d...") or process_param (strtok on ',' + sscanf("%d"))."""
    fields = reply.rstrip("\r").split(",")[1:]
    assert len(fields) >= n, reply
    return [int(f) for f in fields[:n]]


@pytest.fixture(scope="module")
def emu25():
    emu = KoalaEmulator(robot="koala25", world=World(walls=[(0.66, -1.0, 0.66, 1.0)])).start()
    yield emu
    emu.stop()


def test_every_reply_is_what_libkoala_parses(emu25):
    cmds = [b"B\r", b"A,0\r", b"C,511,0\r", b"H,10,3,1\r", b"J,5,1,10,200,10,10\r", b"I,0,0\r",
            b"E\r", b"P\r", b"G\r", b"M\r", b"N\r", b"O\r", b"V\r", b"T\r", b"U\r", b"Y\r", b"Q\r",
            b"?\r", b"&\r", b"S,0,0,0,0,0\r", b"X,$PMTK000*32\r", b"D,0,0\r", b"L,0,0\r"]
    r = dict(zip(cmds, _raw(emu25.port, cmds)))
    # koala_get_firmware_version_revision reads exactly 7 bytes: b,A-02\r
    assert r[b"B\r"] == "b,A-02\r" and len(r[b"B\r"]) == 7
    for c in (b"A,0\r", b"C,511,0\r", b"H,10,3,1\r", b"J,5,1,10,200,10,10\r", b"I,0,0\r", b"S,0,0,0,0,0\r",
              b"X,$PMTK000*32\r", b"D,0,0\r", b"L,0,0\r"):
        assert r[c] == c[:1].decode().lower() + "\r", (c, r[c])
    assert _sscanf_ints(r[b"E\r"], 2) == [0, 0] and _sscanf_ints(r[b"P\r"], 2) == [0, 0]
    us = _sscanf_ints(r[b"G\r"], 9)        # KOALA_US_SENSORS_NUMBER
    # the wall 0.66 m ahead, the front sensor 0.16 m out on the rim: 50 cm; behind: nothing
    assert us[3] == 50 and us[7] == us[8] == 1000 and all(v == 1000 or 25 <= v <= 250 for v in us)
    accel = _sscanf_ints(r[b"M\r"], 30)    # KOALA_ACCEL_VALUES_NUMBER, 1 g = 16384 (KOALA_ACCEL_G)
    assert accel[:3] == [0, 0, 16384]
    assert _sscanf_ints(r[b"N\r"], 30)[:3] == [0, 0, 0]        # at rest: no yaw rate
    assert _sscanf_ints(r[b"V\r"], 4)[:2] == [0, 120]          # Li-ION, 12.0 V in 0.1 V
    assert _sscanf_ints(r[b"Y\r"], 4)[:2] == [0, 0] or _sscanf_ints(r[b"Y\r"], 4)[:2] == [1, 1]
    assert _sscanf_ints(r[b"U\r"], 2) == [0, 0] and len(_sscanf_ints(r[b"T\r"], 2)) == 2
    # koala_gps_data's sscanf: %*c,%c,%d,%lf,%c,%lf,%c,%d:%d:%d,%d.%d.%d,%lf,%d (14 fields)
    assert re.fullmatch(r"q,[AV],\d+,[\d.]+,[NS],[\d.]+,[EW],\d+:\d+:\d+,\d+\.\d+\.\d+,[\d.]+,-?\d+\r", r[b"Q\r"])
    assert r[b"?\r"] == "!,0\r"                                # koala_scan_i2c: nb_devices 0
    assert re.fullmatch(r"@,-?\d+,-?\d+,-?\d+\r", r[b"&\r"])


def test_what_is_not_emulated_gets_the_short_error_reply(emu25):
    bad = [b"A,1\r", b"R,118,0,10\r", b"W,89,10,1\r", b"D,1\r", b"D,40000,0\r", b"J,1,1,1,1,1,31\r",
           b"L,3000,0\r", b"\xff\r", b"d\r"]
    for c, reply in zip(bad, _raw(emu25.port, bad)):
        assert reply == "#,Protocol error\r", (c, reply)   # libkoala's error character '#'


def test_h_gains_drive_the_emulated_loop_and_f_moves_to_a_target():
    with KoalaEmulator(robot="koala25") as emu:
        _raw(emu.port, [b"H,30,6,2\r"])
        assert emu.state()["gains"] == (30.0, 6.0, 2.0)
        # F: a trapezoid of J's ramp to 20000 pulses (221.5 mm) on both wheels, then Y on target
        _raw(emu.port, [b"J,5,1,10,150,10,10\r", b"I,0,0\r", b"F,20000,20000\r"])
        end = time.monotonic() + 6.0
        while time.monotonic() < end:
            y = _sscanf_ints(_raw(emu.port, [b"Y\r"])[0], 4)
            if y[2:] == [1, 1]:
                break
            time.sleep(0.05)
        assert y[0] == 3 and y[2:] == [1, 1], y                # position control, on target
        p = _sscanf_ints(_raw(emu.port, [b"P\r"])[0], 2)
        assert all(abs(v - 20000) <= 60 for v in p), p
        assert emu.state()["pose"][0] == pytest.approx(20000 * K.pulse_length, abs=0.003)
        # K: speed 100 through J's ramp (5 units every 2 ticks: 100 units in 0.4 s)
        _raw(emu.port, [b"K,100,100\r"])
        time.sleep(0.2)
        mid = _sscanf_ints(_raw(emu.port, [b"E\r"])[0], 2)
        time.sleep(0.5)
        full = _sscanf_ints(_raw(emu.port, [b"E\r"])[0], 2)
        assert 20 < min(mid) < 90 and all(abs(v - 100) <= 3 for v in full), (mid, full)
        # I during a position move stops the motors (the manual's "I")
        _raw(emu.port, [b"F,90000,90000\r"])
        time.sleep(0.3)
        _raw(emu.port, [b"I,0,0\r"])
        assert emu.wait_stopped(2.0)
        # Z: a reset restores the manual's default gains
        _raw(emu.port, [b"Z\r"])
        assert emu.state()["gains"] == (10.0, 3.0, 1.0)


# --------------------------------------------------------------------------- libkoala itself

LIBKOALA = os.environ.get("ISMC_KTEAM_LIBKOALA_SRC")
_LIB_FILES = ("koala.h", "koala_robot.c", "koala_robot.h", "koala_serial.c", "koala_serial.h", "koala_init.h",
              "koala_utils.h")

#: our own client (not K-Team's code): it opens the pty with libkoala's koala_rs232_open and
#: calls libkoala's functions, whose parsing of every reply is K-Team's.
CLIENT = r"""
#include <stdio.h>
#include <unistd.h>
#include "koala.h"
extern koala_rs232_t *koala_rs232;
int main(int argc, char **argv) {
  char version = 0, revision = 0, valid_sat, lat_car, long_car;
  int l, r, us[KOALA_US_SENSORS_NUMBER], acc[KOALA_ACCEL_VALUES_NUMBER], gyro[KOALA_GYRO_VALUES_NUMBER];
  int bt, bv, bc, cc, io, in, a0, a1, ls, rs, lp, rp, mag[3], nb, addr[128], sat, alt;
  double lat, lon, speed; struct tm tm;
  if ((koala_rs232 = koala_rs232_open(argv[1], B115200)) == NULL) return 10;
  int b = koala_get_firmware_version_revision(&version, &revision);
  printf("B %d %c %d\n", b, version, revision);
  printf("A %d\n", koala_configure_auto_monitoring_mode(KOALA_AUTOM_NONE));
  printf("C %d\n", koala_configure_us_io(KOALA_US_ALL, 0));
  printf("H %d\n", koala_configure_pid(KOALA_MOTOR_P, KOALA_MOTOR_I, KOALA_MOTOR_D));
  printf("J %d\n", koala_set_speed_profile(KOALA_MOTOR_ACC_INC, KOALA_MOTOR_ACC_DIV, KOALA_MOTOR_MIN_SPACC,
                                           KOALA_MOTOR_CST_SPEED, KOALA_MOTOR_POS_MARGIN, KOALA_MOTOR_MAX_CURRENT));
  printf("I %d\n", koala_set_position_encoders(0, 0));
  printf("D %d\n", koala_set_motor_speed(100, 100));
  usleep(600000);
  int e = koala_read_motor_speed(&l, &r); printf("E %d %d %d\n", e, l, r);
  e = koala_read_motor_position(&l, &r); printf("P %d %d %d\n", e, l, r);
  e = koala_read_us_sensors(us); printf("G %d", e); for (int i = 0; i < 9; i++) printf(" %d", us[i]); printf("\n");
  e = koala_read_accelerometer(acc); printf("M %d %d %d %d\n", e, acc[0], acc[1], acc[2]);
  e = koala_read_gyroscope(gyro); printf("N %d %d %d %d\n", e, gyro[0], gyro[1], gyro[2]);
  e = koala_read_motor_current(&l, &r); printf("O %d %d %d\n", e, l, r);
  e = koala_get_battery_data(&bt, &bv, &bc, &cc); printf("V %d %d %d %d %d\n", e, bt, bv, bc, cc);
  e = koala_read_io(&io, &in); printf("T %d %d %d\n", e, io, in);
  e = koala_read_ad(&a0, &a1); printf("U %d %d %d\n", e, a0, a1);
  e = koala_get_motor_status(&ls, &rs, &lp, &rp); printf("Y %d %d %d %d %d\n", e, ls, rs, lp, rp);
  e = koala_read_magnetometer(mag); printf("& %d %d %d %d\n", e, mag[0], mag[1], mag[2]);
  e = koala_gps_data(&valid_sat, &sat, &lat, &lat_car, &lon, &long_car, &tm, &speed, &alt);
  printf("Q %d %c %d\n", e, valid_sat, sat);
  e = koala_scan_i2c(&nb, addr); printf("? %d %d\n", e, nb);
  printf("K %d\n", koala_set_motor_speed_accel(50, 50));
  printf("S %d\n", koala_set_pwr_io_output(0, 0, 0, 0, 0));
  printf("X %d\n", koala_send_gps_cmd("$PMTK000*32"));
  printf("L %d\n", koala_set_motor_speed_open_loop(0, 0));
  printf("F %d\n", koala_set_motor_target_position(1000, 1000));
  printf("D0 %d\n", koala_set_motor_speed(0, 0));
  for (int i = 0; i < 100; i++) {   /* as a careful client stops: E until both read 0 */
    e = koala_read_motor_speed(&l, &r);
    if (e == 0 && l == 0 && r == 0) break;
    usleep(20000);
  }
  printf("E0 %d %d %d\n", e, l, r);
  koala_rs232_close(koala_rs232);
  return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler (gcc) on this machine")
@pytest.mark.skipif(not LIBKOALA or not all((Path(LIBKOALA) / f).exists() for f in _LIB_FILES),
                    reason="K-Team's libkoala sources (koala_robot.c, koala_serial.c and their headers) not "
                           "given: set ISMC_KTEAM_LIBKOALA_SRC to its src directory (see docs/hardware.md)")
def test_libkoalas_own_parsing_accepts_every_reply_of_the_emulated_2_5(tmp_path):
    src = Path(LIBKOALA)
    (tmp_path / "client.c").write_text(CLIENT)
    exe = tmp_path / "client"
    subprocess.run(["gcc", "-O0", "-w", "-I", str(src), "-o", str(exe), str(tmp_path / "client.c"),
                    str(src / "koala_robot.c"), str(src / "koala_serial.c"), "-lm"], check=True, capture_output=True)
    world = World(walls=[(0.9, -1.0, 0.9, 1.0)])
    with KoalaEmulator(robot="koala25", world=world) as emu:
        proc = subprocess.run([str(exe), emu.port], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        out = {line.split()[0]: line.split()[1:] for line in proc.stdout.splitlines()}
        assert emu.wait_stopped(2.0)
    assert out["B"] == ["0", "A", "2"]                 # version 'A', revision 2, return code 0
    for k in ("A", "C", "H", "J", "I", "D", "K", "S", "X", "L", "F", "D0"):
        assert out[k] == ["0"], (k, out[k])
    for k in ("E", "P", "G", "M", "N", "O", "V", "T", "U", "Y", "&", "Q", "?"):
        assert out[k][0] == "0", (k, out[k])           # every read returned success
    assert all(abs(int(v) - 100) <= 2 for v in out["E"][1:])             # 100 pulses / 10 ms
    assert all(4000 <= int(v) <= 6000 for v in out["P"][1:])             # ~0.55 s at 100
    assert out["V"][1:3] == ["0", "120"] and out["M"][1:] == ["0", "0", "16384"]
    assert out["Q"][1:] == ["V", "0"] and out["?"][1:] == ["0"]
    assert out["E0"] == ["0", "0", "0"]
    assert emu.state()["gains"] == (10.0, 3.0, 1.0)


def test_identify_port_finds_a_koala_25_and_measures_its_lag(tmp_path, capsys):
    """`ismc identify --port` on an emulated 2.5 (no --baud: 115200 8-N-1) whose loop is a
    first-order lag of tau = 30 ms taken at its 10-ms ticks: T = tau + the D command's line
    time at 115200 8-N-1 + the wait for the next tick (5 ms on average, under 10), + 3 ms of
    real-time jitter, as the pre-2.5 test in test_identify.py; the ramps are in the 2.5's
    units (1.108 mm/s), the counters read with P."""
    import dataclasses

    from ismc.cli import main as ismc_main
    from ismc.control.identify import Identification

    base = robot_plant("koala25")
    lag = dataclasses.replace(base, speed_interface=dataclasses.replace(base.speed_interface, loop="lag",
                                                                          lag_time=0.03))
    with KoalaEmulator(robot="koala25", plant=EmulatedPlant(lag)) as emu:
        out_file = tmp_path / "lead.json"
        try:
            code = ismc_main(["identify", "--port", emu.port, "--robot", "koala25", "--out", str(out_file)])
        except SystemExit as exc:
            code = exc.code
        assert code == 0, capsys.readouterr().err
        assert emu.wait_stopped()
        sent = [c for _, c, _ in emu.log]
        assert sent[0] == b"B" and b"P" in sent and b"H" not in sent
        peak = max(abs(int(c.split(b",")[1])) for c in sent if c.startswith(b"D,"))
    ident = Identification.load(out_file)
    line = P.frame_time(len(K.command("D", 300, 300)), 115200, K.bits_per_char)
    assert 0.03 + line <= ident.ramp_lag <= 0.03 + line + 0.010 + 0.003, ident
    assert 300 <= peak <= 310   # the default 0.34 m/s peak in units of 1.108 mm/s: 307
