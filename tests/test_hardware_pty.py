"""The whole chain on real pseudo-terminals: KoalaDriver <-> pty <-> KoalaEmulator (a thread in
this process) <-> EmulatedPlant, the drive loop in-process and as `ismc drive` subprocesses.

Wall time: about 60 s, 20 of them the real-time figure-eight segment (marked `realtime`: it
runs in `make test`)."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import statistics
import subprocess
import sys
import time

import numpy as np
import pytest

from ismc.cli import main as ismc_main
from ismc.errors import ParameterError
from ismc.hardware import protocol as P
from ismc.hardware.drive import DriveConfig, run_drive
from ismc.hardware.driver import KoalaDriver
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.emulator import Fault, KoalaEmulator
from ismc.hardware.protocol import KoalaProtocolError
from ismc.hardware.world import World

TS = 0.05
ROBOTS = ("koala", "koala25")
BAUD = {"koala": 38400, "koala25": 115200}   # the pre-2.5 Koala's fast rate, the 2.5's only one


@pytest.fixture
def emulator(request):
    """A started emulator (pre-2.5 Koala at 38400 baud unless told); parametrize indirectly
    with a dict of its options (robot, baud, faults, plant)."""
    opts = getattr(request, "param", {})
    robot = opts.get("robot", "koala")
    emu = KoalaEmulator(baud=opts.get("baud", BAUD[robot]), robot=robot, faults=opts.get("faults", ()),
                        plant=opts.get("plant")).start()
    yield emu
    emu.stop()


def both(**opts):
    """indirect parameters of the `emulator` fixture: the same options on both dialects."""
    return pytest.mark.parametrize("emulator", [dict(opts, robot=r) for r in ROBOTS], indirect=True, ids=ROBOTS)


def _ends(emu):
    """(counter-reading letter, the reply end as parse_reply shows it) of the emulator's dialect."""
    d = emu.dialect
    return d.letters["read_counters"], d.reply_end.decode().replace("\r", "\\r").replace("\n", "\\n")


def _ismc(*args, **kw):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "ismc.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


# --------------------------------------------------------------------------- driver round trips

def test_round_trips_units_and_counter_wrap(emulator, tmp_path):
    link = str(tmp_path / "koala")
    os.symlink(emulator.port, link)  # any path pyserial can open: here a symlink to the pty
    with KoalaDriver(link, baud=38400, transcript=True) as robot:
        robot.reset_counters()
        assert robot.read_counters() == (0, 0)
        assert robot.read_speeds() == (0, 0)
        # counters near the top and bottom of the 32-bit range, then drive +60 / -60 units
        start = (2**31 - 500, -2**31 + 500)
        robot.set_counters(*start)
        robot.set_speeds(60, -60)
        time.sleep(0.6)
        left, right = robot.read_counters()
        assert left < 0 and right > 0                      # both wrapped
        dl, dr = P.counter_delta(left, start[0]), P.counter_delta(right, start[1])
        assert 2800 < dl < 4500 and -4500 < dr < -2800     # ~ 60 pulses per 10 ms for >= 0.6 s
        sl, sr = robot.read_speeds()
        assert abs(sl - 60) <= 2 and abs(sr + 60) <= 2     # the on-board loop holds the set-point
        # a spin in place: the emulated robot turned clockwise by about (dl - dr) * pulse / axle
        theta = emulator.state()["pose"][2]
        assert theta < 0
        with pytest.warns(UserWarning, match="left speed 200 units is outside .* clipped to 127"):
            robot.set_speeds(200, -5)
        assert emulator.state()["set_point"] == (127, -5)
        with pytest.raises(ParameterError, match="right speed must be an integer number of units"):
            robot.set_speeds(1, 2.5)
        sent = [s for _, s, _, _ in robot.transcript]
        assert sent[:4] == [b"B\n", b"G,0,0\n", b"H\n", b"E\n"]  # the version first, at connect
        assert all(r.endswith(b"\r\n") and dt > 0 for _, s, r, dt in robot.transcript if s)
    assert emulator.wait_stopped()  # leaving the block stopped the robot, verified by read-back
    assert robot.transcript[-1][1:3] == (b"E\n", b"e,0,0\r\n")


