"""The Koala protocol as pure functions, the units, and the emulator's physics (no port here)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ismc.errors import ParameterError
from ismc.hardware import protocol as P
from ismc.hardware.drive import DriveConfig
from ismc.hardware.emulated_plant import EmulatedPlant
from ismc.hardware.emulator import Fault, corrupt
from ismc.hardware.protocol import KoalaProtocolError
from ismc.models.layers import quantize_speed


# --------------------------------------------------------------------------- framing

def test_commands_are_letter_comma_integers_line_feed():
    assert P.format_command("D", 20, -20) == b"D,20,-20\n"
    assert P.format_command("H") == b"H\n"
    assert P.set_speeds_command(-127, 127) == b"D,-127,127\n"
    assert P.set_counters_command(2**31 - 1, -2**31) == b"G,2147483647,-2147483648\n"
    with pytest.raises(ParameterError, match="one upper-case letter A-Z, got 'd'"):
        P.format_command("d")
    with pytest.raises(ParameterError, match="argument 2 of command D must be an integer, got 1.5"):
        P.format_command("D", 1, 1.5)
    with pytest.raises(ParameterError, match=r"left speed must be in \[-127, 127\] units, got 128"):
        P.set_speeds_command(128, 0)
    with pytest.raises(ParameterError, match="right counter must be an integer in"):
        P.set_counters_command(0, 2**31)


@pytest.mark.parametrize("letter,args", [("D", (12, -7)), ("E", ()), ("G", (2**31 - 1, -5)),
                                         ("H", ()), ("A", (1000, 800, 100))])
def test_command_round_trip(letter, args):
    line = P.format_command(letter, *args)
    assert line.endswith(P.COMMAND_END)
    assert P.parse_command(line[:-1]) == (letter, args)


def test_parse_command_refuses_garbage():
    for bad, why in ((b"x,1", "upper-case letter"), (b"D,1,a", "integers"), (b"\xff", "ASCII"),
                     (b"DD", "upper-case letter")):
        with pytest.raises(KoalaProtocolError, match=why):
            P.parse_command(bad)


def test_reply_round_trip_and_fields():
    assert P.format_reply("H", 12, -3) == b"h,12,-3\r\n"
    assert P.parse_reply(b"H\n", P.format_reply("H", 2**31 - 1, -2**31)) == (2**31 - 1, -2**31)
    assert P.parse_reply(b"D,1,1\n", b"d\r\n") == ()
    assert P.parse_reply("E", b"e,-4,127\r\n") == (-4, 127)


@pytest.mark.parametrize("reply,why", [
    (b"h,1,2\n", "no CR LF at the end"),
    (b"e,1,2\r\n", "wrong echo letter 'e'"),
    (b"H,1,2\r\n", "wrong echo letter 'H'"),
    (b"h,1\r\n", "1 fields, not 2"),
    (b"h,1,2,3\r\n", "3 fields, not 2"),
    (b"h,1,x\r\n", "a field is not an integer"),
    (b"h,1,\xb72\r\n", "not ASCII"),
])
def test_bad_replies_name_what_was_expected_and_what_came(reply, why):
    with pytest.raises(KoalaProtocolError, match=why) as info:
        P.parse_reply(b"H\n", reply)
    msg = str(info.value)
    assert "reply to 'H': expected 'h,<int>,<int>\\r\\n'" in msg and repr(reply) in msg
    assert "\n" not in msg and info.value.kind == "reply"
    assert isinstance(info.value, ValueError)


def test_no_reply_is_a_timeout():
    with pytest.raises(KoalaProtocolError, match="got nothing") as info:
        P.parse_reply(b"H\n", b"")
    assert info.value.kind == "timeout"


def test_a_corrupted_reply_is_refused():
    for good in (b"h,100,-100\r\n", b"d\r\n", b"e,3,4\r\n"):
        with pytest.raises(KoalaProtocolError):
            P.parse_reply(good[:1].upper(), corrupt(good))


# --------------------------------------------------------------------------- units

def test_speed_units_are_4_5_mm_per_s_rounded_like_the_simulator():
    assert P.SPEED_UNIT == 0.0045 and P.MAX_UNITS == 127
    assert P.speed_to_units(0.1) == 22            # 22.2 units
    assert P.speed_to_units(0.00225) == 1         # half a unit: away from zero
    assert P.speed_to_units(-0.00225) == -1
    assert P.speed_to_units(0.6) == 133           # not clipped here ...
    assert P.clip_units(133) == (127, True)       # ... but here
    assert P.clip_units(-12) == (-12, False)
    assert P.units_to_speed(-127) == pytest.approx(-0.5715, abs=1e-15)
    speeds = np.linspace(-0.55, 0.55, 2201)
    ours = np.array([P.speed_to_units(float(v)) for v in speeds])
    np.testing.assert_array_equal(ours, quantize_speed(speeds, P.SPEED_UNIT, 10**6))
    with pytest.raises(ParameterError, match="speed must be a finite number"):
        P.speed_to_units(math.nan)


def test_pulses_are_0_045_mm_and_5850_make_a_turn_of_the_41_9_mm_wheel():
    assert P.EFFECTIVE_WHEEL_RADIUS == pytest.approx(0.041898, abs=1e-6)
    assert P.pulses_to_distance(5850) == pytest.approx(5850 * 0.045e-3, rel=1e-12)
    assert P.pulses_to_distance(5850) == pytest.approx(2 * math.pi * P.EFFECTIVE_WHEEL_RADIUS, rel=1e-12)
    # koala-lab's rounded 41.9 mm radius: 45.0026 um per pulse, 6e-5 of a pulse off
    assert P.pulses_to_distance(1, wheel_radius=0.0419) == pytest.approx(0.045e-3, rel=1e-4)
    # one speed unit is one pulse per 10 ms
    assert P.pulses_to_distance(1) / 0.01 == pytest.approx(P.SPEED_UNIT, rel=1e-12)


def test_counter_difference_survives_the_32_bit_wrap():
    top, bottom = 2**31 - 1, -2**31
    assert P.wrap_counter(top + 1) == bottom
    assert P.wrap_counter(bottom - 1) == top
    assert P.counter_delta(bottom + 4, top - 5) == 10
    assert P.counter_delta(top - 5, bottom + 4) == -10
    rng = np.random.default_rng(3)
    for old, d in zip(rng.integers(bottom, top, 200), rng.integers(-2**31 + 1, 2**31 - 1, 200)):
        assert P.counter_delta(P.wrap_counter(int(old) + int(d)), int(old)) == int(d)


def test_frame_time_is_11_bits_per_character():
    assert P.frame_time(1, 9600) == pytest.approx(11 / 9600, rel=1e-15)
    assert P.frame_time(40, 38400) == pytest.approx(P.frame_time(40, 9600) / 4, rel=1e-15)
    # the notes' "about 44 ms" for D + H at 9600 baud is the longest such exchange: 3-digit
    # negative speeds and 7-digit negative counters, 38 characters
    chars = len(b"D,-100,-100\n" b"d\r\n" b"H\n" b"h,-1234567,-1234567\r\n")
    assert chars == 38 and P.frame_time(chars, 9600) == pytest.approx(0.0435, abs=1e-4)
    assert P.exchange_time(b"H\n", b"h,0,0\r\n", 38400) == pytest.approx(9 * 11 / 38400)
    with pytest.raises(ParameterError, match="baud must be one of 9600, 19200, 38400"):
        P.frame_time(1, 9601)


def test_faults_parse_and_refuse_nonsense():
    assert Fault.parse("drop:12") == Fault(kind="drop", at=12)
    assert Fault.parse("delay:3:0.25") == Fault(kind="delay", at=3, seconds=0.25)
    for bad in ("drop", "drop:x", "delay:3", "melt:3", "drop:0"):
        with pytest.raises(ParameterError, match="fault"):
            Fault.parse(bad)


# --------------------------------------------------------------------------- the physics

def test_emulated_plant_is_the_simulators_plant_bit_for_bit():
    """Driven by a simulated run's own commands, each taking effect 10 ms after its sample (a
    command latency on a loop tick), EmulatedPlant retraces the simulator's pose to rounding:
    same plant, same on-board PI, same encoders, same RK4."""
    from ismc.simulation.simulate import simulate

    cfg = DriveConfig(controller="pid", t_end=10.0).simulation_config()
    cfg = cfg.replace(plant=dataclasses.replace(
        cfg.plant, link=dataclasses.replace(cfg.plant.link, command_latency=0.01)))
    sim = simulate(cfg)
    units = np.round(sim.command / P.SPEED_UNIT).astype(int)  # (right, left)
    plant = EmulatedPlant(cfg.plant)
    held = (units[0, 1], units[0, 0])
    worst = 0.0
    for k in range(cfg.n_samples + 1):
        worst = max(worst, float(np.max(np.abs(np.array(plant.pose()) - sim.state[k, :3]))))
        phi = sim.state[k, 5:7]  # wheel angles (right, left): the counters are their pulses
        assert plant.counters() == (math.floor(phi[1] * 5850 / (2 * math.pi)),
                                    math.floor(phi[0] * 5850 / (2 * math.pi)))
        plant.set_speed_command(*held)
        plant.advance(0.01)
        held = (units[k, 1], units[k, 0])
        plant.set_speed_command(*held)
        plant.advance(0.04)
    assert worst < 1e-12, worst  # measured 7e-16


def test_emulated_plant_speed_loop_counters_and_wrap():
    plant = EmulatedPlant()
    plant.set_speed_command(50, 30)
    for _ in range(150):            # 1.95 s in uneven wall-clock slices
        plant.advance(0.013)
    left, right = plant.speeds()    # pulses per 10 ms at the last tick = speed units
    assert abs(left - 50) <= 1 and abs(right - 30) <= 1
    # advancing by slices or at once is the same motion (ticks on their own 10-ms grid)
    a, b = EmulatedPlant(), EmulatedPlant()
    for p in (a, b):
        p.set_speed_command(40, -40)
    a.advance(0.7)
    for _ in range(100):
        b.advance(0.007)
    np.testing.assert_allclose(a.pose(), b.pose(), rtol=0, atol=1e-12)
    # spun clockwise nearly on the spot (the wheels' unequal friction lets the centre drift 0.2 mm)
    assert a.pose()[2] < -0.5 and abs(a.pose()[0]) < 1e-3 and abs(a.pose()[1]) < 1e-3
    # counters set near the top of the 32-bit range wrap to the bottom
    plant = EmulatedPlant()
    plant.set_counters(2**31 - 100, -2**31 + 100)
    plant.set_speed_command(60, -60)
    plant.advance(0.5)
    left, right = plant.counters()
    assert left < 0 and right > 0  # wrapped both ways
    # 60 pulses per 10 ms for 0.5 s is 3000 pulses, less what the firmware loop loses while it
    # spins up from rest (its ramp lag is 0.11 s, about 670 pulses at this speed)
    assert 2000 < P.counter_delta(left, 2**31 - 100) < 3100
    assert -3100 < P.counter_delta(right, -2**31 + 100) < -2000
    plant.reset((1.0, 2.0, 0.5))
    assert plant.pose() == (1.0, 2.0, 0.5) and plant.counters() == (0, 0) and plant.speeds() == (0, 0)


def test_emulated_plant_refuses_a_plant_without_the_speed_loop():
    with pytest.raises(ParameterError, match="speed_interface must be enabled with loop 'pid', 'pi' or 'lag'"):
        EmulatedPlant(dataclasses.replace(DriveConfig().plant_model(), speed_interface=dataclasses.replace(
            DriveConfig().plant_model().speed_interface, enabled=False)))
