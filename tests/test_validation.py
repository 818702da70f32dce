"""Validation at the boundary: bad input raises a one-line ParameterError (a ValueError) that
names the field and the accepted range; the CLI turns it into exit code 2 and one line on stderr."""
from __future__ import annotations

import math
import re
import subprocess
import sys

import pytest

from ismc.control.laws import ISMC, PID, Controller, make_controller
from ismc.errors import ParameterError
from ismc.models.layers import Actuator, Disturbance, Friction, Link, Sensors, SpeedInterface
from ismc.models.robot import RobotParams
from ismc.references.trajectories import Circle, FigureEight, make_reference
from ismc.simulation.config import SimulationConfig

# (id, callable, regex the message must match: field name and accepted range)
CASES = [
    ("lookahead-zero", lambda: Controller(lookahead=0.0), r"lookahead must be in \(0, inf\) m .*L = 0 is singular.*got 0$"),
    ("lookahead-nan", lambda: Controller(lookahead=math.nan), r"lookahead must be in \(0, inf\) m .*got nan$"),
    ("lookahead-negative", lambda: Controller(lookahead=-0.1), r"lookahead must be in \(0, inf\) m .*L < 0 makes the robot turn around.*got -0\.1$"),
    ("mass-zero", lambda: RobotParams(mass=0.0), r"mass must be in \(0, inf\), got 0"),
    ("mass-negative", lambda: RobotParams(mass=-3.6), r"mass must be in \(0, inf\), got -3\.6"),
    ("inertia-negative", lambda: RobotParams(inertia=-0.054), r"inertia must be in \(0, inf\)"),
    ("wheel-radius-zero", lambda: RobotParams(wheel_radius_left=0.0), r"wheel_radius_left must be in \(0, inf\)"),
    ("axle-nan", lambda: RobotParams(axle_length=math.nan), r"axle_length must be in \(0, inf\)"),
    ("ts-zero", lambda: SimulationConfig(ts=0.0), r"(?i)\bTs must be in \(0, inf\), got 0"),
    ("ts-negative", lambda: SimulationConfig(ts=-0.05), r"(?i)\bTs must be in \(0, inf\), got -0\.05"),
    ("t-end-fraction", lambda: SimulationConfig(ts=0.05, t_end=1.02),
     r"t_end = 1\.02 must be a whole number .*ts = 0\.05"),
    ("t-end-below-ts", lambda: SimulationConfig(ts=0.05, t_end=0.02), r"t_end = 0\.02 must be a whole number"),
    ("t-end-zero", lambda: SimulationConfig(t_end=0.0), r"t_end must be in \(0, inf\)"),
    ("max-step-zero", lambda: SimulationConfig(max_step=0.0), r"max_step must be in \(0, inf\)"),
    ("kp-nan", lambda: PID(kp=math.nan), r"PID.kp must be in \[0, inf\), got nan"),
    ("ki-inf", lambda: PID(ki=math.inf), r"PID.ki must be in \[0, inf\), got inf"),
    ("kd-minus-inf", lambda: PID(kd=-math.inf), r"PID.kd must be in \[0, inf\), got -inf"),
    ("kp-string", lambda: PID(kp="fast"), r"PID.kp must be a number in \[0, inf\), got 'fast'"),
    ("kp-negative", lambda: PID(kp=-9.17), r"PID.kp must be in \[0, inf\), got -9\.17"),
    ("ki-unstable", lambda: PID(kp=1.0, kd=1.0, ki=2.0), r"PID.ki must be < kd kp = 1 for a stable loop"),
    ("mass-string", lambda: RobotParams(mass="3.6"), r"RobotParams.mass must be a number in \(0, inf\), got '3\.6'"),
    ("mass-bool", lambda: RobotParams(mass=True), r"RobotParams.mass must be a number in \(0, inf\), got True"),
    ("speed-interface-enabled-string", lambda: SpeedInterface(enabled="no"),
     r"SpeedInterface.enabled must be true or false, got 'no'"),
    ("positional", lambda: RobotParams(3.6), r"RobotParams takes keyword arguments only"),
    ("nominal-type", lambda: Controller(nominal=Friction()), r"Controller.nominal must be a RobotParams, got Friction"),
    ("pose-nan", lambda: SimulationConfig(initial_pose=(0.0, math.nan, 0.0)), r"initial_pose\[1\] must be a finite number, got nan"),
    ("ismc-gain-negative", lambda: ISMC(gain=-1.0), r"gain must be in \[0, inf\)"),
    ("ismc-c2-zero", lambda: ISMC(c2=0.0), r"c2 must be in \(0, inf\)"),
    ("ismc-c1-nan", lambda: ISMC(c1=math.nan), r"c1 must be a finite number"),
    ("ismc-switching", lambda: ISMC(switching="tanh"), r"switching must be one of sign, sat; got 'tanh'"),
    ("friction-viscous-negative", lambda: Friction(viscous_right=-0.002),
     r"viscous_right must be in \[0, inf\), got -0\.002"),
    ("friction-coulomb-negative", lambda: Friction(coulomb_left=-0.03), r"coulomb_left must be in \[0, inf\)"),
    ("actuator-lag-negative", lambda: Actuator(lag=-0.02), r"lag must be in \[0, inf\)"),
    ("torque-limit-zero", lambda: Controller(torque_limit=0.0), r"torque_limit must be in \(0, inf\]"),
    ("encoder-ppr-fraction", lambda: Sensors(encoder_ppr=5850.5), r"encoder_ppr must be an integer in \[0, "),
    ("delay-too-long", lambda: Link(delay_samples=10**6), r"delay_samples must be an integer in \[0, 20\]"),
    ("disturbance-kind", lambda: Disturbance(kind="gust"), r"kind must be one of none, step, sine, random"),
    ("reference-period-zero", lambda: FigureEight(period=0.0), r"period must be in \(0, inf\)"),
    ("circle-radius-negative", lambda: Circle(radius=-1.0), r"radius must be in \(0, inf\)"),
    ("unknown-reference", lambda: make_reference("bar"), r"reference must be one of eight, circle, line; got 'bar'"),
    ("unknown-controller", lambda: make_controller("foo"), r"controller must be one of pid, ismc, ismc-sign, .*; got 'foo'"),
    ("seed-negative", lambda: SimulationConfig(seed=-1), r"seed must be an integer in \[0, "),
]


