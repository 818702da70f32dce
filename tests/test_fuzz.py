"""Property-based tests (hypothesis): configs, CLI arguments and step-API inputs, fuzzed. Each
input either is refused with one ParameterError line (or exit code 2 and one line) that names
the field or flag, or gives a finite result."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ismc.cli import main
from ismc.control.laws import ISMC, PID, Controller
from ismc.errors import ParameterError
from ismc.experiments.parameters import PARAMETERS, vary
from ismc.experiments.scenarios import paper_experiment
from ismc.models.layers import Actuator, Disturbance, Friction, Link, Sensors, SpeedInterface
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams
from ismc.references.trajectories import Circle, FigureEight, Line
from ismc.simulation.config import SimulationConfig
from ismc.simulation.simulate import simulate
from ismc.simulation.step import StepController

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CLASSES = [RobotParams, Friction, Actuator, Sensors, Link, SpeedInterface, Disturbance, PID, ISMC, Controller,
           FigureEight, Circle, Line, Plant, SimulationConfig]

nasty_floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(
    [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 1e308, 5e-324, -1.0, 0.5, 2.0]))
values = st.one_of(nasty_floats, st.integers(min_value=-10**20, max_value=10**20), st.booleans(), st.none(),
                   st.text(max_size=5), st.lists(st.floats(), max_size=4), st.sampled_from(["inf", "3.6", "sat"]))


def _one_line(msg: str) -> None:
    assert "\n" not in msg and msg.strip() == msg and 0 < len(msg) < 400, msg


@SETTINGS
@given(cls=st.sampled_from(CLASSES), data=st.data())
def test_a_fuzzed_field_is_refused_naming_it_or_kept_as_a_valid_value(cls, data):
    names = [f.name for f in dataclasses.fields(cls)]
    name = data.draw(st.sampled_from(names + ["not_a_field"]))
    value = data.draw(values)
    try:
        obj = cls(**{name: value})
    except ParameterError as exc:
        msg = str(exc)
        _one_line(msg)
        assert isinstance(exc, ValueError)
        # the message names the field, or (cross-field checks) the fields it relates
        assert name in msg or cls.__name__ in msg, msg
        return
    got = getattr(obj, name)
    assert not isinstance(value, str) or isinstance(got, str)  # never a string turned into a number
    if isinstance(got, float):
        assert not isinstance(value, bool) and not math.isnan(got)
        assert math.isfinite(got) or math.isinf(value)


@SETTINGS
@given(data=st.data())
def test_fuzzed_campaign_values_are_refused_or_give_finite_runs(data):
    """vary() with drawn values: a one-line refusal naming the parameter, or a run whose
    status is known and whose commands and metrics are finite (a safe stop commands zero)."""
    base = paper_experiment(data.draw(st.sampled_from(["pid", "ismc"])), data.draw(st.sampled_from(["ideal", "koala-lab"])),
                            t_end=1.0)
    names = data.draw(st.lists(st.sampled_from([n for n in PARAMETERS if n not in ("gain", "c1", "c2", "boundary_layer")]
                                               + ["gain", "c1"]), min_size=1, max_size=3, unique=True))
    values = {n: data.draw(st.one_of(nasty_floats, st.floats(-10, 10))) for n in names}
    try:
        cfg = vary(base, values)
    except ParameterError as exc:
        _one_line(str(exc))
        return
    result = simulate(cfg)
    assert result.status in ("ok", "diverged", "non-finite", "runaway", "safe-stop")
    done = result.samples_done
    assert np.all(np.isfinite(result.command[:done])), result.status
    if result.status == "ok":
        assert all(math.isfinite(v) or k.endswith("after_transient_m") or k in ("max_abs_s", "rms_s")
                   for k, v in result.kernel_metrics.items()), result.kernel_metrics


_steppers = {}


def _stepper(name, command):
    key = (name, command)
    if key not in _steppers:
        from ismc.control.controller import make_controller
        _steppers[key] = StepController(make_controller(name, command=command, speed_limit=0.6 if command == "speed" else math.inf),
                                        FigureEight(), ts=0.05)
    return _steppers[key]


@SETTINGS
@given(name=st.sampled_from(["pid", "ismc", "ismc-sign"]), command=st.sampled_from(["torque", "speed"]),
       t=st.one_of(nasty_floats, st.integers(-5, 5), st.booleans(), st.text(max_size=3)),
       m=st.one_of(st.lists(nasty_floats, min_size=5, max_size=5), st.lists(st.floats(-5, 5), min_size=5, max_size=5),
                   st.lists(st.floats(-5, 5), min_size=0, max_size=7)))
def test_the_step_api_refuses_naming_t_or_the_measurement_or_commands_finite_values(name, command, t, m):
    step = _stepper(name, command)
    try:
        state = step.init(0.0, (0.0, 0.0, 0.0, 0.0, 0.0))
        cmd, state, info = step.update(t, m, state)
    except ParameterError as exc:
        msg = str(exc)
        _one_line(msg)
        assert msg.startswith(("t ", "measurement ")), msg
        return
    assert np.all(np.isfinite(cmd)), (t, m, cmd)
    if info["safe_stop"]:
        assert np.all(cmd == 0.0)
    # the state it returns is accepted again: a safe stop never poisons the next sample
    cmd2, _, _ = step.update(0.05, (0.0, 0.0, 0.0, 0.0, 0.0), state)
    assert np.all(np.isfinite(cmd2))


T_END = ["0.5", "1", "2", "1e308", "-1", "nan", "inf", "0", "abc", "1.02", "", "1e-9", "0x10"]
TS = ["0.05", "0.01", "0.1", "1e-7", "0", "-0.05", "nan", "1e308", "x", "0.04", "1e-300"]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(t_end=st.sampled_from(T_END), ts=st.sampled_from(TS), seed=st.sampled_from(["0", "-1", "2", "1.5", "9" * 20]),
       controller=st.sampled_from(["pid", "ismc", "lqr"]))
def test_fuzzed_simulate_arguments_exit_2_with_one_line_naming_the_flag_or_run(t_end, ts, seed, controller):
    import contextlib
    import io
    args = ["simulate", "--controller", controller, "--t-end", t_end, "--ts", ts, "--seed", seed]
    out_buf, err_buf = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out_buf), contextlib.redirect_stderr(err_buf):
        try:
            code = main(args)
        except SystemExit as exc:
            code = exc.code
    out, err = out_buf.getvalue(), err_buf.getvalue()
    # a kernel not yet in the cache announces its compile on stderr; that line is not an error
    err = "".join(line for line in err.splitlines(keepends=True) if not line.startswith("ismc: compiling"))
    if code == 2:
        _one_line(err.strip())
        assert "Traceback" not in err
        assert any(flag in err for flag in ("--t-end", "--ts", "--seed", "--controller")), err
    else:
        assert code in (0, 1) and err == "", err
        assert "max |e| whole run [cm]" in out


def test_an_absurd_control_period_is_refused_naming_ts():
    """Found by the fuzzer above: with ts = 1e308 the substep count ts / max_step overflows to inf;
    the refusal said "inf per sample" and named only max_step. It names --ts and says a number."""
    import contextlib
    import io
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exc:
        main(["simulate", "--controller", "pid", "--t-end", "1e308", "--ts", "1e308"])
    assert exc.value.code == 2
    line = err.getvalue().strip().splitlines()[-1]
    assert "--ts = 1e+308 s would need more than 1e+308 per sample" in line, line
    assert "a ts of at most 100 s keeps h <= 0.01 s" in line and "inf" not in line, line


def test_a_grip_that_underflows_is_refused_in_one_line():
    """Found by the campaign fuzzer: mu = 5e-324 passes mu >= 0, but mu middle_share m g underflows
    to 0 N and the contact's time constant divided by it. Refused in one line, naming mu."""
    from ismc.errors import ParameterError
    from ismc.experiments.parameters import vary
    from ismc.experiments.scenarios import paper_experiment
    with pytest.raises(ParameterError, match=r"^Traction\.mu 4\.94066e-324 with middle_share 0\.166667 and "
                                             r"weight 35\.316 N gives a middle wheel no grip"):
        vary(paper_experiment("pid", "ideal"), {"mu": 5e-324})
    assert vary(paper_experiment("pid", "ideal"), {"mu": 1e-300}).plant.traction.mu == 1e-300  # tiny, not 0
