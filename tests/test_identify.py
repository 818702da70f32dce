"""The speed path's lead, identified (`ismc.control.identify`, `ismc identify`): the ramp lag of
loops whose ramp lag is known, through the Python API, the command line (--plant) and the
emulator on a real pty (--port); the file round trip; the lead reaching the controller; bad
inputs refused in one line, exit 2.

Tolerance of the known lags (docs/identify.md, "Why it is robust to quantization"): with the
default run (0.3 m/s^2 = 6667 pulses/s^2, 1.13-s ramps, 0.4 s settle, 8 wheel-windows) the
counters' +-1 pulse telescopes to at most 2 pulses / (6667 pulses/s^2 x 0.73 s) = 0.41 ms per
window, and the loop's response to the set-points' rounding (+-0.5 unit = +-50 pulses/s) is at
most tau x 50 / (6667 x 0.73) = 1 % of tau: |T - tau| <= 0.5 ms + 1.5 % tau.

Wall time: about 15 s, 5 of them the real-time ramps on the pty."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ismc.cli import main as ismc_main
from ismc.control.identify import (Identification, RampSettings, SimulatedRobot, fit_ramp_lag, identify,
                                   lead_seconds)
from ismc.errors import ParameterError
from ismc.experiments.scenarios import koala_speed, paper_controller, paper_experiment, speed_path
from ismc.hardware import protocol as P
from ismc.models.layers import Link


def _lag_plant(tau: float, *, latency: float | None = None):
    base = koala_speed()
    plant = dataclasses.replace(base, speed_interface=dataclasses.replace(base.speed_interface, loop="lag",
                                                                          lag_time=tau))
    if latency is not None:
        plant = dataclasses.replace(plant, link=Link(command_latency=latency))
    return plant


def _tol(tau: float) -> float:
    return 0.5e-3 + 0.015 * tau


# --------------------------------------------------------------------------- the fit alone

def test_the_fit_recovers_a_known_shift_through_quantized_counters():
    """A staircase of integer set-points (100 pulses/s per unit) and the exact first-order lag
    response to it, counted in whole pulses: the fit returns tau."""
    tau, a_units, dt = 0.04, 60.0, 0.01         # [s], [units/s], [s]
    t = np.arange(0.0, 2.0, dt)
    units = np.floor(a_units * (t + dt / 2) + 0.5)   # held over [t_k, t_k+1)
    c = units * 100.0                                # [pulses/s]
    # exact response of v' = (c - v) / tau to the piecewise-constant c, and its travel
    v = np.zeros_like(t)
    p = np.zeros_like(t)
    for k in range(1, t.size):
        g = math.exp(-dt / tau)
        v[k] = c[k - 1] + (v[k - 1] - c[k - 1]) * g
        p[k] = p[k - 1] + c[k - 1] * dt + (v[k - 1] - c[k - 1]) * tau * (1 - g)
    counts = np.floor(p)
    T, res, n, per = fit_ramp_lag(t, c, t, counts, [(0.5, 2.0, a_units * 100.0)])
    assert abs(T - tau) <= _tol(tau), T
    assert n == 149 and per == (pytest.approx(T),) and 0 < res < 100.0 / dt  # below one pulse per interval


def test_the_fit_refuses_a_run_without_steady_samples():
    t = np.arange(0.0, 1.0, 0.01)
    with pytest.raises(ParameterError, match="no counter interval lies in a steady ramp window"):
        fit_ramp_lag(t, np.zeros(t.size), t, np.zeros(t.size), [(2.0, 3.0, 1.0)])


# --------------------------------------------------------------------------- the Python API

@pytest.mark.parametrize("tau", [0.01, 0.03, 0.08])
def test_a_first_order_loop_has_ramp_lag_tau(tau):
    ident = identify(SimulatedRobot(_lag_plant(tau, latency=0.0)), source="test")
    assert abs(ident.ramp_lag - tau) <= _tol(tau), ident
    assert all(abs(s - tau) <= 2 * _tol(tau) for s in ident.segment_lags)  # alike and opposite alike
    assert ident.samples > 100 and ident.residual < 0.005  # [m/s]: below a unit of 4.5 mm/s


def test_the_link_latency_is_part_of_the_lead():
    """Stamped when the host sends it, a set-point that acts 11 ms later lags by tau + 11 ms."""
    ident = identify(SimulatedRobot(_lag_plant(0.03, latency=0.011)))
    assert abs(ident.ramp_lag - 0.041) <= _tol(0.041)


def test_the_firmware_loop_matches_its_first_order_formula():
    """koala-speed's firmware PID without the link: the documented gains' ramp lag (0.112 s)."""
    plant = dataclasses.replace(koala_speed(), link=Link())
    firmware = paper_controller("pid", "koala-speed").speed_lead
    ident = identify(SimulatedRobot(plant))
    assert ident.ramp_lag == pytest.approx(firmware, rel=0.03)
    # with koala-speed's 11-ms latency the set-point waits for the loop's tick at 20 ms
    assert identify(SimulatedRobot(koala_speed())).ramp_lag == pytest.approx(ident.ramp_lag + 0.02, abs=1e-3)


def test_the_identified_lead_reaches_the_controller(tmp_path):
    plant = _lag_plant(0.02)
    ident = identify(SimulatedRobot(plant), source="plant lag")
    ctrl = paper_controller("pid", "koala-speed")
    assert ctrl.speed_lead == pytest.approx(0.1119, abs=1e-4)           # the default: the firmware's
    assert speed_path(ctrl, plant, lead=ident).speed_lead == ident.ramp_lag
    assert speed_path(ctrl, plant, lead=0.05).speed_lead == 0.05
    path = ident.save(tmp_path / "lead.toml")
    assert speed_path(ctrl, plant, lead=str(path)).speed_lead == ident.ramp_lag
    cfg = paper_experiment("velocity-pi", "koala-speed", speed_lead=path, t_end=1.0)
    assert cfg.controller.speed_lead == ident.ramp_lag and cfg.controller.speed_anchor == 1.0
    with pytest.raises(ParameterError, match=r"speed_lead must be in \[0, 2\] s, got 3"):
        speed_path(ctrl, plant, lead=3.0)
    with pytest.raises(ParameterError, match="scenario 'koala-lab' takes torques"):
        paper_controller("pid", "koala-lab", speed_lead=0.05)
    from ismc.hardware.drive import DriveConfig  # `ismc drive --speed-lead`: the robot's own lead
    assert DriveConfig(controller="pid", speed_lead=path).controller_config().speed_lead == ident.ramp_lag
    assert DriveConfig(controller="pid").controller_config().speed_lead == ctrl.speed_lead
    with pytest.raises(ParameterError, match=r"speed_lead must be in \[0, 2\] s, got 5"):
        DriveConfig(controller="pid", speed_lead=5.0)


# --------------------------------------------------------------------------- the file

@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_the_file_round_trips(tmp_path, suffix):
    ident = identify(SimulatedRobot(_lag_plant(0.02)), RampSettings(accel=0.4, peak=0.3), source="plant x")
    path = ident.save(tmp_path / f"sub/lead{suffix}")
    back = Identification.load(path)
    assert back == ident and back.settings.accel == 0.4
    assert not list(path.parent.glob(".*.tmp"))  # written atomically: no temporary left


def test_a_bad_file_is_one_line(tmp_path):
    good = identify(SimulatedRobot(_lag_plant(0.02))).save(tmp_path / "good.json")
    data = json.loads(good.read_text())
    cases = {
        "no such file": None,
        "no \\[identification\\] table": {"other": 1},
        "identification.ramp_lag must be a number in \\[-2, 2\\], got 'x'":
            {"identification": {**data["identification"], "ramp_lag": "x"}},
        "identification lacks samples": {"identification": {k: v for k, v in data["identification"].items()
                                                             if k != "samples"}},
        "settings: RampSettings.accel must be in \\(0, inf\\), got -1":
            {"identification": {**data["identification"],
                                "settings": {**data["identification"]["settings"], "accel": -1}}},
    }
    for i, (match, content) in enumerate(cases.items()):
        p = tmp_path / f"bad{i}.json"
        if content is not None:
            p.write_text(json.dumps(content))
        with pytest.raises(ParameterError, match=match) as err:
            Identification.load(p)
        assert "\n" not in str(err.value)
    with pytest.raises(ParameterError, match=r"or an identification file \(.toml or .json\), got '.*lead.txt'"):
        lead_seconds(tmp_path / "lead.txt")
    with pytest.raises(ParameterError, match="must end in .toml or .json"):
        Identification.load(tmp_path / "lead.txt")


# --------------------------------------------------------------------------- the command line

def _cli(capsys, *argv):
    try:
        code = ismc_main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_identify_plant_then_simulate_with_the_lead(tmp_path, capsys):
    out_file = tmp_path / "lead.toml"
    code, out, err = _cli(capsys, "identify", "--plant", "koala-speed", "--speed-interface", "loop=lag",
                          "--speed-interface", "lag_time=0.03", "--out", str(out_file))
    assert code == 0, err
    ident = Identification.load(out_file)
    # koala-speed's link: the set-point acts 11 ms after it is sent
    assert abs(ident.ramp_lag - 0.041) <= _tol(0.041)
    assert ident.source == "plant koala-speed loop=lag lag_time=0.03"
    assert f"ramp lag T = {ident.ramp_lag:.4f} s" in out and "wrote" in out
    code, out, err = _cli(capsys, "simulate", "--controller", "pid", "--scenario", "koala-speed", "--t-end", "1",
                          "--speed-lead", str(out_file))
    assert code == 0, err


@pytest.mark.parametrize("argv, message", [
    (("identify", "--plant", "koala-lab"), "--plant koala-lab takes torques"),
    (("identify", "--plant", "koala-speed", "--peak", "0.6"), r"--peak must be in \(0, 0.5715\) m/s"),
    (("identify", "--plant", "koala-speed", "--accel", "0"), r"--accel must be in \(0, inf\), got 0"),
    (("identify", "--plant", "koala-speed", "--accel", "5"), r"--accel must be in \(0, 0.68\) m/s\^2"),
    (("identify", "--plant", "koala-speed", "--speed-interface", "lag_time=-1"),
     r"SpeedInterface.lag_time must be in \(0, inf\), got -1"),
    (("identify", "--plant", "koala-speed", "--out", "x.csv"), "--out 'x.csv' must end in .toml or .json"),
    (("identify", "--port", "/nonexistent/koala"), "cannot open port '/nonexistent/koala'"),
    (("identify",), "one of the arguments --plant --port is required"),
    (("simulate", "--scenario", "koala-speed", "--speed-lead", "2.5"), r"--speed-lead must be in \[0, 2\] s"),
    (("simulate", "--scenario", "koala-speed", "--speed-lead", "nope"), "--speed-lead must be a number of seconds"),
    (("simulate", "--scenario", "koala-speed", "--speed-lead", "missing.toml"), "--speed-lead 'missing.toml': no such file"),
    (("simulate", "--speed-lead", "0.05"), "--speed-lead is the lead of a speed robot's set-points"),
    (("reproduce", "--scenario", "koala-speed", "--speed-lead", "-1"), r"--speed-lead must be in \[0, 2\] s"),
    (("drive", "--port", "/nonexistent/koala", "--controller", "pid", "--speed-lead", "9"),
     r"--speed-lead must be in \[0, 2\] s, got 9"),
])
def test_bad_inputs_exit_2_with_one_line(capsys, tmp_path, argv, message):
    code, out, err = _cli(capsys, *argv, *(("--out", str(tmp_path / "r")) if argv[0] == "reproduce" else ()))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"ismc {argv[0]}: error: ")
    import re
    assert re.search(message, err), err


# --------------------------------------------------------------------------- the emulator on a pty

def test_cli_identify_port_on_the_emulator(tmp_path, capsys):
    """The emulator (a thread here) on a real pty, its plant a first-order loop of tau = 30 ms
    that takes its set-point at its 10-ms ticks: seen from the host, T = tau + the D command's
    line time (9 characters at 38400 baud, 2.6 ms) + the wait for the next tick, in [0, 10 ms)
    (5 ms on average over the run's random phases); 3 ms more for the real-time jitter."""
    from ismc.hardware.emulated_plant import EmulatedPlant
    from ismc.hardware.emulator import KoalaEmulator

    tau = 0.03
    emu = KoalaEmulator(baud=38400, plant=EmulatedPlant(_lag_plant(tau))).start()
    try:
        out_file = tmp_path / "lead.json"
        code, out, err = _cli(capsys, "identify", "--port", emu.port, "--baud", "38400", "--out", str(out_file))
        assert code == 0, err
        assert emu.wait_stopped()  # the robot was left stopped
    finally:
        emu.stop()
    ident = Identification.load(out_file)
    line = P.frame_time(len(P.set_speeds_command(76, 76)), 38400)
    assert tau + line <= ident.ramp_lag <= tau + line + 0.010 + 0.003, ident
    assert ident.source == f"port {emu.port}" and ident.samples > 100