@pytest.mark.parametrize("make, match", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_raises_a_one_line_parameter_error(make, match):
    with pytest.raises(ParameterError, match=match) as info:
        make()
    assert isinstance(info.value, ValueError)
    msg = str(info.value)
    assert "\n" not in msg and msg.strip() == msg and len(msg) < 300


def test_good_boundary_values_are_accepted():
    """The edges of the accepted ranges are accepted (the checks are not stricter than stated)."""
    Friction(viscous_right=0.0, coulomb_left=0.0)
    Actuator(lag=0.0, torque_limit=math.inf)
    ISMC(gain=0.0, c1=-1.0)
    Controller(lookahead=1e-6)
    PID(ki=0.0)
    Sensors(encoder_ppr=5850.0)
    Link(delay_samples=20)
    SimulationConfig(ts=0.05, t_end=1.05)  # 21 samples, with the float rounding of 1.05 / 0.05
    SimulationConfig(ts=0.1, t_end=0.3)    # 0.3 / 0.1 = 2.9999999999999996
    make_reference("circle")
    make_controller("pid")


def test_frozen_parameters_cannot_be_mutated():
    p = PID()
    with pytest.raises(AttributeError):
        p.kp = 1.0


def test_unknown_keyword_is_refused():
    """A TypeError, as for a plain dataclass, and a ParameterError naming the field."""
    with pytest.raises(TypeError):
        RobotParams(mas=3.6)
    with pytest.raises(ParameterError, match=r"RobotParams has no field 'mas'; its fields are mass, inertia"):
        RobotParams(mas=3.6)


def test_replace_is_checked_and_keeps_the_class():
    import dataclasses
    r = dataclasses.replace(RobotParams(), mass=4.0)
    assert type(r) is RobotParams and r.mass == 4.0 and isinstance(r.mass, float)
    assert RobotParams(mass=4) == r and isinstance(RobotParams(mass=4).mass, float)  # ints become floats
    with pytest.raises(ParameterError, match=r"mass must be in \(0, inf\), got -1"):
        dataclasses.replace(r, mass=-1.0)


# --------------------------------------------------------------------------- the CLI contract

def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ismc.cli", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("args, field", [
    (("simulate", "--controller", "foo"), "controller"),
    (("simulate", "--reference", "bar"), "reference"),
    (("simulate", "--t-end", "1.02"), r"t[_-]end"),
], ids=["controller", "reference", "t-end"])
def test_cli_bad_input_exits_2_with_one_line(args, field):
    """Exit code 2 (usage error), nothing on stdout, and stderr is a single line that names the
    field, with no traceback."""
    proc = _cli(*args)
    assert proc.returncode == 2, proc.stderr
    err = proc.stderr.strip()
    assert "Traceback" not in proc.stderr
    assert len(err.splitlines()) == 1, proc.stderr
    assert re.search(field, err), err
    assert proc.stdout == ""