def test_an_unknown_command_is_a_clear_error(emulator):
    with KoalaDriver(emulator.port, baud=38400) as robot:
        with pytest.raises(KoalaProtocolError, match=r"reply to 'X': expected 'x\\r\\n', got b'z,Protocol error\\r\\n'"):
            robot.exchange(P.format_command("X"))
        robot.read_counters()  # the link is still in step


def test_cannot_open_a_missing_port():
    with pytest.raises(KoalaProtocolError, match="cannot open port '/nonexistent/koala'") as info:
        KoalaDriver("/nonexistent/koala")
    assert info.value.kind == "link"


@pytest.mark.parametrize("baud", [9600, 38400])
def test_exchange_time_is_the_line_time(baud):
    """One H + one D costs its 8-N-2 line time plus a little OS overhead. With the longest
    replies (7-digit negative counters, 3-digit negative speeds: 38 characters) 9600 baud costs
    the 43.5 ms of the notes' "about 44 ms", and 38400 baud a quarter of it.

    No wall-clock bound fixed in advance (a busy machine only adds time): the line time is
    computed from what went over the wire (the transcript) and must fit the sample (TS at 9600
    baud, TS / 4 at 38400); every measured exchange takes at least its line time (the emulator
    paces the line); and the best of the 15 takes less than twice its line time, i.e. the driver
    adds no wait of its own as long as one line time (measured overhead 0.7-1.5 ms, against
    10.9 ms of line at 38400 baud): to fail on load alone, all 15 exchanges would each have to
    be delayed by more than their line time."""
    with KoalaEmulator(baud=baud) as emu, KoalaDriver(emu.port, baud=baud, transcript=True) as robot:
        robot.set_counters(-1234567, -1234567)
        robot.set_speeds(-100, -100)
        costs, lines = [], []
        for _ in range(15):
            n0 = len(robot.transcript)
            t0 = time.monotonic()
            robot.read_counters()
            robot.set_speeds(-100, -100)
            costs.append(time.monotonic() - t0)
            lines.append(sum(P.exchange_time(s, r, baud) for _, s, r, _ in robot.transcript[n0:]))
            time.sleep(0.02)
        costs, lines = np.array(costs), np.array(lines)
        line = statistics.median(lines)
        print(f"\n{baud} baud: D + H line time {line * 1e3:.2f} ms, measured median "
              f"{statistics.median(costs) * 1e3:.2f} ms, min {costs.min() * 1e3:.2f} ms, max {costs.max() * 1e3:.2f} ms")
        assert line == pytest.approx(38 * 11 / baud, rel=0.03)
        assert line < (TS if baud == 9600 else TS / 4)   # the exchange fits the sample
        assert np.all(costs >= lines)                      # the line is paced: no exchange is faster
        best = int(np.argmin(costs - lines))
        assert costs[best] < 2.0 * lines[best]             # no wait of the driver's own


# --------------------------------------------------------------------------- faults, in-process

def _run(emu, *, t_end=3.0, stop_timeout=2.0, **cfg):
    # no robot named: the driver learns the dialect from the emulator's answer to B
    robot = KoalaDriver(emu.port, baud=emu.baud, timeout=0.25, transcript=True,
                        stop_timeout=stop_timeout)
    assert robot.dialect is emu.dialect
    try:
        return run_drive(robot, DriveConfig(controller="pid", t_end=t_end, robot=emu.robot, **cfg))  # it stops the robot
    finally:
        robot.close()


def _moving_then_stopped(emu, run):
    assert run.samples_done >= 5  # it was driving when the fault came
    assert emu.wait_stopped(), emu.state()


@both(faults=[Fault(kind="drop", at=21)])
def test_dropped_reply_times_out_and_stops(emulator):
    run = _run(emulator)
    assert (run.status, run.exit_code) == ("timeout", 1)
    read, _ = _ends(emulator)
    assert run.message == f"serial timeout: no complete reply to '{read}' within 0.25 s (got nothing)"
    assert run.stop == "robot stopped: D,0,0 sent, speeds read back 0, 0"
    _moving_then_stopped(emulator, run)


@both(faults=[Fault(kind="corrupt", at=22)])
def test_corrupted_reply_stops(emulator):
    run = _run(emulator)
    assert (run.status, run.exit_code) == ("reply", 1)
    _, end = _ends(emulator)
    assert run.message.startswith("reply to 'D,") and f"expected 'd{end}', got b'#" in run.message
    assert run.stop.startswith("robot stopped")
    _moving_then_stopped(emulator, run)


