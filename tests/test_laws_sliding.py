"""The sliding-mode family (issue 8): each law's defining property, the saturation-aware reset,
and the gain design rule behind the registered defaults."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ismc.control import registry
from ismc.control.controller import Controller
from ismc.control.design import (UncertaintyBounds, damping_margin, design, discrete_gains,
                                 disturbance_bound, gain_range, koala_lab_bounds, loop_matrix)
from ismc.control.laws.adaptive_ismc import AdaptiveISMC
from ismc.control.laws.discrete_ismc import DiscreteISMC
from ismc.control.laws.ismc import ISMC
from ismc.control.laws.super_twisting import SuperTwisting
from ismc.errors import ParameterError
from ismc.experiments.reproduce import sliding_regained
from ismc.experiments.scenarios import NOMINAL, paper_experiment
from ismc.models.layers import Disturbance
from ismc.models.plant import Plant
from ismc.references.trajectories import FigureEight
from ismc.simulation.config import SimulationConfig
from ismc.simulation.simulate import simulate

SLIDING = ("ismc", "ismc-sign", "ismc-reset", "super-twisting", "adaptive-ismc", "discrete-ismc")


def _on_reference(law, *, ts=0.05, t_end=30.0, disturbance=None, lookahead=0.1):
    """The ideal plant (exact feedback linearization: a sampled double integrator per output
    channel), starting on the eight's consistent pose, with an optional matched disturbance."""
    ref = FigureEight()
    q0, v0 = ref.desired_pose(0.0, lookahead)
    plant = Plant() if disturbance is None else Plant(disturbance=disturbance)
    return SimulationConfig(plant=plant, controller=Controller(law=law, nominal=NOMINAL, lookahead=lookahead),
                            reference=ref, ts=ts, t_end=t_end, initial_pose=tuple(np.asarray(q0, float)),
                            initial_velocity=tuple(np.asarray(v0, float)), transient_s=5.0)


# --------------------------------------------------------------------------- all ISMC variants

@pytest.mark.parametrize("name", SLIDING)
def test_the_sliding_variable_starts_at_zero(name):
    """mu(0) = -(c1 e(0) + c2 e'(0)): s(0) = 0 whatever the initial error (the eight's 0.9 m)."""
    r = simulate(paper_experiment(name, "koala-lab", t_end=1.0))
    assert np.linalg.norm(r.error[0]) > 0.5
    np.testing.assert_allclose(r.sliding[0], 0.0, atol=1e-12)


def test_the_papers_laws_keep_their_numbers():
    """`ismc reproduce` must print the same numbers: the reset is off for "ismc" and "ismc-sign"."""
    assert registry.default_law("ismc").reset_on_unsaturate is False
    m = simulate(paper_experiment("ismc")).kernel_metrics
    assert m["max_error_after_transient_m"] == pytest.approx(0.0058962648340236574, rel=1e-9)
    assert m["torque_total_variation"] == pytest.approx(4.117084654083505, rel=1e-9)


def test_the_saturation_aware_reset_shortens_the_recovery():
    """koala-lab's saturated start: without the reset |s| winds up to 5 m/s and is back in the
    boundary layer seconds after the last saturated sample; with it s = 0 when the command
    leaves saturation, and the recovery is at least twice as fast."""
    plain = simulate(paper_experiment("ismc"))
    reset = simulate(paper_experiment("ismc-reset"))
    t_sat0, t_in0 = sliding_regained(plain)
    t_sat1, t_in1 = sliding_regained(reset)
    assert np.max(np.abs(plain.sliding)) > 4.0 > 2.0 > np.max(np.abs(reset.sliding))
    assert (t_in1 - t_sat1) < 0.5 * (t_in0 - t_sat0)
    # at the sample after every saturated one, s is exactly 0
    after = np.flatnonzero(reset.saturated[:-1]) + 1
    np.testing.assert_array_equal(reset.sliding[after], 0.0)
    assert reset.kernel_metrics["max_error_after_transient_m"] < 0.01


# --------------------------------------------------------------------------- super-twisting