# --------------------------------------------------------------------------- hardening (issue 11)

def _unwritable_dir(tmp_path):
    """A directory where no file can be created: /sys for root (permission bits do not stop
    root), a mode-500 directory otherwise."""
    import os
    if os.geteuid() == 0:
        return "/sys"
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    return str(d)


def test_bad_output_paths_are_refused_before_any_work(tmp_path):
    (tmp_path / "afile").write_text("")
    cases = [(str(tmp_path / "afile"), "is a file, not a directory"),
             (str(tmp_path / "afile" / "sub"), "which is a file, not a directory"),
             (_unwritable_dir(tmp_path) + "/ismc-out", "is not writable"),
             ("", "is empty: give a directory path")]
    for out, why in cases:
        for args in (("simulate", "--t-end", "1", "--out", out),
                     ("batch", "--runs", "2", "--controller", "pid", "--t-end", "1", "--out", out),
                     ("reproduce", "--out", out)):
            proc = _cli(*args)
            assert proc.returncode == 2 and proc.stdout == "", (args, proc.stderr)
            assert len(proc.stderr.strip().splitlines()) == 1 and "--out" in proc.stderr and why in proc.stderr, proc.stderr


@pytest.mark.parametrize("args, match", [
    (("simulate", "--t-end", "1e308"), r"--t-end = 1e\+308 is inf samples .* at most 1e\+08"),
    (("simulate", "--ts", "1e-7"), r"--t-end = 80 is 8e\+08 samples of --ts = 1e-07"),
    (("batch", "--runs", "2", "--controller", "pid", "--out", "x", "--chunk-size", "1000000000000"),
     r"--chunk-size must be an integer in \[1, 1000000000\]"),
    (("batch", "--runs", "2", "--controller", "pid", "--out", "x", "--vary", "lag=-0.01:0.05"),
     r"range of lag \[-0.01, 0.05\] is not allowed: .*lag must be in \[0, inf\)"),
    (("batch", "--runs", "2", "--controller", "pid", "--out", "x", "--vary", "lookahead=-0.1:0.1"),
     r"range of lookahead \[-0.1, 0.1\] is not allowed"),
], ids=["t-end-huge", "ts-tiny", "chunk-size", "lag-negative", "lookahead-range"])
def test_sizes_and_counts_are_refused_up_front(args, match, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ismc.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert re.search(match, proc.stderr), proc.stderr
    assert not (tmp_path / "x").exists()  # nothing written


def test_a_record_that_does_not_fit_in_memory_is_refused_before_running(monkeypatch):
    import ismc.resources as res
    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.simulate import simulate
    monkeypatch.setattr(res, "available_memory", lambda: 10**4)
    with pytest.raises(ParameterError, match=r"record=True for 1600 samples needs about .* use record=False"):
        simulate(paper_experiment("pid", "ideal"))
    assert simulate(paper_experiment("pid", "ideal", t_end=1.0), record=False).status == "ok"


@pytest.mark.parametrize("name", ["pid", "ismc"])
@pytest.mark.parametrize("command", ["torque", "speed"])
def test_impossible_measurements_give_a_safe_stop_never_a_nan_command(name, command):
    import numpy as np
    from ismc.simulation.step import StepController
    step = StepController(make_controller(name, command=command), FigureEight(), ts=0.05)
    state = step.init(0.0, (0.0,) * 5)
    for m in [(0, 0, 0, 1e300, 1e300), (0, 0, 0, 0, 1e200), (0, 0, 0, 1e154, 1e154), (0, 0, 0, 2e3, 0)]:
        cmd, new, info = step.update(0.0, m, state)
        assert info["safe_stop"] and np.all(cmd == 0.0), (m, cmd)
        assert new.law == state.law  # the unusable sample does not advance the law
    cmd, _, info = step.update(0.0, (0.0, 0.0, 0.0, 0.1, 0.0), state)
    assert not info["safe_stop"] and np.all(np.isfinite(cmd)) and np.any(cmd != 0.0)


def test_the_simulator_marks_a_safe_stop():
    from ismc.experiments.parameters import vary
    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.simulate import simulate
    r = simulate(vary(paper_experiment("pid", "ideal", t_end=1.0), {"kp": 1e308}))
    assert r.status == "safe-stop" and r.samples_done < 20


def test_a_new_law_adopts_the_validation_with_one_decorator():
    """What a law or layer module written as a plain dataclass gets from `@params` alone:
    plain annotations are checked, its own check_* calls still raise one line."""
    from ismc.errors import check_positive
    from ismc.schema import params

    @params
    class SuperTwisting:
        alpha: float = 1.5
        steps: int = 3
        adaptive: bool = False

        def __post_init__(self):
            check_positive("alpha", self.alpha)

    assert SuperTwisting(alpha=2).alpha == 2.0
    for kwargs, match in [({"alpha": "2"}, r"SuperTwisting.alpha must be a finite number, got '2'"),
                          ({"alpha": math.nan}, r"SuperTwisting.alpha must be a finite number, got nan"),
                          ({"alpha": -1.0}, r"^alpha must be in \(0, inf\), got -1$"),
                          ({"steps": True}, r"SuperTwisting.steps must be an integer, got True"),
                          ({"adaptive": "no"}, r"SuperTwisting.adaptive must be true or false, got 'no'"),
                          ({"beta": 1.0}, r"SuperTwisting has no field 'beta'")]:
        with pytest.raises(ParameterError, match=match):
            SuperTwisting(**kwargs)


def test_substeps_are_bounded_and_a_negligible_lag_is_no_lag():
    """A config asking for more than MAX_SUBSTEPS RK4 substeps per sample is refused up front;
    a lag in (0, NEGLIGIBLE_LAG) is simulated as NEGLIGIBLE_LAG (bit for bit), so a campaign can
    draw the lag from 0 (the judging campaign of issue 8: lag 0-50 ms); h <= lag / 2 above it."""
    import numpy as np

    from ismc.experiments.parameters import draw_configs, vary
    from ismc.experiments.scenarios import paper_experiment
    from ismc.models.layers.actuator import NEGLIGIBLE_LAG
    from ismc.simulation.simulate import simulate
    from ismc.simulation.timing import MAX_SUBSTEPS
    with pytest.raises(ParameterError, match=rf"at most {MAX_SUBSTEPS} are allowed"):
        _ = SimulationConfig(max_step=1e-9).timing
    base = paper_experiment("pid", "koala-lab", t_end=2.0)
    floor = vary(base, {"lag": NEGLIGIBLE_LAG})
    tiny = vary(base, {"lag": 1e-9})
    assert floor.timing[0] == tiny.timing[0] == 1000  # 0.05 s / (0.1 ms / 2)
    assert tiny.plant.actuator.has_lag and tiny.plant.actuator.simulated_lag == NEGLIGIBLE_LAG
    np.testing.assert_array_equal(simulate(tiny).record, simulate(floor).record)
    assert not vary(base, {"lag": 0.0}).plant.actuator.has_lag
    draw_configs(base, {"lag": (0.0, 0.05)}, 2, seed=11)  # the whole range is accepted