@both(faults=[Fault(kind="delay", at=21, seconds=0.06)])
def test_delayed_replies_exhaust_the_miss_budget_and_stop(emulator):
    run = _run(emulator, miss_budget=3)
    assert (run.status, run.exit_code) == ("missed-deadlines", 1)
    assert run.message.startswith("4 missed deadlines exceed the budget of 3 (--miss-budget)")
    assert len(run.timing["missed"]) == 4
    assert all(m["late_s"] > 0 for m in run.timing["missed"])
    assert run.stop.startswith("robot stopped")  # slow replies, but within the timeout
    _moving_then_stopped(emulator, run)


@both(faults=[Fault(kind="silent", at=21)])
def test_silent_link_stops_the_robot_but_says_it_could_not_verify(emulator):
    run = _run(emulator, stop_timeout=0.3)
    assert (run.status, run.exit_code) == ("timeout", 1)
    assert run.message.startswith("serial timeout: no complete reply to 'D,")  # command 22
    # the robot still hears the host: D,0,0 is obeyed, only the read-back is impossible
    assert run.stop.startswith("robot stop NOT verified: D,0,0 sent but not acknowledged, no valid E reply")
    _moving_then_stopped(emulator, run)


_WEAK = dataclasses.replace(DriveConfig().plant_model(), actuator=dataclasses.replace(
    DriveConfig().plant_model().actuator, torque_limit=0.02))  # below the 0.03 N m Coulomb friction: stuck


@pytest.mark.parametrize("emulator", [{"plant": EmulatedPlant(_WEAK)}], indirect=True)
def test_tracking_error_above_the_bound_stops(emulator):
    run = _run(emulator, max_error=0.95)
    assert (run.status, run.exit_code) == ("tracking-error", 1)
    assert "exceeds the bound 0.95 m (--max-error)" in run.message
    assert emulator.wait_stopped()


@pytest.mark.parametrize("emulator", [{"baud": 9600}], indirect=True)
def test_a_short_run_at_9600_baud_fits_the_period(emulator):
    run = _run(emulator, t_end=2.0)
    assert run.status == "ok" and run.samples_done == 40
    t = run.timing
    line = t["line_time_s"]
    assert 0.025 < line < 0.045  # 26-32 characters with this run's short numbers
    assert line <= t["exchange_s"]["median"] < line + 0.008 < TS
    assert emulator.wait_stopped()


@pytest.mark.parametrize("emulator", [{"baud": 9600}], indirect=True)
def test_sensor_reads_that_cannot_fit_the_period_are_refused_before_the_robot_moves(emulator):
    """At 9600 baud the proximity and battery reads beside H and D need at least 73 ms of line
    time (every reply field one digit: 11 bits a character) in a 50-ms period: refused at the
    start through the API, no motion command sent; without them the run is the one above."""
    with pytest.raises(ParameterError, match=r"^at 9600 baud a sample that reads N \(--stop-proximity\) and "
                       r"M \(--min-battery\) needs at least 73 ms of line time \(21 ms of them H and D\)"):
        _run(emulator, t_end=1.0, stop_proximity=600, min_battery=10.0)
    assert emulator.state()["last_motion"] is None
    assert not [c for _, c, _ in emulator.log if c[:1] in b"CDP"]  # no motion command reached the robot


# --------------------------------------------------------------------------- the command line

def _cli(capsys, *args):
    try:
        code = ismc_main(list(args))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_drive_refuses_bad_input_with_exit_2_before_opening_the_port(capsys):
    port = "/nonexistent/koala"  # never opened: each error comes first
    code, out, err = _cli(capsys, "drive", "--port", port, "--controller", "ismc", "--period", "20")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert ("reference eight is infeasible for the Koala: peak wheel speed 0.703 m/s > 0.4 m/s; "
            "refusing to start") in err
    code, _, err = _cli(capsys, "drive", "--port", port, "--controller", "pid", "--t-end", "1.01")
    assert code == 2 and "t_end = 1.01 must be a whole number (>= 1) of ts = 0.05" in err
    code, _, err = _cli(capsys, "drive", "--port", port, "--controller", "pid", "--baud", "9601")
    assert code == 2 and "invalid choice: 9601" in err
    code, _, err = _cli(capsys, "drive", "--port", port, "--controller", "pid", "--t-end", "1")
    assert code == 2 and err.count("\n") == 1 and "cannot open port '/nonexistent/koala'" in err
    code, _, err = _cli(capsys, "koala-emulator", "--link", "/tmp/x", "--fault", "melt:3")
    assert code == 2 and "fault must be drop:N, corrupt:N, silent:N, lost:N or delay:N:SECONDS" in err