def test_super_twisting_command_is_continuous_and_s_converges_in_finite_time():
    """A matched step torque of 0.1 N m per wheel (1.23 m/s^2 at the output) at t = 2 s on the
    ideal plant, started on the reference: s leaves zero, returns within 1.5 s to a band of
    3 k2 Ts^2 and stays there (finite-time convergence to the sampled accuracy O(Ts^2): the band
    at Ts / 2 is at least 3 times thinner); the torque then moves by O(Ts) per sample (halving
    Ts nearly halves the largest step), well under the jump a switching law of the
    disturbance's size makes."""
    law = SuperTwisting(k1=2.0, k2=3.0)
    dist = Disturbance(kind="step", amplitude_right=0.1, amplitude_left=0.1, start_time=2.0)
    d_out = 2 * 0.1 / NOMINAL.wheel_radius_right / NOMINAL.mass
    steps, bands = [], []
    for ts in (0.05, 0.025):
        r = simulate(_on_reference(law, ts=ts, t_end=12.0, disturbance=dist))
        assert r.status == "ok"
        s = np.max(np.abs(r.sliding), axis=1)
        t = r.t
        band = 3 * law.k2 * ts ** 2
        assert s[t < 2.0].max() < band and s[(t > 2.0) & (t < 2.5)].max() > 5 * band  # the step moved s
        outside = np.flatnonzero(s > band)
        t_conv = t[outside[-1] + 1]
        assert 2.0 < t_conv < 3.5  # converged in finite time, and stays in the band to the end
        bands.append(s[t > 4.0].max())
        steps.append(np.abs(np.diff(r.torque[t > 2.5], axis=0)).max())
    assert bands[1] < bands[0] / 3
    assert steps[1] < 0.7 * steps[0]
    jump_of_switching = d_out * NOMINAL.mass * NOMINAL.wheel_radius_right  # sign() flip, both wheels
    assert steps[0] < 0.5 * jump_of_switching


# --------------------------------------------------------------------------- adaptive

def test_adaptive_gain_is_bounded_rises_under_a_large_disturbance_and_decays_after():
    """A slow matched sine, d = A sin(2 pi t / 40 s), peaking at 0.62 m/s^2 at the output (twice
    the start value M_min): M rises above the disturbance around the peak (t = 10 s), never
    leaves [M_min, M_max], and decays back to the floor as the disturbance goes (t = 20 s)."""
    law = AdaptiveISMC(gain_min=0.3, gain_max=3.0, boundary_layer=0.6, band=0.05, adapt_rate=20.0)
    dist = Disturbance(kind="sine", amplitude_right=0.05, amplitude_left=0.05, frequency=1 / 40)
    d_out = 2 * 0.05 / NOMINAL.wheel_radius_right / NOMINAL.mass
    assert d_out > 2 * law.gain_min
    r = simulate(_on_reference(law, t_end=22.0, disturbance=dist))
    g, t = r.gain, r.t
    assert np.all((g >= law.gain_min) & (g <= law.gain_max))
    assert g[0] == law.gain_min
    assert g[(t > 8.0) & (t < 12.0)].min() > d_out  # above the disturbance at its peak
    assert g[(t > 19.8) & (t < 20.5)].min() == pytest.approx(law.gain_min)  # back at the floor
    # without any disturbance M never leaves the floor
    quiet = simulate(_on_reference(law, t_end=10.0))
    np.testing.assert_allclose(quiet.gain, law.gain_min)


# --------------------------------------------------------------------------- discrete

def _band(law, ts):
    dist = Disturbance(kind="sine", amplitude_right=0.03, amplitude_left=-0.02, frequency=0.2)
    r = simulate(_on_reference(law, ts=ts, t_end=20.0, disturbance=dist))
    assert r.status == "ok"
    return r.kernel_metrics["max_error_after_transient_m"]


def test_discrete_ismc_error_band_shrinks_as_ts_squared():
    """On the sampled double integrator (ideal plant, on the reference, a smooth matched
    disturbance), the error band's log-log slope against Ts is about 2 for the discrete ISMC
    (Abidi's estimate, alpha = 1), about 1 for the boundary-layer ISMC with phi = 6 c2 M Ts."""
    tss = np.array([0.04, 0.02, 0.01])
    disc = [_band(DiscreteISMC(alpha=1.0, rho=0.5), ts) for ts in tss]
    bl = [_band(ISMC(gain=1.0, switching="sat", boundary_layer=6 * ts), ts) for ts in tss]
    slope_d = np.polyfit(np.log(tss), np.log(disc), 1)[0]
    slope_b = np.polyfit(np.log(tss), np.log(bl), 1)[0]
    assert 1.7 < slope_d < 2.5, (disc, slope_d)
    assert 0.6 < slope_b < 1.4, (bl, slope_b)
    assert disc[-1] < bl[-1]


# --------------------------------------------------------------------------- design rule

def test_the_design_rule_gives_the_registered_defaults():
    g = design(koala_lab_bounds())
    st = registry.default_law("super-twisting")
    ad = registry.default_law("adaptive-ismc")
    di = registry.default_law("discrete-ismc")
    assert (st.k1, st.k2) == pytest.approx((g.k1, g.k2), rel=1e-3)
    assert (ad.gain_min, ad.gain_max, ad.boundary_layer, ad.band, ad.adapt_rate) == pytest.approx(
        (g.gain_min, g.gain_max, g.boundary_layer, g.band, g.adapt_rate), rel=1e-3)
    assert (di.alpha, di.rho, di.estimate_bound) == pytest.approx((g.alpha, g.rho, g.estimate_bound), rel=1e-3)
    # M exceeds the disturbance bound; the boundary layer makes the loop gain the admissible one
    assert g.gain > g.d_max and g.boundary_layer == pytest.approx(g.gain / g.lambda_max)
    assert damping_margin((-g.lambda_max, 0.0, 0.0), koala_lab_bounds()) >= 0.0
    assert damping_margin((-1.5 * g.lambda_max, 0.0, 0.0), koala_lab_bounds()) < 0.0


