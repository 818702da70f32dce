"""Tests that would catch a wrong line (issue 11 part 7): the numerics that a sample of
hand-made mutations showed unchecked, each against an independent computation or a value
derived by hand, not against the code's own output.

(a) the secondary metrics (IAE, torque total variation, energy, peak torque, saturated
fraction, max |s|, RMS s) recomputed with numpy from the recorded trajectory;
(b) the command stage's scaling to the torque and speed limits, the on-board PI's and the
firmware PID's anti-windup, the ISMC's integral fed the realized z0, at hand-derived values;
(c) the per-channel sensor noise: the sample standard deviation of each channel against its
configured sigma, and the kernel's draws against numpy's legacy generator;
(d) the references' positions at known instants (the circle's centre and phase, the eight's
centre and amplitudes, the line's start and velocity);
(e) the layers' compile-time switches, bounds and documented defaults, the disturbance's draws,
the sampled output velocity against the exact arc;
(f) the stop of a run at the sample whose error or speed crosses its limit;
(g) the safe stop on an implausible measurement, the default disturbance.

These run first in `make mutation` (mutation/test_command.py), the pure-Python calls of the
`jitable` laws (no compilation) before the few closed-loop runs.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ismc.control.traction_control import TractionControl

from ismc.control.command import limit_scale, speed_command, torque_command, velocity_command
from ismc.control.controller import Controller
from ismc.control.laws.ismc import ISMC, advance_mu, initial_mu, sliding_terms, switching
from ismc.control.laws.ismc import NAMES as ISMC_NAMES
from ismc.control.laws.pid import PID
from ismc.control.linearization import sampled_output_velocity, sampled_velocity_setpoint
from ismc.errors import ParameterError
from ismc.experiments.scenarios import SCENARIOS, paper_experiment
from ismc.models.layers import (DIST_NONE, DIST_RANDOM, DIST_SINE, DIST_STEP, MAX_DELAY_SAMPLES, Actuator,
                                Disturbance, Friction, Link, Sensors, SpeedInterface, firmware_pid,
                                pi_torque, voltage_torque)
from ismc.models.layers.speed_interface import SPEED_LAG, SPEED_OFF, SPEED_PI, SPEED_PID
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams, force_moment
from ismc.references.trajectories import CIRCLE, Circle, FigureEight, Line, evaluate_reference
from ismc.simulation import layout as LAYOUT
from ismc.simulation.config import SimulationConfig, start_on_reference
from ismc.simulation.metrics import METRIC_NAMES, N_ACC, N_METRICS, acc_finalize, acc_update, compute_metrics, fold_record
from ismc.simulation.packing import controller_record, kernel_seed
from ismc.simulation.simulate import simulate
from ismc.simulation.step import StepController

TS = 0.05


def _cp(ctrl: Controller, ts: float = TS):
    """The controller record the kernel reads (by field name), for pure-Python calls of the laws."""
    return controller_record(ctrl, ts).view(np.recarray)[()]


# --------------------------------------------------------------------------- (d) references

def test_circle_positions_show_its_centre_radius_phase_and_direction():
    """y_d(t) = c + r (cos(phi0 + 2 pi t / T), sin(phi0 + 2 pi t / T)): with phi0 = pi / 2 the
    start is straight above the centre, a quarter turn later (counter-clockwise) to its left,
    half a turn later below it. Tolerance: a few ulps of the trigonometry at these arguments."""
    c = Circle(center_x=0.3, center_y=-1.2, radius=1.7, period=31.0, phase=0.5 * math.pi)
    t = np.array([0.0, 31.0 / 4, 31.0 / 2, 3 * 31.0 / 4, 31.0])
    y, y1, _ = c.evaluate(t)
    expected = [(0.3, -1.2 + 1.7), (0.3 - 1.7, -1.2), (0.3, -1.2 - 1.7), (0.3 + 1.7, -1.2), (0.3, -1.2 + 1.7)]
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-12)
    # at the top of a counter-clockwise circle the motion is towards -x at r 2 pi / T
    np.testing.assert_allclose(y1[0], (-1.7 * 2 * math.pi / 31.0, 0.0), rtol=0, atol=1e-12)
    # phase 0 starts on the +x side of the centre; the phase is an angle about the centre
    y0 = Circle(center_x=0.3, center_y=-1.2, radius=1.7, period=31.0).evaluate(0.0)[0]
    np.testing.assert_allclose(y0, (2.0, -1.2), rtol=0, atol=1e-15)
    p = Circle(center_x=0.3, center_y=-1.2, radius=1.7, period=31.0, phase=0.4).evaluate(0.0)[0]
    assert math.atan2(p[1] + 1.2, p[0] - 0.3) == pytest.approx(0.4, abs=1e-14)
    assert math.hypot(p[0] - 0.3, p[1] + 1.2) == pytest.approx(1.7, abs=1e-14)


def test_figure_eight_positions_at_known_instants():
    """Eq. (30): x = c1 + a1 sin(2 pi t / T), y = c2 + a2 sin(pi t / T), here with every value
    away from the paper's (so a1, a2, c1, c2, T cannot be confused)."""
    a1, a2, T, c1, c2 = 1.3, 0.7, 23.0, -0.4, 2.1
    ref = FigureEight(amplitude_x=a1, amplitude_y=a2, period=T, center_x=c1, center_y=c2)
    t = np.array([0.0, T / 4, T / 2, 3 * T / 4, T, 3 * T / 2, 2 * T])
    h = math.sqrt(0.5)
    expected = [(c1, c2), (c1 + a1, c2 + a2 * h), (c1, c2 + a2), (c1 - a1, c2 + a2 * h), (c1, c2),
                (c1, c2 - a2), (c1, c2)]
    np.testing.assert_allclose(ref.evaluate(t)[0], expected, rtol=0, atol=1e-12)