@pytest.mark.parametrize("emulator", [{"faults": [Fault(kind="silent", at=0)]}], indirect=True)
def test_drive_says_when_the_robot_does_not_answer(emulator, capsys):
    code, _, err = _cli(capsys, "drive", "--port", emulator.port, "--baud", "38400",
                        "--controller", "pid", "--t-end", "1", "--timeout", "0.1")
    assert code == 1 and err.count("\n") == 1
    assert err.startswith(f"ismc drive: the robot does not answer on {emulator.port} at 38400 baud: serial timeout")


def test_emulator_command_creates_the_link_and_ends_on_sigterm(tmp_path):
    link = tmp_path / "koala"
    proc = _ismc("koala-emulator", "--link", str(link), "--baud", "38400", "--fault", "lost:3")
    try:
        end = time.monotonic() + 60
        while not link.exists() and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        with KoalaDriver(str(link), baud=38400, timeout=0.25) as robot:   # B is command 1
            assert robot.read_counters() == (0, 0)                        # 2
            with pytest.raises(KoalaProtocolError, match=r"^serial timeout: no complete reply to 'D,10,10'"):
                robot.set_speeds(10, 10)                                  # 3, lost on the way
            robot.set_speeds(10, 10)                                      # 4
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, err
    assert f"koala emulator: {link} -> /dev/pts/" in out and "faults lost:3" in out
    assert "stopped after 6 commands" in out   # the stop's D,0,0 and its E read-back
    assert not link.exists()


@pytest.mark.parametrize("sig,code,word,controller", [(signal.SIGINT, 130, "interrupted", "ismc"),
                                                      (signal.SIGTERM, 143, "terminated", "pid")])
def test_a_signal_to_drive_leaves_the_robot_stopped(emulator, sig, code, word, controller):
    proc = _ismc("drive", "--port", emulator.port, "--baud", "38400", "--controller", controller,
                 "--t-end", "60")
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and proc.poll() is None:
            s = emulator.state()
            if s["commands"] > 30 and s["speeds"] != (0, 0):
                break
            time.sleep(0.05)
        assert proc.poll() is None and emulator.state()["speeds"] != (0, 0)  # driving
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == code, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"ismc drive: stopped by {word}: ")
    assert err.rstrip().endswith("robot stopped: D,0,0 sent, speeds read back 0, 0")
    assert emulator.wait_stopped(timeout=0.5)


# --------------------------------------------------------------------------- real time vs simulate

