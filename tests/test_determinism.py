"""Determinism: same configuration, same bits; the seed is the only source of randomness; the step
API (StepController) computes the compiled loop's commands bit for bit from the same measurements.

Run over every registered scenario (experiments.scenarios.SCENARIOS) and every registered law
(control.registry), each
also with its measurements degraded (encoders, delay, noise) and a random disturbance, and with
the wheel-speed interface, so that every controller-state path (sigma, mu, speed command) is hit.
A law that runs only on speed robots (its module's COMMANDS, the velocity-level laws) runs the
torque scenarios through their speed-interface variants only.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ismc.control.registry import commands, law_names
from ismc.experiments.scenarios import SCENARIOS, paper_experiment
from ismc.models.layers import Disturbance, Link, Sensors, SpeedInterface, quantize_speed
from ismc.references.trajectories import Circle, Line
from ismc.simulation.config import SimulationConfig
from ismc.simulation.simulate import simulate
from ismc.simulation.step import StepController

CONTROLLERS = law_names()
T_END = 20.0  # 400 samples: long enough for the transient, saturation and noise to matter


def _bits(a):
    """The raw bits of a float array: equality here is bit identity (NaN == NaN, -0.0 != 0.0)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _same_bits(a, b):
    return a.shape == b.shape and np.array_equal(_bits(a), _bits(b))


def _noisy(cfg: SimulationConfig, seed: int = 12345, *, delay: int = 0) -> SimulationConfig:
    """cfg with encoders, Gaussian noise on every channel, a random (multisine) disturbance drawn
    from the run's stream and, if delay > 0, a measurement delay of that many samples. A delay
    also gets a 0.3 N m torque limit (plant and controller): without one the paper's gains with
    encoder-differenced velocities and a delay diverge on the ideal plant (see the report)."""
    sensors = Sensors(encoder_ppr=5850, position_noise=2e-3, heading_noise=5e-3,
                      speed_noise=5e-3, yaw_rate_noise=1e-2)
    link = dataclasses.replace(cfg.plant.link, delay_samples=delay)
    dist = Disturbance(kind="random", amplitude_right=0.02, amplitude_left=0.015, bandwidth=0.5)
    plant = dataclasses.replace(cfg.plant, sensors=sensors, link=link, disturbance=dist)
    ctrl = cfg.controller
    if delay > 0:
        limit = min(0.3, plant.actuator.torque_limit)
        plant = dataclasses.replace(plant, actuator=dataclasses.replace(plant.actuator, torque_limit=limit))
        ctrl = dataclasses.replace(ctrl, torque_limit=min(limit, ctrl.torque_limit))
    return cfg.replace(plant=plant, controller=ctrl, seed=seed)


def _speed(cfg: SimulationConfig, loop: str, law=None) -> SimulationConfig:
    """cfg behind a wheel-speed interface with on-board loop `loop` (and with `law` if given: a
    speed-only law cannot sit in cfg's torque controller even for a moment)."""
    si = SpeedInterface(enabled=True, loop=loop)
    plant = dataclasses.replace(cfg.plant, speed_interface=si)
    ctrl = dataclasses.replace(cfg.controller, command="speed", speed_limit=si.speed_limit,
                               law=cfg.controller.law if law is None else law)
    return cfg.replace(plant=plant, controller=ctrl)


def _runs_on(name: str, scenario: str) -> bool:
    """Whether law `name` runs on `scenario` as it is (a speed-only law needs a speed plant)."""
    return "torque" in commands(name) or SCENARIOS[scenario]().speed_interface.enabled


def _base(name: str, scenario: str) -> SimulationConfig:
    """The paper's experiment of `name` on `scenario`, or, for a speed-only law on a torque
    scenario, the scenario behind the on-board PI speed loop."""
    if _runs_on(name, scenario):
        return paper_experiment(name, scenario, t_end=T_END)
    from ismc.experiments.scenarios import paper_law
    return _speed(paper_experiment("pid", scenario, t_end=T_END), "pi", law=paper_law(name))


#: Every law on koala-lab and koala-speed (a torque and a speed robot); the paper's two laws on
#: every scenario. Each (law, layers) pair is a compiled kernel of its own (~5-10 s of compile on
#: a cold cache): all laws on all scenarios would be ~250 of them, too long for one CI run, and a
#: law's code is the same whatever the plant's layers.
EVERY_LAW_ON = ("koala-lab", "koala-speed")


def _configs():
    from ismc.experiments.scenarios import paper_law
    for scenario in SCENARIOS:
        names = CONTROLLERS if scenario in EVERY_LAW_ON else ("pid", "ismc")
        for name in names:
            variants = scenario == "koala-lab" or name in ("pid", "ismc")  # koala-speed: its own loop
            if _runs_on(name, scenario):
                base = paper_experiment(name, scenario, t_end=T_END)
                yield f"{scenario}-{name}", base
                if not variants:
                    continue
                yield f"{scenario}-{name}-noisy", _noisy(base)
                yield f"{scenario}-{name}-noisy-delay2", _noisy(base, delay=2)
                law = None
            else:
                if not variants:
                    continue
                base = paper_experiment("pid", scenario, t_end=T_END)
                law = paper_law(name)
            yield f"{scenario}-{name}-speed-pi-noisy-delay1", _noisy(_speed(base, "pi", law), delay=1)
            yield f"{scenario}-{name}-speed-lag", _speed(base, "lag", law)


CONFIGS = dict(_configs())