def test_the_disturbance_bound_at_non_unit_values():
    """Friction 0.1 N m per wheel on a 2 kg robot with 40 mm wheels, no other term: the linear
    channel's 2 tau_c / (R m) = 2.5 m/s^2; a 0.02 N m left/right difference adds the yaw part
    L D dtau / (2 R I) in quadrature."""
    b = UncertaintyBounds(mass_min=2.0, mass_max=2.0, nominal_mass=2.0, wheel_radius_min=0.04,
                          wheel_radius_max=0.04, nominal_wheel_radius=0.04, coulomb_max=0.1,
                          accel_max=0.0, jerk_max=0.0)
    assert gain_range(b) == pytest.approx((1.0, 1.0))
    assert disturbance_bound(b) == pytest.approx(2.5)
    b2 = dataclasses.replace(b, coulomb_difference_max=0.02, lookahead=0.2)
    a_w = 0.30 * 0.02 / (2 * 0.04 * 0.054)
    assert disturbance_bound(b2) == pytest.approx(np.hypot(2.5, 0.2 * a_w))
    b3 = dataclasses.replace(b, mass_min=1.6, mass_max=2.5)
    assert gain_range(b3) == pytest.approx((2.0 / 2.5, 2.0 / 1.6))


def test_the_loop_model_against_the_exact_double_integrator():
    """No lag, no latency, exact velocity: one sample of e'' = u with the command held is
    e_{k+1} = e + Ts v + Ts^2 u / 2, v_{k+1} = v + Ts u."""
    A = loop_matrix((0.0, 0.0, 0.0), gamma=1.0, lag=0.0, latency=0.0, ts=0.1, kp=2.0, ki=0.0, kd=3.0,
                    averaged=False)
    e, v = 0.3, -0.2
    u = -2.0 * e - 3.0 * v
    x = A @ np.array([e, v, 0, 0, 0, 0, 0, 0, 0])
    assert x[0] == pytest.approx(e + 0.1 * v + 0.01 * u / 2)
    assert x[1] == pytest.approx(v + 0.1 * u)
    # a discrete law's gains: Abidi's alpha = 1 is z1 = -(s_k - s_{k-1}) / (c2 Ts) + z1_{k-1} - g s
    g0, g1, g2 = discrete_gains(1.0, 0.5, 0.05, 1.0)
    assert (g0, g1, g2) == pytest.approx((-30.0, 20.0, 1.0))


@pytest.mark.parametrize("cls, field, value, match", [
    (SuperTwisting, "k1", -1.0, "k1"), (SuperTwisting, "k2", np.nan, "k2"),
    (AdaptiveISMC, "band", 0.0, "band"), (AdaptiveISMC, "gain_max", 0.1, "gain_max"),
    (DiscreteISMC, "alpha", 1.5, "alpha"), (DiscreteISMC, "rho", 1.0, "rho"),
    (ISMC, "reset_on_unsaturate", 1, "reset_on_unsaturate"),
])
def test_bad_parameters_are_one_line_errors_naming_the_field(cls, field, value, match):
    with pytest.raises(ParameterError, match=match) as exc:
        cls(**{field: value})
    assert "\n" not in str(exc.value)


def test_bad_bounds_are_refused():
    with pytest.raises(ParameterError, match="mass_max"):
        UncertaintyBounds(mass_min=3.0, mass_max=2.0)
    with pytest.raises(ParameterError, match="latency_max"):
        UncertaintyBounds(latency_max=0.05, ts=0.05)


def test_discrete_ismc_fast_places_a_triple_pole_and_keeps_the_designed_sliding_gains():
    """Its nominal PID's ideal loop s^3 + kd s^2 + kp s + ki has the triple root -a; the sliding
    gains are those the design rule gives for that nominal loop (the same as for the paper's)."""
    import dataclasses as dc

    from ismc.control import design as D
    from ismc.control.laws.discrete_ismc_fast import NOMINAL_POLE, DiscreteISMCFast, nominal_pid, nominal_pole

    for a in (0.7, 3.0, 4.2):
        p = nominal_pid(a)
        roots = np.roots([1.0, p.kd, p.kp, p.ki])
        np.testing.assert_allclose(roots, -a, atol=1e-4 * a)  # a triple root is ill-conditioned: 1e-4
    law = DiscreteISMCFast()
    assert law.pid == nominal_pid(NOMINAL_POLE)
    assert nominal_pole() == pytest.approx(NOMINAL_POLE, abs=1e-3)   # the default is the rule's
    assert nominal_pole(zeta=0.1) < NOMINAL_POLE                      # a stricter damping, a slower loop
    b = dc.replace(D.koala_lab_bounds(), kp=law.pid.kp, ki=law.pid.ki, kd=law.pid.kd)
    alpha, rho, _ = D._discrete_design(b, 0.1)
    assert (law.alpha, law.rho) == pytest.approx((alpha, rho))