@pytest.mark.realtime
def test_real_time_figure_eight_matches_simulate(emulator, tmp_path):
    """20 s of the eight with the PID at 38400 baud through `ismc drive`, against `simulate` of
    the same run on the same plant (koala-speed) with the command latency the
    run measured. Tolerances, and why:

    - RMS of the measured error over t in [10, 20] s within 2 mm of the simulation's. Measured
      over 3 runs: 0.1-0.3 mm. The simulation alone moves by 1.1 mm (10.5-11.6 mm) when its
      latency changes by a fraction of a millisecond: the quantized loop amplifies any timing
      change to the mm level, so no tolerance much tighter than that can hold.
    - RMS over the whole 20 s (the 0.9-m initial transient) within 1.5 %: measured 0.6-0.8 %.
    - the two error histories within 15 mm of each other at every sample after 10 s: measured
      2.0-8.6 mm.
    The PID rather than the ISMC: in speed-command mode the paper-tuned ISMC swings its wheel
    commands by ~20 units per sample even in simulation, and this sensitivity grows with it
    (30 mm pointwise in one run), which would force a tolerance loose enough to hide real bugs."""
    from ismc.control.linearization import output
    from ismc.io.store import load_result
    from ismc.simulation.simulate import simulate

    out = tmp_path / "run"
    proc = _ismc("drive", "--port", emulator.port, "--baud", "38400", "--controller", "pid",
                 "--t-end", "20", "--out", str(out))
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "400/400 samples" in stdout and "robot stopped: D,0,0 sent, speeds read back 0, 0" in stdout
    assert emulator.wait_stopped(timeout=0.5)
    res = load_result(out)
    timing = json.loads((out / "timing.json").read_text())
    drive = json.loads((out / "drive.json").read_text())
    assert res.status == "ok" and res.samples_done == 400 and drive["exit_code"] == 0
    assert np.all(np.isnan(res.state))  # a real robot's true state is unknown
    # at 38400 baud the exchange fits the period with room to spare
    assert timing["exchange_s"]["median"] < 0.4 * TS and len(timing["missed"]) <= 2
    lat = timing["latency_s"]["median"]
    assert 0.005 < lat < 0.02
    cfg = res.config
    cfg = cfg.replace(plant=dataclasses.replace(cfg.plant, link=dataclasses.replace(
        cfg.plant.link, command_latency=lat)))
    sim = simulate(cfg)
    m = sim.measurement
    e_sim = np.stack(output(m[:, 0], m[:, 1], m[:, 2], cfg.controller.lookahead), -1) - sim.reference
    n_d, n_s = np.hypot(*res.error.T), np.hypot(*e_sim.T)
    late = res.t >= 10.0
    rms = lambda a: float(np.sqrt(np.mean(a * a)))  # noqa: E731
    print(f"\nlatency {lat * 1e3:.2f} ms; RMS [10, 20] s drive {rms(n_d[late]) * 1e3:.2f} mm, simulate "
          f"{rms(n_s[late]) * 1e3:.2f} mm; whole run {rms(n_d) * 1e3:.1f} vs {rms(n_s) * 1e3:.1f} mm; "
          f"pointwise after 10 s {np.max(np.hypot(*(res.error - e_sim)[late].T)) * 1e3:.2f} mm")
    assert abs(rms(n_d[late]) - rms(n_s[late])) < 0.002
    assert rms(n_d) == pytest.approx(rms(n_s), rel=0.015)
    assert np.max(np.hypot(*(res.error - e_sim)[late].T)) < 0.015


# --------------------------------------------------------------------------- the safe stop, every way out

def _last_motion_is_stop(emu):
    """The last motion command the emulated robot took is D,0,0 and it reads back 0, 0 (on one
    snapshot: a second read could see the wheels' creep after the stop, `wait_stopped`)."""
    s = emu.wait_stopped()
    assert s, emu.state()
    assert s["last_motion"] == b"D,0,0" and s["speeds"] == (0, 0)
    motion = [c for _, c, _ in emu.log if c[:1] in (b"CDP" if emu.robot == "koala" else b"DFKL")]
    assert motion[-1] == b"D,0,0"


@both()
def test_stop_after_a_normal_end(emulator):
    run = _run(emulator, t_end=1.0)
    assert run.status == "ok" and run.samples_done == 20
    _last_motion_is_stop(emulator)


def test_stop_after_an_exception_inside_the_with_block(emulator):
    with pytest.raises(ZeroDivisionError):
        with KoalaDriver(emulator.port, baud=38400) as robot:
            robot.set_speeds(30, 30)
            time.sleep(0.2)
            assert emulator.state()["speeds"] != (0, 0)
            1 / 0
    _last_motion_is_stop(emulator)


@both(faults=[Fault(kind="drop", at=15)])
def test_stop_after_a_timeout(emulator):
    run = _run(emulator)
    assert run.status == "timeout"
    _last_motion_is_stop(emulator)


@both(faults=[Fault(kind="corrupt", at=16)])
def test_stop_after_a_link_error(emulator):
    run = _run(emulator)
    assert run.status == "reply"
    _last_motion_is_stop(emulator)


@both(faults=[Fault(kind="silent", at=15)])
def test_stop_after_the_emulator_falls_silent(emulator):
    run = _run(emulator, stop_timeout=0.3)
    assert run.status == "timeout" and "NOT verified" in run.stop
    _last_motion_is_stop(emulator)  # the robot still heard D,0,0


