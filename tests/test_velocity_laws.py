"""The velocity-level laws (velocity-pi, velocity-ismc): the kinematic loop's closed form on an
ideal speed actuator, the sliding variable from s(0) = 0 and inside its layer on koala-speed,
the refusal of torque plants, the command stage, and koala-speed's numbers."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ismc.control import registry
from ismc.control.command import velocity_command
from ismc.control.controller import Controller, make_controller
from ismc.control.laws.velocity_ismc import VelocityISMC
from ismc.control.laws.velocity_pi import VelocityPI
from ismc.control.linearization import output, sampled_output_velocity, sampled_velocity_setpoint
from ismc.errors import ParameterError
from ismc.experiments.scenarios import paper_experiment
from ismc.models.layers import SpeedInterface
from ismc.models.plant import Plant
from ismc.references.trajectories import FigureEight
from ismc.simulation.config import SimulationConfig
from ismc.simulation.packing import controller_record, kernel_key
from ismc.simulation.simulate import simulate

VELOCITY_LAWS = ("velocity-pi", "velocity-ismc")


def _kinematic(law, *, t_end=10.0, offset=(0.02, -0.01)):
    """The ideal Koala behind an (almost) ideal speed actuator: rim speeds follow the set-point
    as a 0.1-ms lag, 1 um/s units; exact sensors. It starts on the eight's heading and speed
    with its output point `offset` [m] off the reference."""
    ref = FigureEight()
    yd, dyd, _ = ref.evaluate(0.0)
    theta = math.atan2(dyd[1], dyd[0])
    L = 0.1
    px = yd[0] + offset[0] - L * math.cos(theta)
    py = yd[1] + offset[1] - L * math.sin(theta)
    si = SpeedInterface(enabled=True, loop="lag", lag_time=1e-4, unit=1e-6, max_units=10**6)
    ctrl = Controller(law=law, lookahead=L, command="speed", speed_limit=si.speed_limit)
    return SimulationConfig(plant=Plant(speed_interface=si), controller=ctrl, reference=ref, ts=0.05,
                            t_end=t_end, initial_pose=(px, py, theta),
                            initial_velocity=(math.hypot(dyd[0], dyd[1]), 0.0))


@pytest.mark.parametrize("law", [VelocityPI(ki=0.0), VelocityISMC(pi=VelocityPI(ki=0.0))],
                         ids=["velocity-pi", "velocity-ismc"])
def test_the_kinematic_loop_decays_as_the_closed_form_at_every_sample(law):
    """With ki = 0 and the on-board loop ideal, e' = -kp e: e(t_k) = e(0) exp(-kp t_k) per
    channel, at every sample (the law's per-sample gain, chord inversion and mid-sample
    feedforward are what make it exact there). Tolerance 2e-5 m on a 2.2-cm start (measured
    6e-6 m): what the 0.1-ms lag and the O(Ts^2) feedforward leave. The same law without the sampled design, the
    forward-Euler decay (1 - kp Ts)^k, misses the closed form by up to 1.7e-4 m here."""
    r = simulate(_kinematic(law))
    assert r.status == "ok"
    kp = law.kp if isinstance(law, VelocityPI) else law.pi.kp
    e0 = r.error[0]
    closed = e0[None, :] * np.exp(-kp * r.t)[:, None]
    assert np.max(np.abs(r.error - closed)) < 2e-5
    euler = e0[None, :] * ((1.0 - kp * 0.05) ** np.arange(len(r.t)))[:, None]
    assert np.max(np.abs(euler - closed)) > 1.5e-4  # the tolerance tells the two apart
    if isinstance(law, VelocityISMC):  # no disturbance: s stays at its start, 0, to the same order
        assert np.max(np.abs(r.sliding)) < 2e-5


def test_sampled_setpoint_inverts_the_held_arc():
    """The (v, omega) held for Ts moves the output by Ts nu (the arc's chord, integrated here
    in closed form); the continuous inverse D^-1 nu misses by omega Ts / 2 of the speed."""
    L, ts, th = 0.1, 0.05, 0.7
    for nu in ((0.3, 0.1), (-0.2, 0.35), (0.05, -0.4)):
        v, w = sampled_velocity_setpoint(th, nu[0], nu[1], L, ts)
        x1 = v / w * (math.sin(th + w * ts) - math.sin(th))   # exact unicycle arc from (0, 0, th)
        y1 = -v / w * (math.cos(th + w * ts) - math.cos(th))
        y0 = np.array(output(0.0, 0.0, th, L))
        moved = (np.array(output(x1, y1, th + w * ts, L)) - y0) / ts
        np.testing.assert_allclose(moved, nu, atol=1e-6)
        np.testing.assert_allclose(sampled_output_velocity(th, v, w, L, ts), nu, atol=1e-6)


@pytest.fixture(scope="module")
def speed_runs():
    return {n: simulate(paper_experiment(n, "koala-speed")) for n in VELOCITY_LAWS}


def test_velocity_ismc_starts_on_its_sliding_surface_and_stays_in_its_layer(speed_runs):
    r = speed_runs["velocity-ismc"]
    phi = r.config.controller.law.boundary_layer
    assert np.all(r.sliding[0] == 0.0)  # mu(0) = -e(0) exactly
    late = r.t >= 40.0
    s = np.abs(r.sliding[late])
    assert np.max(s) < 0.25 * phi  # measured 0.21 cm against phi = 2.5 cm
    assert np.sqrt(np.mean(s ** 2)) < 0.1 * phi
    assert not np.any(r.saturated[late])


def test_koala_speed_regression(speed_runs):
    """Measured on this commit (koala-speed, paper's experiment, max error t >= 40 s): velocity PI
    0.54 cm, velocity ISMC 0.12 cm, torque total variation 3.0 N m for both (the torque-level
    PID / ISMC on the same path: 0.19 / 0.13 cm, 3.2 / 5.0 N m). Tolerances as in
    test_speed_path: 0.05 cm and 50 % of the variation."""
    m = {k: r.kernel_metrics for k, r in speed_runs.items()}
    assert all(r.status == "ok" for r in speed_runs.values())
    assert 100 * m["velocity-pi"]["max_error_after_transient_m"] == pytest.approx(0.54, abs=0.05)
    assert 100 * m["velocity-ismc"]["max_error_after_transient_m"] == pytest.approx(0.12, abs=0.05)
    # the targets: the ISMC under 1 cm and not worse than its nominal law
    assert m["velocity-ismc"]["max_error_after_transient_m"] < 0.01
    assert m["velocity-ismc"]["max_error_after_transient_m"] < m["velocity-pi"]["max_error_after_transient_m"]
    for k in VELOCITY_LAWS:
        assert m[k]["torque_total_variation"] == pytest.approx(3.0, rel=0.5)


@pytest.mark.parametrize("name", VELOCITY_LAWS)
def test_a_velocity_law_on_a_torque_plant_is_one_clear_line(name):
    with pytest.raises(ParameterError) as err:
        paper_experiment(name, "koala-lab")
    msg = str(err.value)
    assert "\n" not in msg and name in msg and "speed interface" in msg
    with pytest.raises(ParameterError) as err:
        Controller(law=registry.default_law(name), command="torque")
    msg = str(err.value)
    assert "\n" not in msg and name in msg and "command = 'torque'" in msg
    # a speed controller with a torque plant: the config's own mismatch check
    with pytest.raises(ParameterError, match="speed_interface.enabled"):
        SimulationConfig(controller=make_controller(name))
    assert registry.commands(name) == ("speed",)
    assert make_controller(name).command == "speed"


def test_velocity_laws_take_their_own_command_stage():
    """The kernel key's command mode follows the law: 1 for a torque-level law on a speed robot,
    2 for a velocity-level one (the set-point is the law's output, not an integral of it)."""
    assert kernel_key(paper_experiment("ismc", "koala-speed")).command == 1
    assert kernel_key(paper_experiment("velocity-ismc", "koala-speed")).command == 2
    assert kernel_key(paper_experiment("ismc", "koala-lab")).command == 0


def test_velocity_command_sends_the_set_point_and_scales_it_to_the_speed_limit():
    ctrl = dataclasses.replace(paper_experiment("velocity-pi", "koala-speed").controller, speed_limit=0.3)
    cp = controller_record(ctrl, 0.05).view(np.recarray)[()]  # a record read by field name
    r, l, v, w, scale = velocity_command(cp, 0.2, 0.5)
    half = 0.5 * ctrl.nominal.axle_length
    assert (r, l, v, w, scale) == pytest.approx((0.2 + half * 0.5, 0.2 - half * 0.5, 0.2, 0.5, 1.0))
    r, l, v, w, scale = velocity_command(cp, 0.4, 1.0)  # rim 0.55 m/s: scaled, direction kept
    assert max(abs(r), abs(l)) == pytest.approx(0.3)
    assert w / v == pytest.approx(2.5) and scale == pytest.approx(0.3 / (0.4 + half))


def test_parameters_are_checked_one_line():
    with pytest.raises(ParameterError, match="kp"):
        VelocityPI(kp=0.0)
    with pytest.raises(ParameterError, match="ki"):
        VelocityPI(ki=-1.0)
    with pytest.raises(ParameterError, match="boundary_layer"):
        VelocityISMC(boundary_layer=0.0)
    with pytest.raises(ParameterError, match="switching"):
        VelocityISMC(switching="tanh")
    with pytest.raises(ParameterError, match="pi must be a VelocityPI"):
        VelocityISMC(pi=1.0)