@pytest.mark.parametrize("key", list(CONFIGS))
def test_same_config_gives_the_same_bits(key):
    cfg = CONFIGS[key]
    a = simulate(cfg)
    # an unrelated run in between must not leak state (RNG, odometry, delay buffer) into the next
    simulate(_noisy(paper_experiment("ismc", "ideal", t_end=2.0), seed=99))
    np.random.seed(4321)  # numpy's global stream is not the run's stream either
    b = simulate(cfg)
    assert a.status == b.status == "ok"
    assert a.samples_done == b.samples_done == round(T_END / cfg.ts)
    assert _same_bits(a.record, b.record)
    assert a.kernel_metrics.keys() == b.kernel_metrics.keys()
    assert _same_bits(np.array(list(a.kernel_metrics.values())), np.array(list(b.kernel_metrics.values())))


@pytest.mark.parametrize("scenario", list(SCENARIOS))
@pytest.mark.parametrize("name", CONTROLLERS)
def test_the_seed_changes_a_noisy_run_and_nothing_else(scenario, name):
    base = _base(name, scenario)
    a = simulate(_noisy(base, seed=1))
    b = simulate(_noisy(base, seed=2))
    # noise and the random disturbance differ from the first sample on
    assert not np.array_equal(a.measurement[0], b.measurement[0])
    assert np.max(np.abs(a.state - b.state)) > 1e-6
    # without noise and random disturbance the seed has nothing to act on
    c = simulate(base.replace(seed=1))
    d = simulate(base.replace(seed=987654321))
    assert _same_bits(c.record, d.record)


def _replay(cfg, r):
    """StepController.update fed the record's measurement column at each t_k: its commands (for
    the speed interface, after the robot's quantization to command units), s and saturation flags."""
    step = StepController(cfg.controller, cfg.reference, ts=cfg.ts)
    state = step.init(r.t[0], r.measurement[0])
    si = cfg.plant.speed_interface
    commands = np.empty_like(r.command)
    sliding = np.empty_like(r.sliding)
    saturated = np.empty(len(r.t), dtype=bool)
    for k, t in enumerate(r.t):
        cmd, state, info = step.update(t, r.measurement[k], state)
        if si.enabled:
            cmd = quantize_speed(cmd, si.unit, si.max_units) * si.unit
        commands[k] = cmd
        sliding[k] = info["s"]
        saturated[k] = info["saturated"]
    return commands, sliding, saturated


@pytest.mark.parametrize("key", list(CONFIGS))
def test_step_api_reproduces_the_compiled_loop_bit_for_bit(key):
    """Feed the record's measurement column (what the controller saw, after encoders, noise and
    delay) to StepController.update at each t_k: the command must equal the record's, bit for bit
    (for the speed interface, after the robot's quantization to command units), and so must the
    sliding variable and the saturation flag."""
    cfg = CONFIGS[key]
    r = simulate(cfg)
    assert r.status == "ok"
    commands, sliding, saturated = _replay(cfg, r)
    assert _same_bits(commands, r.command)
    assert _same_bits(sliding, r.sliding)
    np.testing.assert_array_equal(saturated, r.saturated)


def test_step_api_detects_a_changed_measurement():
    """Guard for the test above: the replay is sensitive, one perturbed sample changes commands."""
    cfg = CONFIGS["ideal-ismc"]
    r = simulate(cfg)
    step = StepController(cfg.controller, cfg.reference, ts=cfg.ts)
    state = step.init(0.0, r.measurement[0])
    differs = False
    for k, t in enumerate(r.t[:50]):
        meas = r.measurement[k].copy()
        if k == 10:
            meas[0] += 1e-9
        cmd, state, _ = step.update(t, meas, state)
        differs |= not np.array_equal(cmd, r.command[k])
    assert differs


@pytest.mark.parametrize("reference", [Circle(radius=0.4, period=20.0), Line(velocity_x=0.1, velocity_y=0.05)],
                         ids=["circle", "line"])
def test_step_api_follows_every_reference_kind_bit_for_bit(reference):
    """The replay above on the other analytic references (every CONFIGS run is the eight): the
    step API evaluates the reference kind stored in the packed vector (slot N_REF - 1), as the
    loop does; reading any other slot (past the end of an analytic reference's 7) gives other
    commands."""
    cfg = paper_experiment("pid", "ideal", t_end=4.0, reference=reference)
    r = simulate(cfg)
    assert r.status == "ok" and _same_bits(_replay(cfg, r)[0], r.command)


def test_the_record_is_read_only():
    r = simulate(CONFIGS["ideal-pid"])
    with pytest.raises(ValueError):
        r.record[0, 0] = 1.0


@pytest.mark.parametrize("delay", [1, 3])
def test_the_controller_sees_the_delayed_measurement(delay):
    """With exact sensors and delay_samples = d, what the controller saw at t_k (the record's
    measurement column, the input of the replay above) is the true state at t_{k-d} (at t_0 for
    the first d samples), bit for bit. Torque-limited plant so the delayed loop stays bounded."""
    base = paper_experiment("ismc", "koala-lab", t_end=T_END)
    cfg = base.replace(plant=dataclasses.replace(base.plant, sensors=Sensors(), link=Link(delay_samples=delay)))
    r = simulate(cfg)
    assert r.status == "ok"
    truth = r.state[:, :5]
    assert _same_bits(r.measurement[delay:], truth[:-delay])
    for k in range(delay):
        assert _same_bits(r.measurement[k], truth[0])
    assert not np.array_equal(r.measurement[delay + 5], truth[delay + 5])