@both(faults=[Fault(kind="lost", at=3)])
def test_stop_sends_d00_again_when_the_robot_never_got_it(emulator):
    """B (command 1), D,30,30 (2); leaving the block, the stop's D,0,0 (3) never reaches the
    robot (noise on the host-to-robot line): its reply times out and it is sent again (4)."""
    with KoalaDriver(emulator.port, baud=emulator.baud, timeout=0.25) as robot:
        robot.set_speeds(30, 30)
        time.sleep(0.3)
        assert emulator.state()["speeds"] != (0, 0)
    _last_motion_is_stop(emulator)
    sent = [(c, r) for _, c, r in emulator.log if c == b"D,0,0"]
    assert len(sent) == 2 and sent[0][1] == b"" and sent[1][1] != b"", sent


def test_an_obstacle_ahead_stops_the_robot(tmp_path):
    world = World(walls=[(0.45, -2.0, 0.45, 2.0)])  # across the eight's first leg
    with KoalaEmulator(baud=38400, world=world) as emu:
        run = _run(emu, t_end=10.0, stop_proximity=300, sensor_every=1)
        assert (run.status, run.exit_code) == ("obstacle", 1)
        assert "(--stop-proximity)" in run.message and run.stop.startswith("robot stopped")
        assert emu.state()["pose"][0] < 0.45 - 0.16  # stopped before the rim reached the wall
        _last_motion_is_stop(emu)


def test_an_obstacle_ahead_stops_a_koala_25_on_its_ultrasonic_sensors():
    world = World(walls=[(0.8, -2.0, 0.8, 2.0)])  # across the eight's first leg
    with KoalaEmulator(robot="koala25", world=world) as emu:
        assert emu.baud == 115200
        run = _run(emu, t_end=10.0, stop_distance=40, sensor_every=1)
        assert (run.status, run.exit_code) == ("obstacle", 1)
        assert "nearer than the threshold 40 cm (--stop-distance)" in run.message
        assert run.samples_done > 5 and run.stop.startswith("robot stopped")
        x = emu.state()["pose"][0]
        assert x < 0.8 - 0.16 - 0.2  # the front sensor (on the 0.16-m rim) saw 40 cm, then braking
        _last_motion_is_stop(emu)
        assert b"G" in [c for _, c, _ in emu.log]


@pytest.mark.parametrize("robot", ROBOTS)
def test_a_low_battery_stops_the_robot(robot):
    with KoalaEmulator(baud=BAUD[robot], robot=robot, battery=12.0) as emu:
        import threading
        threading.Timer(0.8, emu.set_battery, args=(9.5,)).start()
        run = _run(emu, t_end=5.0, min_battery=10.0, sensor_every=2)
        assert (run.status, run.exit_code) == ("battery", 1)
        assert "battery 9.50 V" in run.message and "below the minimum 10 V (--min-battery)" in run.message
        assert run.samples_done >= 10
        _last_motion_is_stop(emu)


@pytest.mark.parametrize("emulator", [{"robot": "koala25"}], indirect=True)
def test_drive_sends_a_koala_25_its_models_gains_with_h(emulator):
    run = _run(emulator, t_end=0.5)
    assert run.status == "ok" and emulator.state()["gains"] == (10.0, 3.0, 1.0)   # its manual's defaults
    sent = [c for _, c, _ in emulator.log]
    assert b"H,10,3,1" in sent and b"I,0,0" in sent and b"P" in sent and b"A,10,3,1" not in sent
    emulator.plant.set_speed_gains(20, 5, 0)
    _run(emulator, t_end=0.5, keep_gains=True)
    assert emulator.state()["gains"] == (20.0, 5.0, 0.0)


def test_drive_sends_the_models_speed_gains_unless_kept(emulator):
    import dataclasses as dc
    run = _run(emulator, t_end=0.5)
    assert run.status == "ok" and emulator.state()["gains"] == (1000.0, 800.0, 100.0)
    assert b"A,1000,800,100" in [c for _, c, _ in emulator.log]
    emulator.plant.set_speed_gains(500, 400, 0)
    run = _run(emulator, t_end=0.5, keep_gains=True)
    assert emulator.state()["gains"] == (500.0, 400.0, 0.0)
    assert dc.replace(DriveConfig(), keep_gains=True).keep_gains


