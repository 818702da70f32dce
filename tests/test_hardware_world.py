"""Walls and obstacles of the emulated robot's world from every door: the Python API
(`World`, `World.from_dict`, `World.load`), an experiment file (kind = "emulate", [world]) and
the command line (`ismc koala-emulator --world FILE`); what the sensors then read against
the geometry (distance from the rim along each sensor's ray), and bad values refused in one
line naming the field and its range."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

from ismc.cli import main as ismc_main
from ismc.errors import ParameterError
from ismc.experiments.experiment import load_experiment
from ismc.hardware.driver import KoalaDriver
from ismc.hardware.emulator import KoalaEmulator
from ismc.hardware.world import BODY_RADIUS, FULL_SCALE, US_ANGLES, World

EMULATE = """kind = "emulate"
out = "{out}"

[emulator]
link = "{link}"
robot = "{robot}"
battery = 11.5

[world]
walls = [[0.66, -1.0, 0.66, 1.0]]
obstacles = [[0.0, 0.5, 0.1]]
"""


def _ismc(*args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "ismc.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _wait_link(link, proc):
    end = time.monotonic() + 60
    while not link.exists() and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.05)
    assert link.exists(), proc.stderr.read() if proc.poll() is not None else "no link"


def _cli(capsys, *args):
    try:
        code = ismc_main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


# --------------------------------------------------------------------------- the API

def test_the_geometry_of_the_readings():
    world = World(walls=[(0.66, -1.0, 0.66, 1.0)], obstacles=[(0.0, 0.5, 0.1)])
    # the ultrasonic front sensor (index 3, straight ahead) on the 0.16-m rim: 0.50 m to the wall
    us = world.ultrasonic((0.0, 0.0, 0.0))
    assert us[3] == 50 and US_ANGLES[3] == 0.0
    # the "left front" sensor at 70 degrees: a disc of 0.1 m radius 0.7 m out along its ray
    a = US_ANGLES[1]
    disc = World(obstacles=[(0.7 * math.cos(a), 0.7 * math.sin(a), 0.1)])
    assert disc.ultrasonic((0.0, 0.0, 0.0))[1] == 44            # 0.7 - 0.16 (rim) - 0.1 (radius)
    assert disc.ultrasonic((0.0, 0.0, 0.0))[3] == 1000          # the front sensor sees nothing
    # the same robot turned by 70 degrees sees it with the front sensor
    assert disc.ultrasonic((0.0, 0.0, a))[3] == 44
    # turned to face the wall from 0.3 m: nearer than 25 cm reads 0; a disabled sensor 2000
    assert World(walls=[(0.3, -1, 0.3, 1)]).ultrasonic((0.0, 0.0, 0.0), mask=0b111110111)[3] == 2000
    assert World(walls=[(0.3, -1, 0.3, 1)]).ultrasonic((0.0, 0.0, 0.0))[3] == 0
    assert World().ultrasonic((0.0, 0.0, 0.0)) == (1000,) * 9
    # the pre-2.5 infra-red sensor 1 looks ahead: linear from 1023 at contact to 0 at 0.2 m
    near = World(walls=[(0.26, -1, 0.26, 1)]).proximity((0.0, 0.0, 0.0))
    assert near[0] == round(FULL_SCALE * (1 - 0.10 / 0.2))


@pytest.mark.parametrize("kwargs,message", [
    ({"walls": [[1.0, 2.0, 3.0]]}, "World.walls[0] must be 4 finite numbers, got"),
    ({"walls": [[1.0, 2.0, 3.0, math.nan]]}, "World.walls[0][3] must be a finite number, got nan"),
    ({"walls": "wall"}, "World.walls must be a list of walls, each 4 finite numbers x1, y1, x2, y2 [m]"),
    ({"obstacles": [[1.0, 2.0, 0.0]]}, "World.obstacles radius of obstacle 1 must be > 0 m, got 0"),
    ({"obstacles": [[1.0, 2.0]]}, "World.obstacles[0] must be 3 finite numbers"),
    ({"sensor_range": 20.0}, "World.sensor_range must be in (0, 10] m, got 20"),
    ({"ambient": 2000}, "World.ambient must be an integer in [0, 1023], got 2000"),
    ({"doors": []}, "World has no field 'doors'"),
])
def test_bad_worlds_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ParameterError) as info:
        World(**kwargs)
    assert message in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(ParameterError) as info:
        World.from_dict(kwargs, path=("world",))
    tail = message.removeprefix("World.").removeprefix("World ")
    assert tail in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_an_experiment_file_gives_the_emulator_its_world(tmp_path):
    f = tmp_path / "emu.toml"
    f.write_text(EMULATE.format(out=tmp_path / "out", link=tmp_path / "k", robot="koala25"))
    exp = load_experiment(f)
    assert exp.kind == "emulate" and exp.emulator.robot == "koala25" and exp.emulator.battery == 11.5
    assert exp.world == World(walls=[(0.66, -1.0, 0.66, 1.0)], obstacles=[(0.0, 0.5, 0.1)])
    assert World.load(f) == exp.world
    f.write_text(EMULATE.format(out=tmp_path / "out", link=tmp_path / "k", robot="koala").replace(
        "battery = 11.5", 'faults = ["lost:3", "drop:7"]'))
    assert load_experiment(f).emulator.faults == ["lost:3", "drop:7"]
    with KoalaEmulator(robot=exp.emulator.robot, world=exp.world) as emu, KoalaDriver(emu.port) as robot:
        assert robot.dialect.name == "koala25" and robot.read_distances()[3] == 50


@pytest.mark.parametrize("change,where,message", [
    (("walls = [[0.66, -1.0, 0.66, 1.0]]", "walls = [[0.66, -1.0, 0.66]]"), 10, "world.walls[0] must be 4 finite numbers"),
    (("obstacles = [[0.0, 0.5, 0.1]]", "obstacles = [[0.0, 0.5, -0.1]]"), 11, "world.obstacles radius of obstacle 1 must be > 0 m"),
    (("[world]", "[world]\nsensor_range = 0"), 10, "world.sensor_range must be in (0, 10] m, got 0"),
    (("[world]", "[world]\ndoors = 1"), 10, "world.doors"),
    (("battery = 11.5", "battery = 31"), 7, "emulator.battery must be in [0, 30] V, got 31"),
    (("battery = 11.5", "faults = [\"delay:5:1e308\"]"), 7, "a delay fault needs seconds in (0, 60], got 1e+308"),
    (('robot = "koala25"', 'robot = "koala3"'), 6, "emulator.robot must be one of koala, koala25; got 'koala3'"),
    (('robot = "koala25"', 'baud = 1234'), 6, "emulator.baud"),
])
def test_bad_world_and_emulator_values_in_a_file_are_refused_in_one_line(tmp_path, capsys, change, where, message):
    f = tmp_path / "emu.toml"
    f.write_text(EMULATE.format(out=tmp_path / "out", link=tmp_path / "k", robot="koala25").replace(*change))
    with pytest.raises(ParameterError) as info:
        load_experiment(f)
    assert message in str(info.value) and "\n" not in str(info.value)
    code, out, err = _cli(capsys, "run", str(f))
    assert code == 2 and out == "" and err.count("\n") == 1 and f"{f}:{where}: " in err and message in err, err
    assert not (tmp_path / "k").exists()   # nothing started


def test_a_world_in_a_simulate_experiment_is_refused(tmp_path):
    f = tmp_path / "sim.toml"
    f.write_text('kind = "simulate"\nout = "x"\n[world]\nwalls = []\n')
    with pytest.raises(ParameterError, match=r"sim.toml:3: world is not used by kind = 'simulate'"):
        load_experiment(f)


# --------------------------------------------------------------------------- the doors as processes

def test_ismc_run_serves_the_emulated_world_and_writes_what_it_heard(tmp_path):
    link, out = tmp_path / "koala", tmp_path / "out"
    f = tmp_path / "emu.toml"
    f.write_text(EMULATE.format(out=out, link=link, robot="koala25"))
    proc = _ismc("run", str(f))
    try:
        _wait_link(link, proc)
        with KoalaDriver(str(link)) as robot:   # no robot, no baud: it answers B as a Koala 2.5
            assert robot.dialect.name == "koala25"
            assert robot.read_distances()[3] == 50
            assert robot.read_battery() == pytest.approx(11.5)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, stderr
    assert "a Koala 2.5, 115200 baud modelled, 1 walls, 1 obstacles" in stdout
    lines = (out / "commands.csv").read_text().splitlines()
    assert lines[0] == "t_s,command,reply" and lines[1].endswith(",B,\"b,A-02\"") or "b,A-02" in lines[1]
    assert any(",G," in ln for ln in lines) and any(",V," in ln for ln in lines)
    again = load_experiment(out / "experiment.toml")   # the resolved file runs the same world
    assert again.world == load_experiment(f).world and again.emulator == load_experiment(f).emulator
    assert not link.exists()


def test_koala_emulator_takes_a_world_file_and_more_walls(tmp_path, capsys):
    wf = tmp_path / "room.toml"
    wf.write_text("[world]\nwalls = [[0.26, -1.0, 0.26, 1.0]]\n")
    link = tmp_path / "koala"
    proc = _ismc("koala-emulator", "--link", str(link), "--baud", "38400", "--world", str(wf),
                 "--wall=-0.31,-1,-0.31,1")
    try:
        _wait_link(link, proc)
        with KoalaDriver(str(link), baud=38400) as robot:
            prox = robot.read_proximity()
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)
    finally:
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0
    assert prox[0] == round(FULL_SCALE * (1 - 0.10 / 0.2))   # the file's wall, 10 cm ahead of the rim
    assert prox[8] == round(FULL_SCALE * (1 - 0.15 / 0.2))   # the flag's wall, 15 cm behind the rim
    wf.write_text("[world]\nobstacles = [[1.0, 1.0]]\n")
    code, out, err = _cli(capsys, "koala-emulator", "--link", str(tmp_path / "k2"), "--world", str(wf))
    assert code == 2 and err.count("\n") == 1 and f"{wf}:2: world.obstacles[0] must be 3 finite numbers" in err, err
    code, out, err = _cli(capsys, "koala-emulator", "--link", str(tmp_path / "k2"), "--world", str(tmp_path / "none.toml"))
    assert code == 2 and err.count("\n") == 1 and "none.toml" in err, err
    code, out, err = _cli(capsys, "koala-emulator", "--link", str(tmp_path / "k2"), "--obstacle", "1,1,0")
    assert code == 2 and "--obstacle radius must be > 0 m, got '1,1,0'" in err
    assert not (tmp_path / "k2").exists()