def test_line_positions_are_start_plus_velocity_times_t():
    ref = Line(start_x=0.3, start_y=-0.2, velocity_x=-0.2, velocity_y=0.13)
    y, y1, y2 = ref.evaluate(np.array([0.0, 7.5]))
    np.testing.assert_allclose(y, [(0.3, -0.2), (0.3 - 1.5, -0.2 + 0.975)], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(y1, [(-0.2, 0.13), (-0.2, 0.13)])
    np.testing.assert_array_equal(y2, np.zeros((2, 2)))


def test_an_unknown_reference_kind_evaluates_to_nan():
    out = evaluate_reference(7, np.zeros(6), 1.0)
    assert len(out) == 6 and all(math.isnan(v) for v in out)
    assert not any(math.isnan(v) for v in evaluate_reference(CIRCLE, Circle().vector(), 1.0))


# --------------------------------------------------------------------------- (b) command stage

def test_limit_scale_is_one_factor_for_both_wheels():
    assert limit_scale(0.3, -0.1, 0.4) == 1.0
    assert limit_scale(0.3, -0.8, 0.4) == 0.5          # the larger magnitude, either sign
    assert limit_scale(-0.8, 0.3, 0.4) == 0.5
    assert limit_scale(0.4, 0.2, 0.4) == 1.0           # on the limit: already within it
    assert limit_scale(5.0, 1.0, math.inf) == 1.0


def test_torque_command_is_eq4_scaled_to_the_torque_limit():
    """Nominal Koala (m 3.6 kg, I 0.054 kg m^2, R 0.045 m, D 0.30 m), u = (0.5 m/s^2, 2 rad/s^2):
    F = m u1 = 1.8 N, M = I u2 = 0.108 N m, tau = R (F / 2 +- M / D) = (0.0567, 0.0243) N m."""
    free = _cp(Controller(law=PID(), torque_limit=0.1))
    tr, tl, u1, u2, scale = torque_command(free, 0.5, 2.0)
    assert (tr, tl) == pytest.approx((0.0567, 0.0243), rel=1e-12)
    assert (u1, u2, scale) == (0.5, 2.0, 1.0)
    tight = _cp(Controller(law=PID(), torque_limit=0.05))
    tr, tl, u1, u2, scale = torque_command(tight, 0.5, 2.0)
    s = 0.05 / 0.0567
    assert scale == pytest.approx(s, rel=1e-12)
    assert (tr, tl) == pytest.approx((0.05, 0.0243 * s), rel=1e-12)   # direction kept
    assert (u1, u2) == pytest.approx((0.5 * s, 2.0 * s), rel=1e-12)   # what was realized
    # the left wheel the larger: u2 = -2 swaps the torques, the same factor scales them
    tr, tl, _, _, scale = torque_command(tight, 0.5, -2.0)
    assert (tr, tl, scale) == pytest.approx((0.0243 * s, 0.05, s), rel=1e-12)
    # the traction limit mu share m g R of the nominal model, when it is the smaller one
    grip = Controller(law=PID(), torque_limit=0.3, traction_mu=0.05, driven_share=0.25)
    assert grip.wheel_torque_limit == pytest.approx(0.05 * 0.25 * 3.6 * 9.81 * 0.045, rel=1e-12)
    tr, _, _, _, _ = torque_command(_cp(grip), 0.5, 2.0)
    assert tr == pytest.approx(0.05 * 0.25 * 3.6 * 9.81 * 0.045, rel=1e-12)


def _speed_cp(limit):
    ctrl = Controller(law=PID(), command="speed", speed_limit=limit, speed_lead=0.03, speed_anchor=0.5)
    return _cp(ctrl)


def test_speed_command_by_hand_within_and_beyond_the_limit():
    """Ts 0.05 s, lead 0.03 s (horizon 0.08 s), anchor 0.5, D 0.30 m, previous set-point
    (0.2, 0.5), measured (0.1, 1.0): the integration starts at w* = (0.15, 0.75)."""
    # u = (2, -3): v_cmd = 0.15 + 0.16 = 0.31, w_cmd = 0.75 - 0.24 = 0.51, rims 0.31 +- 0.0765
    got = speed_command(_speed_cp(0.4), 0.2, 0.5, 0.1, 1.0, 2.0, -3.0)
    assert got == pytest.approx((0.3865, 0.2335, 0.25, 0.60, 2.0, -3.0, 1.0), rel=1e-12)
    # u = (4, -3): v_cmd = 0.47, rims 0.5465 and 0.3935 > 0.4: both scaled by s = 0.4 / 0.5465
    r, l, v, w, ur, wr, scale = speed_command(_speed_cp(0.4), 0.2, 0.5, 0.1, 1.0, 4.0, -3.0)
    s = 0.4 / 0.5465
    assert scale == pytest.approx(s, rel=1e-12)
    assert (r, l) == pytest.approx((0.4, 0.3935 * s), rel=1e-12)
    assert (ur, wr) == pytest.approx(((0.47 * s - 0.15) / 0.08, (0.51 * s - 0.75) / 0.08), rel=1e-12)
    # the next integrated set-point advances by Ts times the realized acceleration
    assert (v, w) == pytest.approx((0.15 + TS * ur, 0.75 + TS * wr), rel=1e-12)
    # u = (4, -15): w_cmd = 0.75 - 1.2 = -0.45, rims 0.4025 and 0.5375: the left wheel sets s
    r, l, _, _, _, _, scale = speed_command(_speed_cp(0.4), 0.2, 0.5, 0.1, 1.0, 4.0, -15.0)
    s = 0.4 / 0.5375
    assert (r, l, scale) == pytest.approx((0.4025 * s, 0.4, s), rel=1e-12)


def test_velocity_command_by_hand_within_and_beyond_the_limit():
    cp = _speed_cp(0.4)
    assert velocity_command(cp, 0.2, 0.5) == pytest.approx((0.275, 0.125, 0.2, 0.5, 1.0), rel=1e-12)
    r, l, v, w, scale = velocity_command(cp, 0.5, 1.0)    # rims 0.65 and 0.35
    s = 0.4 / 0.65
    assert (r, l, v, w, scale) == pytest.approx((0.4, 0.35 * s, 0.5 * s, 1.0 * s, s), rel=1e-12)


def test_on_board_pi_holds_its_integral_beyond_the_torque_limit():
    """pi_torque(err, integral, kp, ki, limit, dt): integral + err dt, tq = kp err + ki integral;
    beyond +-limit the output is clipped and the integral is not advanced."""
    kp, ki, lim, dt = 1.5, 15.0, 0.3, 0.01
    # inside: 1.5 * 0.05 + 15 * 0.0045 = 0.1425 N m, integral advanced to 0.0045 m
    assert pi_torque(0.05, 0.004, kp, ki, lim, dt) == pytest.approx((0.1425, 0.0045), rel=1e-12)
    assert pi_torque(-0.05, -0.004, kp, ki, lim, dt) == pytest.approx((-0.1425, -0.0045), rel=1e-12)
    # beyond: 1.5 * 0.2 + 15 * 0.022 = 0.63 > 0.3: clipped, the integral stays at 0.02
    assert pi_torque(0.2, 0.02, kp, ki, lim, dt) == pytest.approx((0.3, 0.02), rel=1e-12)
    assert pi_torque(-0.2, -0.02, kp, ki, lim, dt) == pytest.approx((-0.3, -0.02), rel=1e-12)
    # exactly on the limit (binary-exact values: 2 * 0.25 = 0.5) is not beyond it: advanced
    assert pi_torque(0.25, 0.0, 2.0, 0.0, 0.5, 0.5) == (0.5, 0.125)
    assert pi_torque(-0.25, 0.0, 2.0, 0.0, 0.5, 0.5) == (-0.5, -0.125)


def test_firmware_pid_on_its_clip_still_advances_its_sum():
    """255 counts is duty 1 and not beyond +-pwm_max: the sum advances; 256 is clipped and held."""
    assert firmware_pid(1.0, 4.0, 0.0, 255.0, 0.0, 0.0, 1.0, 255) == (1.0, 5.0)
    assert firmware_pid(-1.0, 4.0, 0.0, 255.0, 0.0, 0.0, 1.0, 255) == (-1.0, 3.0)
    assert firmware_pid(1.0, 4.0, 0.0, 256.0, 0.0, 0.0, 1.0, 255) == (1.0, 4.0)
    assert firmware_pid(-1.0, 4.0, 0.0, 256.0, 0.0, 0.0, 1.0, 255) == (-1.0, 4.0)
    # the derivative acts on the error's change: 100 (3 - 1) / 4 = 50 counts
    duty, acc = firmware_pid(3.0, 0.0, 1.0, 0.0, 0.0, 100.0, 4.0, 255)
    assert (duty, acc) == (50.0 / 255, 3.0)


def test_voltage_torque_back_emf_by_hand():
    """T0 (duty - phi'/w0): 0.6 (0.25 - 3 / 12) = 0 at a quarter of the no-load speed; clipped
    at +-limit, which it reaches in reverse when the duty brakes a forward-spinning wheel."""
    assert voltage_torque(0.25, 3.0, 0.6, 12.0, 1.0) == pytest.approx(0.0, abs=1e-15)
    assert voltage_torque(0.75, 3.0, 0.6, 12.0, 1.0) == pytest.approx(0.3, rel=1e-12)
    assert voltage_torque(-0.5, 3.0, 0.6, 12.0, 0.4) == -0.4     # 0.6 (-0.75) = -0.45 -> -0.4
    assert voltage_torque(-0.5, -3.0, 0.6, 12.0, 0.4) == pytest.approx(-0.15, rel=1e-12)


def _ismc_cp(**law):
    return _cp(Controller(law=ISMC(c1=2.0, c2=0.5, gain=0.8, **law), lookahead=0.1))


def test_ismc_integral_term_is_fed_the_realized_z0_when_saturated():
    """mu_k+1 = mu_k - Ts (c1 e' + c2 (z0 - y_d'')). Heading 0, omega 0 (drift 0): a realized
    u = (0.3, -2) gives z = (u1, L u2) = (0.3, -0.2), so on a saturated sample z0 = z - z1."""
    cp = _ismc_cp()
    m = (0.0, 0.0, 0.0, 0.2, 0.0)
    r = (0.0, 0.0, 0.0, 0.0, 0.05, -0.02)
    de1, de2, z01, z02, z11, z12 = 0.1, -0.2, 1.0, -0.5, 0.4, -0.4
    free = advance_mu(cp, 0.01, 0.02, de1, de2, z01, z02, z11, z12, m, r, False, 0.3, -2.0)
    assert free == pytest.approx((0.01 - TS * (2.0 * 0.1 + 0.5 * (1.0 - 0.05)),
                                  0.02 - TS * (2.0 * -0.2 + 0.5 * (-0.5 + 0.02))), rel=1e-12)
    sat = advance_mu(cp, 0.01, 0.02, de1, de2, z01, z02, z11, z12, m, r, True, 0.3, -2.0)
    assert sat == pytest.approx((0.01 - TS * (2.0 * 0.1 + 0.5 * (0.3 - 0.4 - 0.05)),
                                 0.02 - TS * (2.0 * -0.2 + 0.5 * (-0.2 + 0.4 + 0.02))), rel=1e-12)
    # without anti-windup the saturation is ignored
    off = _cp(Controller(law=ISMC(c1=2.0, c2=0.5, pid=PID(anti_windup=False)), lookahead=0.1))
    assert advance_mu(off, 0.01, 0.02, de1, de2, z01, z02, z11, z12, m, r, True, 0.3, -2.0) == pytest.approx(free)


def test_sliding_variable_and_its_reset_by_hand():
    """At pose (0, 0, 0), v = 0.2, omega = 0 and L = 0.1: y = (0.1, 0), y' = (0.2, 0). Against
    y_d = (0.15, 0.05), y_d' = (0.1, 0.1): e = (-0.05, -0.05), e' = (0.1, -0.1), so with c1 = 2,
    c2 = 0.5: s - mu = c1 e + c2 e' = (-0.05, -0.15), and mu(0) = (0.05, 0.15) makes s(0) = 0."""
    cp = _ismc_cp(reset_on_unsaturate=True)
    m = (0.0, 0.0, 0.0, 0.2, 0.0)
    r = (0.15, 0.05, 0.1, 0.1, 0.0, 0.0)
    assert initial_mu(cp, m, r) == pytest.approx((0.05, 0.15), rel=1e-12)
    out = sliding_terms(cp, 0.0, 0.0, 0.3, -0.1, 0.0, m, r)
    assert out[2:4] == pytest.approx((-0.05 + 0.3, -0.15 - 0.1), rel=1e-12)
    out = sliding_terms(cp, 0.0, 0.0, 0.3, -0.1, 1.0, m, r)   # after a saturated sample: reset
    assert out[2:6] == pytest.approx((0.0, 0.0, 0.05, 0.15), abs=1e-15)
    # sign() and the boundary layer's sat(s / phi)
    assert [switching(x, 0.0, 0.3) for x in (-2.0, 0.0, 1e-300)] == [-1.0, 0.0, 1.0]
    assert [switching(x, 1.0, 0.3) for x in (-0.6, -0.15, 0.15, 0.3, 0.6)] == pytest.approx([-1.0, -0.5, 0.5, 1.0, 1.0])


# --------------------------------------------------------------------------- (e) switches, bounds

def test_each_layer_switch_turns_on_with_any_of_its_fields():
    """The compile-time switches decide which code is in a kernel: off by default, on as soon as
    one field asks for the layer (a switch that is always on would only cost time; one that
    stays off would drop the layer)."""
    from ismc.models.layers.actuator import NEGLIGIBLE_LAG
    assert not Friction().enabled
    for f in ("coulomb_right", "coulomb_left", "viscous_right", "viscous_left"):
        assert Friction(**{f: 1e-6}).enabled, f
    assert not Sensors().noisy and not Sensors().encoders
    for f in ("position_noise", "heading_noise", "speed_noise", "yaw_rate_noise"):
        assert Sensors(**{f: 1e-6}).noisy, f
    assert Sensors(encoder_ppr=1).encoders
    assert not Actuator().has_lag and not Actuator().has_envelope
    # any positive lag switches it on (one under NEGLIGIBLE_LAG is simulated at that floor)
    assert Actuator(lag=1e-6).has_lag and Actuator(lag=1e-6).simulated_lag == NEGLIGIBLE_LAG
    # no lag is simulated as no lag (0, not the floor), a lag above the floor as itself
    assert Actuator().simulated_lag == 0.0 and Actuator(lag=0.02).simulated_lag == 0.02
    assert Actuator(stall_torque=0.6, no_load_speed=12.0).has_envelope
    assert SpeedInterface().mode == SPEED_OFF and not SpeedInterface().ticks_on_board
    for loop, mode, ticks in (("pi", SPEED_PI, True), ("pid", SPEED_PID, True), ("lag", SPEED_LAG, False)):
        si = SpeedInterface(enabled=True, loop=loop)
        assert (si.mode, si.ticks_on_board) == (mode, ticks), loop
    assert [Disturbance(kind=k).code for k in ("none", "step", "sine", "random")] == [
        DIST_NONE, DIST_STEP, DIST_SINE, DIST_RANDOM]


def test_the_delay_buffer_holds_up_to_max_delay_samples():
    assert MAX_DELAY_SAMPLES == 20
    assert Link(delay_samples=20).delay_samples == 20
    with pytest.raises(ParameterError, match="delay_samples"):
        Link(delay_samples=21)


def test_documented_defaults():
    """The values the docstrings and docs/koala-lab.md give: the Koala's speed interface and
    K-Team's firmware gains, the friction's smoothing speed, and the paper's ISMC ("ismc"):
    M = 1, c1 = 1, c2 = 1, phi = 6 c2 M Ts at Ts = 0.05 s."""
    si = SpeedInterface()
    assert (si.unit, si.max_units, si.loop_period) == (0.0045, 127, 0.01)
    assert (si.kp, si.ki, si.lag_time) == (1.5, 15.0, 0.05)
    assert (si.fw_kp, si.fw_ki, si.fw_kd, si.pid_shift, si.pwm_max) == (1000.0, 800.0, 100.0, 12, 255)
    assert Friction().smoothing_speed == 0.05
    law = ISMC_NAMES["ismc"]()
    assert (law.c1, law.c2, law.gain, law.switching) == (1.0, 1.0, 1.0, "sat")
    assert law.boundary_layer == pytest.approx(6 * law.c2 * law.gain * 0.05, rel=1e-12)
    assert ISMC_NAMES["ismc-sign"]().switching == "sign"
    assert ISMC_NAMES["ismc-reset"]().reset_on_unsaturate and not law.reset_on_unsaturate
    assert [ISMC_NAMES[n]().name for n in ("ismc", "ismc-sign", "ismc-reset")] == ["ismc", "ismc-sign", "ismc-reset"]


def test_random_disturbance_draws_cover_their_ranges():
    """f ~ U(0, bandwidth], both phase sets ~ U[0, 2 pi): over 16 components (seed 7) each set
    stays in its range and spreads over most of it (the seed is fixed: no flakiness)."""
    f, pr, pl = Disturbance(kind="random", bandwidth=0.4, components=16).draw(np.random.default_rng(7))
    assert f.shape == pr.shape == pl.shape == (16,)
    assert np.all((f > 0) & (f <= 0.4)) and f.max() > 0.3 and f.min() < 0.1
    for ph in (pr, pl):
        assert np.all((ph >= 0) & (ph < 2 * math.pi)) and ph.max() > 1.5 * math.pi and ph.min() < 0.5 * math.pi
    assert not np.array_equal(pr, pl)
    zf, zr, zl = Disturbance(kind="sine", components=3).draw(None)   # no random draw for others
    assert zf.tolist() == zr.tolist() == zl.tolist() == [0.0, 0.0, 0.0]


def test_random_disturbance_is_the_documented_multisine_by_hand():
    """d = A sqrt(2 / K) sum_k cos(2 pi f_k t + phi_k) (the Disturbance docstring), from t = 0,
    zero before start_time: K = 2, f = (0.25, 0.5) Hz, phi = (0, pi/2), A = 0.03 gives
    A (cos(pi t / 2) - sin(pi t)), i.e. A, A (sqrt(2)/2 - 1), 0 and -A at t = 0, 0.5, 1, 2 s.
    The RMS and smoothness test cannot see a wrong argument (cos(2 + pi f t) keeps both)."""
    from ismc.models.layers.disturbance import disturbance_torque

    a, f, ph = 0.03, np.array([0.25, 0.5]), np.array([0.0, 0.5 * math.pi])
    for t, want in ((0.0, a), (0.5, a * (0.5 * math.sqrt(2.0) - 1.0)), (1.0, 0.0), (2.0, -a)):
        assert disturbance_torque(DIST_RANDOM, a, 0.0, 0.1, 0.0, t, 2, f, ph) == pytest.approx(want, abs=1e-15)
    # start_time gates it; the phases still refer to t = 0 (t = 4 s: cos(2 pi) - sin(4 pi) = 1)
    assert disturbance_torque(DIST_RANDOM, a, 3.0, 0.1, 0.0, 2.0, 2, f, ph) == 0.0
    assert disturbance_torque(DIST_RANDOM, a, 3.0, 0.1, 0.0, 4.0, 2, f, ph) == pytest.approx(a, abs=1e-15)
    # only the first n components count
    assert disturbance_torque(DIST_RANDOM, a, 0.0, 0.1, 0.0, 2.0, 1, f, ph) == pytest.approx(-a * math.sqrt(2.0), abs=1e-15)


def test_reference_durations_and_the_zero_speed_heading_rate():
    assert FigureEight(period=23.0).duration == 46.0
    assert Circle(period=20.0).duration == 40.0
    assert Line().duration == 80.0
    # a reference that stands still has no heading rate (not 0 / 0)
    q, v = FigureEight(amplitude_x=0.0, amplitude_y=0.0).desired_pose(np.array([0.0, 3.0]), 0.1)
    np.testing.assert_array_equal(v, np.zeros((2, 2)))
    # a line along either axis alone is valid: only both velocities zero are refused
    assert Line(velocity_x=0.0, velocity_y=0.1).velocity_y == 0.1
    assert Line(velocity_x=0.1, velocity_y=0.0).velocity_x == 0.1


def test_a_wheel_at_exactly_the_speed_limit_is_feasible():
    """robot.max_speed is the top speed a wheel may reach: a line at 0.25 m/s (both rims at
    exactly 0.25, binary-exact) fits a robot of max_speed 0.25, not one of the float below."""
    line = Line(velocity_x=0.25, velocity_y=0.0)
    at = line.feasibility(RobotParams(max_speed=0.25))
    assert at["peak_wheel_speed_m_s"] == 0.25 and at["speed_ok"]
    assert not line.feasibility(RobotParams(max_speed=math.nextafter(0.25, 0.0)))["speed_ok"]


def test_feasibility_of_a_circle_by_hand():
    """Circle r = 1 m, T = 20 s on the Koala (D = 0.30 m), L = 0: v = 2 pi / 20 = 0.314 m/s and
    omega = 0.314 rad/s, wheel rim speeds v +- (D / 2) omega = 0.361 and 0.267 m/s, constant
    (no acceleration). The limits are reported as given: the robot's 0.4 m/s, the 1 m/s^2
    default."""
    rep = Circle(radius=1.0, period=20.0).feasibility(RobotParams())
    w = 2 * math.pi / 20.0
    assert rep["peak_speed_m_s"] == pytest.approx(w, rel=1e-9)
    assert rep["peak_wheel_speed_m_s"] == pytest.approx(w * 1.15, rel=1e-9)
    assert rep["min_wheel_speed_m_s"] == pytest.approx(w * 0.85, rel=1e-9)
    assert rep["peak_wheel_accel_m_s2"] < 1e-9
    assert (rep["max_speed_m_s"], rep["max_wheel_accel_m_s2"]) == (0.4, 1.0)
    assert rep["speed_ok"] and rep["accel_ok"] and rep["feasible"]
    # the eight at twice the paper's pace: peak accelerations beyond 0.1 m/s^2 but far below 1
    fast = FigureEight(period=20.0).feasibility(RobotParams(), max_wheel_accel=0.1)
    assert not fast["accel_ok"] and not fast["feasible"] and fast["peak_wheel_accel_m_s2"] > 0.1
    assert FigureEight(period=20.0).feasibility(RobotParams())["accel_ok"]


def test_sampled_output_velocity_is_the_chord_of_the_exact_arc():
    """(v, omega) held for Ts from heading theta: the axle point moves along an arc of radius
    v / omega, the output point L ahead with it; the mean output velocity over Ts is the chord
    (y(Ts) - y(0)) / Ts, computed here from the exact arc. Tolerance: round-off of the arc."""
    L, ts = 0.1, 0.05
    for th, v, w in ((0.3, 0.25, 1.2), (-2.0, 0.1, -3.0), (1.0, 0.3, 0.0), (0.5, 0.2, 1e-7)):
        th1 = th + w * ts
        if w == 0.0:
            dp = v * ts * np.array([math.cos(th), math.sin(th)])
        else:
            # (v / w) (sin th1 - sin th, cos th - cos th1), written with the sum-to-product
            # identities so that a tiny omega does not cancel catastrophically
            mid = 0.5 * (th + th1)
            dp = (v / w) * 2.0 * math.sin(0.5 * w * ts) * np.array([math.cos(mid), math.sin(mid)])
        chord = (dp + L * np.array([math.cos(th1) - math.cos(th), math.sin(th1) - math.sin(th)])) / ts
        got = sampled_output_velocity(th, v, w, L, ts)
        np.testing.assert_allclose(got, chord, rtol=0, atol=1e-9), (th, v, w)
        # and the set-point that realizes a wanted chord velocity nu: four fixed-point passes,
        # each shrinking the error by about q = |nu| ts / (2 L); allow 3 q^5 |nu|
        nu = np.array(chord)
        vs, ws = sampled_velocity_setpoint(th, nu[0], nu[1], L, ts)
        back = np.array(sampled_output_velocity(th, vs, ws, L, ts))
        q = np.linalg.norm(nu) * ts / (2 * L)
        assert np.linalg.norm(back - nu) <= 3 * q ** 5 * np.linalg.norm(nu) + 1e-12, (th, v, w)


# --------------------------------------------------------------------------- (a) metrics

SIGMAS = (0.002, 0.002, 0.003, 0.004, 0.006)   # x, y [m], theta [rad], v [m/s], omega [rad/s]


@pytest.fixture(scope="module")
def saturating_ismc():
    """The boundary-layer ISMC on the ideal plant from the paper's start (0.9 m off the eight)
    with a 0.15 N m torque limit (saturated at first, tracking later) and noise of a different
    sigma on each measured channel, 80 s. One run serves (a) and (c): one kernel to compile."""
    sensors = Sensors(position_noise=SIGMAS[0], heading_noise=SIGMAS[2], speed_noise=SIGMAS[3],
                      yaw_rate_noise=SIGMAS[4])
    cfg = paper_experiment("ismc", "ideal", plant=Plant(sensors=sensors), seed=2024, transient_s=3.0)
    # traction control off: the run saturates on the controller's own limit from the first sample
    # (told nothing of the floor it would start softly, docs/traction.md)
    cfg = cfg.replace(controller=dataclasses.replace(cfg.controller, torque_limit=0.15,
                                                     traction_control=TractionControl(mode="off")))
    return cfg, simulate(cfg)


def test_secondary_metrics_equal_an_independent_numpy_computation(saturating_ismc):
    """Every metric from the recorded state alone (pose, velocity, torques, command, s), with
    the definitions of the metrics module's docstring: rows k = 0..N for the errors and s,
    k = 0..N-1 for what is applied over [t_k, t_k+1) (torques, energy, saturation).
    Tolerance 1e-9 relative: numpy's pairwise sums against the kernel's running sums over
    1601 terms differ by ~1e-13."""
    cfg, r = saturating_ismc
    assert r.status == "ok"
    n = r.samples_done
    robot = cfg.plant.robot
    lk = cfg.controller.lookahead
    t = r.t
    x, y, th, v, w = (r.state[:, i] for i in range(5))
    e = np.column_stack([x + lk * np.cos(th), y + lk * np.sin(th)]) - cfg.reference.evaluate(t)[0]
    np.testing.assert_allclose(r.error, e, rtol=0, atol=1e-12)
    en = np.hypot(e[:, 0], e[:, 1])
    late = t >= cfg.transient_s
    tau = r.torque[:n]
    phid = np.column_stack([(v + 0.5 * robot.axle_length * w) / robot.wheel_radius_right,
                            (v - 0.5 * robot.axle_length * w) / robot.wheel_radius_left])[:n]
    limit = cfg.controller.wheel_torque_limit
    assert np.all(r.traction_limit == limit)  # traction control off: the record says the controller's limit
    sat = np.max(np.abs(r.command), axis=1) > limit * (1 - 1e-12)   # scaled onto the limit
    np.testing.assert_array_equal(sat, r.saturated)
    s = r.sliding
    expected = {
        "max_error_m": en.max(), "rms_error_m": np.sqrt(np.mean(en ** 2)),
        "max_error_after_transient_m": en[late].max(),
        "rms_error_after_transient_m": np.sqrt(np.mean(en[late] ** 2)),
        "iae": TS * en.sum(),
        "torque_total_variation": np.abs(np.diff(tau, axis=0)).sum(),
        "energy_j": TS * np.abs(tau * phid).sum(),
        "peak_torque_nm": np.abs(tau).max(),
        "saturated_fraction": sat[:n].mean(),
        "max_abs_s": np.abs(s).max(), "rms_s": np.sqrt(np.mean(s ** 2)),
    }
    assert 0.005 < expected["saturated_fraction"] < 0.5     # both kinds of sample occur
    assert expected["peak_torque_nm"] == pytest.approx(cfg.controller.wheel_torque_limit, rel=1e-12)
    assert expected["max_abs_s"] > 0.01 and expected["energy_j"] > 0.01
    assert abs(tau[0]).max() > 0.1 and np.abs(np.diff(tau, axis=0)).max() > 0.0
    # the record's traction columns of a plant without traction are zeros, not left unwritten
    assert np.all(r.state[:, LAYOUT.STATE_CORE:] == 0.0)
    stored = compute_metrics(r, transient_s=cfg.transient_s)
    for name in METRIC_NAMES:
        assert r.kernel_metrics[name] == pytest.approx(expected[name], rel=1e-9), name
        assert stored[name] == pytest.approx(expected[name], rel=1e-9), name


def test_a_record_of_the_wrong_width_is_refused_naming_both_widths():
    """fold_record (the MuJoCo plant's metrics) checks the record's columns before any work:
    the message names the layout's width and the record's, so a record built for another
    layout version is told apart from a truncated one."""
    out = np.zeros(N_METRICS)
    for width in (LAYOUT.N_REC - 1, LAYOUT.N_REC + 2):
        rec = np.zeros((4, width))
        with pytest.raises(ValueError) as err:
            fold_record(rec, 3, TS, 0.0, 0.0381, 0.0381, 0.3, out)
        assert str(err.value) == f"record must have {LAYOUT.N_REC} columns (layout.RECORD), got {width}"
    assert not out.any()   # refused before anything was folded


def test_metric_accumulator_by_hand():
    """Three samples folded by hand (Ts = 0.1 s, window from t = 0.1 s): |e| = 5, 0, 1; torques
    (1, -2), (0.5, 1), (0, 0) with wheel speeds (2, 1), (0, 4), (1, 1), the last sample not
    applied; s = (0.1, -0.7), (0.2, 0.3), (-0.4, 0.0); saturated on the first sample only."""
    acc = np.zeros(N_ACC)
    rows = [(0.0, 3.0, 4.0, 1.0, -2.0, 2.0, 1.0, 1.0, 0.1, -0.7, True),
            (0.1, 0.0, 0.0, 0.5, 1.0, 0.0, 4.0, 0.0, 0.2, 0.3, True),
            (0.2, 0.6, -0.8, 0.0, 0.0, 1.0, 1.0, 0.0, -0.4, 0.0, False)]
    for t, e1, e2, tr, tl, pr, pl, sat, s1, s2, applied in rows:
        acc_update(acc, t, 0.1, 0.1, e1, e2, tr, tl, pr, pl, sat, s1, s2, applied)
    out = np.zeros(len(METRIC_NAMES))
    acc_finalize(acc, out)
    got = dict(zip(METRIC_NAMES, out))
    expected = {"max_error_m": 5.0, "rms_error_m": math.sqrt(26.0 / 3), "max_error_after_transient_m": 1.0,
                "rms_error_after_transient_m": math.sqrt(0.5), "iae": 0.6,
                "torque_total_variation": 0.5 + 3.0, "energy_j": 0.1 * (2.0 + 2.0 + 0.0 + 4.0),
                "peak_torque_nm": 2.0, "saturated_fraction": 0.5, "max_abs_s": 0.7,
                "rms_s": math.sqrt((0.01 + 0.49 + 0.04 + 0.09 + 0.16) / 6)}
    for name in METRIC_NAMES:
        assert got[name] == pytest.approx(expected[name], rel=1e-12), name


def test_a_run_that_applied_no_torque_has_no_saturated_fraction():
    """A record of row 0 only (a run stopped before its first sample was applied): the errors are
    those of that row, the torque metrics have nothing to sum (0), and the share of saturated
    samples is of zero samples: NaN, not a division by zero (numba raises ZeroDivisionError)."""
    acc = np.zeros(N_ACC)
    acc_update(acc, 0.0, 0.1, 0.0, 0.3, 0.4, 1.0, -2.0, 2.0, 1.0, 1.0, 0.2, -0.1, False)
    out = np.zeros(len(METRIC_NAMES))
    acc_finalize(acc, out)
    got = dict(zip(METRIC_NAMES, out))
    assert got["max_error_m"] == pytest.approx(0.5) and got["rms_error_m"] == pytest.approx(0.5)
    assert got["max_error_after_transient_m"] == pytest.approx(0.5)
    assert got["torque_total_variation"] == 0.0 and got["energy_j"] == 0.0 and got["peak_torque_nm"] == 0.0
    assert math.isnan(got["saturated_fraction"])
    assert got["max_abs_s"] == pytest.approx(0.2) and got["rms_s"] == pytest.approx(math.sqrt(0.05 / 2))


def test_metrics_of_a_pid_have_no_sliding_variable_and_an_empty_window_is_nan():
    """A window given to compute_metrics that holds no sample is refused; a library config's own
    window past its end (paper_experiment keeps 40 s for a 1-s run) gives NaN, not a number."""
    from ismc.errors import ParameterError

    r = simulate(paper_experiment("pid", "ideal", t_end=1.0))
    with pytest.raises(ParameterError, match=r"transient_s 5 s must be < t_end 1 s"):
        compute_metrics(r, transient_s=5.0)          # the window starts after the run
    m = compute_metrics(r)                           # the config's own window, 40 s: empty
    assert math.isnan(m["max_error_after_transient_m"]) and math.isnan(m["rms_error_after_transient_m"])
    assert math.isnan(m["max_abs_s"]) and math.isnan(m["rms_s"])
    assert m["saturated_fraction"] == 0.0 and m["max_error_m"] > 0.5


# --------------------------------------------------------------------------- (c) sensor noise

@pytest.fixture(scope="module")
def noisy_run(saturating_ismc):
    return saturating_ismc


def test_each_measurement_channel_has_its_configured_noise_level(noisy_run):
    """Exact-state sensors plus noise (the ISMC run of (a)): measurement - true state is the noise. Over N = 1601
    samples the sample std's relative standard error is 1 / sqrt(2 N) = 1.8 %: within 5 of
    them (8.8 %), where the channels' sigmas differ by 33 % or more (except x and y, which share
    the position sigma); means within 5 sigma / sqrt(N); x and y independent."""
    cfg, r = noisy_run
    assert r.status == "ok"
    noise = r.measurement - r.state[:, :5]
    n = len(noise)
    assert n == 1601
    std = noise.std(axis=0, ddof=1)
    np.testing.assert_allclose(std / np.array(SIGMAS), 1.0, rtol=0, atol=5 / math.sqrt(2 * n))
    assert np.all(np.abs(noise.mean(axis=0)) < 5 * np.array(SIGMAS) / math.sqrt(n))
    corr = np.corrcoef(noise.T)
    assert np.max(np.abs(corr - np.eye(5))) < 5 / math.sqrt(n)


def test_noise_is_the_seeded_stream_in_channel_order(noisy_run):
    """numba's np.random.seed / standard_normal is the MT19937 stream and polar method of
    numpy's legacy RandomState: the kernel draws five normals per sample (x, y, theta, v,
    omega) from kernel_seed(seed), each scaled by its channel's sigma. Tolerance: the
    subtraction measurement - state rounds at ~1e-16 of the state (|state| < 100)."""
    cfg, r = noisy_run
    noise = r.measurement - r.state[:, :5]
    draws = np.random.RandomState(kernel_seed(cfg.seed)).standard_normal((len(noise), 5))
    np.testing.assert_allclose(noise, draws * np.array(SIGMAS), rtol=0, atol=1e-13)


# --------------------------------------------------------------------------- (f) stopped runs

def test_a_run_stops_as_diverged_or_runaway_at_the_sample_that_crosses():
    """max_error: the paper's start is 0.9 m off the eight in x and 0 in y: stopped after the
    first sample. max_speed: on the eight from rest the PID accelerates towards its 0.35 m/s,
    past 0.3 m/s; the run stops there, and the record from there on is NaN; a spin in place
    stops it on the rim speed alone."""
    r = simulate(paper_experiment("pid", "ideal", t_end=2.0).replace(max_error=0.5))
    assert (r.status, r.samples_done) == ("diverged", 1)
    assert simulate(paper_experiment("pid", "ideal", t_end=2.0).replace(max_error=0.95)).status == "ok"
    # the same 0.9 m in y alone (on the reference's start, shifted): each channel is checked
    (x0, y0, th0), _ = start_on_reference(FigureEight(), paper_experiment("pid", "ideal").controller.lookahead)
    r = simulate(paper_experiment("pid", "ideal", t_end=2.0).replace(initial_pose=(x0, y0 + 0.9, th0),
                                                                    max_error=0.5))
    assert abs(r.error[0, 0]) < 1e-9 and abs(r.error[0, 1]) == pytest.approx(0.9)
    assert (r.status, r.samples_done) == ("diverged", 1)
    pose, _ = start_on_reference(FigureEight(), 0.1)
    r = simulate(paper_experiment("pid", "ideal", t_end=10.0).replace(initial_pose=pose, max_speed=0.3))
    assert r.status == "runaway"
    k = r.samples_done   # rows 0..k-1 recorded; the state at t_k is the one that ran away
    assert k > 1 and np.all(np.abs(r.velocity[:k, 0]) <= 0.3) and r.velocity[k - 1, 0] > 0.15
    assert np.all(np.abs(0.15 * r.velocity[:k, 1]) < 0.3)    # the linear speed, not the rim's
    assert np.all(np.isnan(r.record[k:]))
    # the rim speed alone (0.5 D |omega|): a spin in place at 6 rad/s on the torque-limited Koala
    # is still 0.54 m/s at the rim after one sample, at a linear speed of 0.014 m/s
    spin = paper_experiment("pid", "koala-lab", t_end=2.0).replace(initial_pose=pose, initial_velocity=(0.0, 6.0))
    r = simulate(spin.replace(max_speed=1.0))
    assert r.status == "ok" and abs(r.velocity[1, 0]) < 0.05 and 0.15 * abs(r.velocity[1, 1]) > 0.52
    r = simulate(spin.replace(max_speed=0.5))
    assert (r.status, r.samples_done) == ("runaway", 1)


def test_a_symmetric_speed_robot_started_straight_on_a_line_never_turns():
    """Mirror symmetry of the speed path: koala-speed with equal friction on both sides, started
    on the line along x at its own speed (0.1 m/s), runs 4 s with y, theta and omega exactly 0. The
    firmware's first tick with encoders measures the wheels' rim speeds from the state (no count
    increment yet): a first tick that measured one wheel with another radius would turn it."""
    ref = Line(velocity_x=0.1, velocity_y=0.0)
    plant = dataclasses.replace(SCENARIOS["koala-speed"](), friction=Friction(
        coulomb_right=0.03, coulomb_left=0.03, viscous_right=0.002, viscous_left=0.002))
    cfg = paper_experiment("pid", "koala-speed", t_end=4.0, reference=ref, plant=plant)
    pose, vel = start_on_reference(ref, cfg.controller.lookahead)
    assert pose == (-0.1, 0.0, 0.0) and vel == (0.1, 0.0)
    r = simulate(cfg.replace(initial_pose=pose, initial_velocity=vel))
    assert r.status == "ok" and r.velocity[0, 0] == 0.1 and r.velocity[1, 0] < 0.05   # it moves
    assert np.all(r.velocity[:, 1] == 0.0) and np.all(r.pose[:, 1:] == 0.0)


def test_a_lag_free_speed_robot_records_the_torque_that_moved_it():
    """The nominal Koala behind an on-board PI that runs once per sample (loop_period = Ts) and
    no actuator lag: each row's wheel torques act over [t_k, t_k+1), so, with no friction,
    v_k+1 - v_k = Ts (tau_r / R_r + tau_l / R_l) / m and omega likewise with (D / 2) / I (RK4 is
    exact for a constant force). The last row has no tick after it: it reports the last tick's
    torques, never the speed set-points (m/s) in the torque slots."""
    base = paper_experiment("pid", "koala-speed", t_end=6.0)
    robot = RobotParams()
    plant = Plant(robot=robot, actuator=Actuator(torque_limit=0.3), speed_interface=SpeedInterface(
        enabled=True, loop="pi", loop_period=base.ts, unit=0.0045, max_units=127))
    r = simulate(base.replace(plant=plant))
    assert r.status == "ok"
    tau = r.record[:, [LAYOUT.R_STATE + LAYOUT.X_TAU_R, LAYOUT.R_STATE + LAYOUT.X_TAU_L]]
    force, moment = force_moment(tau[:-1, 0], tau[:-1, 1], robot.wheel_radius_right, robot.wheel_radius_left,
                                 robot.axle_length)
    np.testing.assert_allclose(np.diff(r.velocity[:, 0]), base.ts * force / robot.mass, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.diff(r.velocity[:, 1]), base.ts * moment / robot.inertia, rtol=0, atol=1e-14)
    assert np.max(np.abs(tau)) == 0.3                 # the PI reaches the driver's limit: a real test
    np.testing.assert_array_equal(tau[-1], tau[-2])   # held from the last tick


# --------------------------------------------------------------------------- (g) safe stops, defaults

def test_an_implausible_measurement_stops_the_run_as_a_safe_stop():
    """A speed noise of 1e5 m/s makes the first measured speed implausible (beyond the 1000 m/s
    of MAX_PLAUSIBLE_SPEED unless |N(0, 1)| < 0.01; the seed fixes the draw): the controller
    commands zero torque and the simulator stops the run after that sample, "safe-stop"."""
    cfg = paper_experiment("ismc", "ideal", t_end=2.0, seed=2024,
                           plant=Plant(sensors=Sensors(position_noise=1e-3, speed_noise=1e5)))
    r = simulate(cfg)
    assert abs(r.measurement[0, 3]) > 1000.0
    assert (r.status, r.samples_done) == ("safe-stop", 1)
    assert np.all(r.command[0] == 0.0)


def test_a_safe_stop_of_a_speed_robot_sends_and_keeps_zero_set_points():
    """On a speed robot the safe stop's set-points are zero, and the integration of the next
    sample starts from them (the step API goes on after a safe stop; the simulator stops)."""
    step = StepController(Controller(law=PID(), command="speed"), FigureEight(), ts=TS)
    state = step.init(0.0, (0.0, 0.0, 0.0, 0.2, 0.1))
    assert state.speed_command == (0.2, 0.1)
    cmd, new, info = step.update(0.0, (0.0, 0.0, 0.0, 2e3, 0.0), state)
    assert info["safe_stop"] and np.all(cmd == 0.0)
    assert tuple(new.speed_command) == (0.0, 0.0)


def test_a_default_disturbance_is_none_and_a_sine_starts_at_phase_zero():
    d = Disturbance()
    assert (d.kind, d.amplitude_right, d.amplitude_left, d.start_time) == ("none", 0.0, 0.0, 0.0)
    assert (d.frequency, d.phase, d.bandwidth, d.components) == (0.1, 0.0, 0.5, 8)


def test_the_metrics_of_a_stopped_run_from_its_record_equal_the_kernels():
    """A run that stops (here: diverged at its first sample, max_error below the start's 0.9 m)
    never writes record row samples_done; folding the record must skip it, as the kernel does,
    instead of turning rms_error_m and iae into NaN."""
    import numpy as np

    from ismc.experiments.scenarios import paper_experiment
    from ismc.simulation.metrics import METRIC_NAMES, compute_metrics
    from ismc.simulation.simulate import simulate

    r = simulate(paper_experiment("pid", "ideal", t_end=2.0).replace(max_error=0.5))
    assert r.status == "diverged" and np.isnan(r.record[r.samples_done]).all()
    m = compute_metrics(r)  # the config's window (40 s, past this 2-s run: its metrics NaN, as the kernel's)
    np.testing.assert_array_equal([m[n] for n in METRIC_NAMES], [r.kernel_metrics[n] for n in METRIC_NAMES])
    assert m["rms_error_m"] == 0.9 and m["iae"] == 0.9 * 0.05  # row 0 alone: |e(0)| = 0.9 m over one Ts


def test_the_routh_hurwitz_check_of_the_pid_is_kd_kp_above_ki():
    """s^3 + kd s^2 + kp s + ki is Hurwitz iff kd kp > ki (all gains > 0): kd = kp = 2 takes
    ki = 3 (4 > 3) and refuses ki = 4, the boundary (a marginally stable pair of poles at +-j sqrt(2))."""
    from ismc.control.laws import PID
    from ismc.errors import ParameterError

    assert PID(kp=2.0, ki=3.0, kd=2.0).ki == 3.0
    with pytest.raises(ParameterError, match=r"PID\.ki must be < kd kp = 4"):
        PID(kp=2.0, ki=4.0, kd=2.0)