def _fake_robot(answer: bytes):
    """A pty whose other end answers the first command line with `answer` (written by hand
    from a manual, not by the emulator); returns (slave path, closer)."""
    import threading, tty
    master, slave = os.openpty()
    tty.setraw(slave)

    def serve():
        buf = b""
        while not (buf.endswith(b"\n") or buf.endswith(b"\r")):
            buf += os.read(master, 64)
        os.write(master, answer)
    threading.Thread(target=serve, daemon=True).start()
    return os.ttyname(slave), lambda: (os.close(master), os.close(slave))


def test_a_koala_25_is_recognised_by_its_b_answer_and_a_wrong_robot_refused():
    """A Koala 2.5 answers B with b,A-02 and CR alone (its manual's example): the driver takes
    the 2.5 dialect; told robot='koala', it refuses in one line, naming both."""
    port, close = _fake_robot(b"b,A-02\r")
    try:
        robot = KoalaDriver(port, baud=115200, timeout=0.3)
        assert robot.dialect is P.KOALA25 and robot.version == ("A", "02")
        assert robot.transcript is None and robot._ser.stopbits == 1
        robot.close()
    finally:
        close()
    for answer, want, got in ((b"b,A-02\r", "koala", "Koala 2.5"), (b"b,6.00,5.01\r\n", "koala25", "pre-2.5 Koala")):
        port, close = _fake_robot(answer)
        try:
            with pytest.raises(KoalaProtocolError, match=rf"answered B as a {got} .*, not the .* asked for "
                                                          rf"\(robot '{want}'\)") as info:
                KoalaDriver(port, baud=115200, robot=want, timeout=0.3)
            assert info.value.kind == "protocol" and "\n" not in str(info.value)
        finally:
            close()
    port, close = _fake_robot(b"?what\r\n")
    try:
        with pytest.raises(KoalaProtocolError, match=r"not a protocol this driver speaks") as info:
            KoalaDriver(port, baud=38400, timeout=0.3)
        assert info.value.kind == "protocol"
    finally:
        close()


def test_drive_refuses_absurd_flags_and_outputs_before_the_port(capsys, tmp_path):
    port = "/nonexistent/koala"
    (tmp_path / "afile").write_text("")
    os.symlink(tmp_path / "loop2", tmp_path / "loop1")
    os.symlink(tmp_path / "loop1", tmp_path / "loop2")
    os.symlink(tmp_path / "nothere", tmp_path / "dangling")
    base = ["drive", "--port", port, "--controller", "pid", "--t-end", "1"]
    for extra, want in [(["--timeout", "1e308"], "--timeout must be in [0.001, 10] s, got 1e+308"),
                        (["--timeout", "1e-320"], "--timeout must be in [0.001, 10] s"),
                        (["--period", "1e308"], "--period must be in [1, 3600] s, got 1e+308"),
                        (["--stop-proximity", "5000"], "--stop-proximity must be an integer in [0, 1023]"),
                        (["--robot", "koala25", "--stop-proximity", "500"],
                         "--stop-proximity does not apply to --robot koala25 (it has no such sensors): use --stop-distance"),
                        (["--robot", "koala"], "at 9600 baud a sample that reads N (--stop-proximity) and M "
                         "(--min-battery) needs at least 73 ms of line time (21 ms of them H and D), more than "
                         "the period 50 ms: give --baud 38400 (the robot set to it), or turn the reads off "
                         "(--stop-proximity 0 and --min-battery 0)"),
                        (["--robot", "koala25", "--baud", "9600"], "at 9600 baud a sample that reads G "
                         "(--stop-distance) and V (--min-battery) needs at least 52 ms"),
                        (["--robot", "koala", "--stop-distance", "40"],
                         "--stop-distance does not apply to --robot koala (it has no such sensors): use --stop-proximity"),
                        (["--min-battery", "nan"], "--min-battery must be in [0, 30] V"),
                        (["--sensor-every", "0"], "--sensor-every must be an integer"),
                        (["--out", str(tmp_path / "afile" / "x")], "which is a file, not a directory"),
                        (["--out", str(tmp_path / "loop1")], "is a loop of symbolic links"),
                        (["--out", str(tmp_path / "dangling")], "which does not exist; choose another --out or fix the link"),
                        (["--out", "/sys/ismc-x"], "is not writable")]:
        code, out, err = _cli(capsys, *base, *extra)
        assert code == 2 and out == "" and err.count("\n") == 1 and want in err, (extra, err)
        assert "cannot open port" not in err
    code, _, err = _cli(capsys, "koala-emulator", "--link", str(tmp_path / "k"), "--fault", "delay:5:1e308")
    assert code == 2 and "a delay fault needs seconds in (0, 60], got 1e+308" in err


def test_an_h_reply_outside_32_bits_is_refused():
    with pytest.raises(KoalaProtocolError, match=r"counter 99999999999 outside the signed 32-bit range"):
        P.parse_reply(b"H\n", b"h,99999999999,0\r\n")


def test_the_recording_is_on_disk_while_the_run_goes(emulator, tmp_path):
    from ismc.hardware.recording import RecordStream
    stream = RecordStream(tmp_path / "run", TS)
    seen = []

    def sink(k, row):
        stream.write(k, row)
        if k == 30:  # 1.5 s in: a whole second is already on disk, whatever happens next
            seen.append(len((tmp_path / "run" / "record.csv").read_text().splitlines()) - 1)
    run = _run_sink(emulator, sink)
    stream.close()
    assert run.status == "ok" and seen and seen[0] >= 20
    lines = (tmp_path / "run" / "record.csv").read_text().splitlines()
    assert len(lines) == 1 + 41 and lines[0].startswith("sample,t,")


def _run_sink(emu, sink):
    robot = KoalaDriver(emu.port, baud=emu.baud, timeout=0.25)
    try:
        return run_drive(robot, DriveConfig(controller="pid", t_end=2.0), sink=sink)
    finally:
        robot.close()


@pytest.mark.parametrize("robot,flags", [("koala", ["--robot", "koala", "--baud", "38400"]), ("koala25", [])],
                         ids=ROBOTS)
def test_ismc_drive_runs_the_eight_on_both_emulated_robots_and_stops_them(tmp_path, robot, flags):
    """`ismc koala-emulator --robot R` and `ismc drive` as processes, through a real pty: the
    2.5 found by its answer to B (no --robot, no --baud), the pre-2.5 one named."""
    link = tmp_path / "koala"
    emu = _ismc("koala-emulator", "--link", str(link), "--robot", robot, *(["--baud", "38400"] if flags else []))
    try:
        end = time.monotonic() + 60
        while not link.exists() and time.monotonic() < end and emu.poll() is None:
            time.sleep(0.05)
        drv = _ismc("drive", "--port", str(link), "--controller", "pid", "--t-end", "2", *flags,
                    "--out", str(tmp_path / "run"))
        out, err = drv.communicate(timeout=120)
        assert drv.returncode == 0, err
        title = "Koala 2.5" if robot == "koala25" else "pre-2.5 Koala"
        assert f"40/40 samples" in out and f"({title})" in out, out
        assert out.strip().endswith("robot stopped: D,0,0 sent, speeds read back 0, 0"), out
        timing = json.loads((tmp_path / "run" / "timing.json").read_text())
        assert timing["robot"] == robot and timing["baud"] == BAUD[robot]
        # a robot named wrongly is refused at connect, in one line, before anything moves
        drv = _ismc("drive", "--port", str(link), "--controller", "pid", "--t-end", "1",
                    "--robot", "koala" if robot == "koala25" else "koala25", "--baud", str(BAUD[robot]))
        out, err = drv.communicate(timeout=120)
        assert drv.returncode == 1 and err.count("\n") == 1 and "speaks another protocol" in err, err
        assert f"answered B as a {title}" in err
        # the other generation's stop sensor, the robot found at connect: refused before it moves
        flag, value = ("--stop-proximity", "500") if robot == "koala25" else ("--stop-distance", "40")
        drv = _ismc("drive", "--port", str(link), "--controller", "pid", "--t-end", "1", flag, value,
                    "--baud", str(BAUD[robot]))
        out, err = drv.communicate(timeout=120)
        assert drv.returncode == 1 and err.count("\n") == 1, err
        assert f"{flag} does not apply to the robot on {link}, a {title} (it has no such sensors); " \
               "the robot was not moved" in err, err
        emu.send_signal(signal.SIGTERM)
        out, err = emu.communicate(timeout=20)
        assert emu.returncode == 0, err
    finally:
        emu.kill() if emu.poll() is None else None
