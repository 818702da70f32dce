"""The traction layer: slip above the grip and not below, odometry that drifts only while the
wheels slip, the traction-aware command limit, and bit-identity with the layer off."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ismc.control.controller import Controller
from ismc.errors import ParameterError
from ismc.experiments.scenarios import koala_lab_traction, paper_experiment
from ismc.models.layers import Actuator, Traction, tread_force
from ismc.simulation import layout as L
from ismc.simulation.openloop import OpenLoop
from ismc.simulation.simulate import simulate
from ismc.simulation.timing import plant_max_step

TS = 0.05


def strong(plant):
    """plant with a 0.8 N m driver, so a test can ask for more than the floor's grip."""
    return dataclasses.replace(plant, actuator=Actuator(lag=0.02, torque_limit=0.8, stall_torque=1.6,
                                                        no_load_speed=12.0))


def rim_slip(plant, states):
    """Rim speed minus the body's speed at the contact (right, left) [m/s], per state."""
    r = plant.robot
    v, w = states[:, L.X_V], states[:, L.X_W]
    return np.stack([r.wheel_radius_right * states[:, L.X_SPIN_R] - (v + 0.5 * r.axle_length * w),
                     r.wheel_radius_left * states[:, L.X_SPIN_L] - (v - 0.5 * r.axle_length * w)], axis=1)


def run_open_loop(plant, torques, seconds):
    """Both wheels at `torques` (held) from rest: states every Ts, and the sensors' odometry error [m]."""
    ol = OpenLoop(plant)
    sub = int(np.ceil(TS / plant_max_step(plant, 0.01)))
    x = ol.initial_state()
    odo = ol.odometry_init(x)
    out, err = [x], [0.0]
    for k in range(int(round(seconds / TS))):
        tq = torques(k * TS)
        x = ol.integrate(x, (tq, tq), h=TS / sub, n=sub, t0=k * TS)[-1]
        m, odo = ol.measure(x, TS, odo, False)
        out.append(x)
        err.append(float(np.hypot(m[0] - x[L.X_X], m[1] - x[L.X_Y])))
    return np.array(out), np.array(err)


def test_side_limit_and_errors():
    t = koala_lab_traction().traction
    # mu (m g / 2) R rolling straight; mu N_m R in a turn
    assert t.side_limit(3.6, 0.0419) == pytest.approx(0.8 * 0.5 * 3.6 * 9.81 * 0.0419)
    assert t.side_limit(3.6, 0.0419, turning=True) == pytest.approx(0.8 * 0.475 * 3.6 * 9.81 * 0.0419)
    assert t.outer_share == pytest.approx(0.0125)
    with pytest.raises(ParameterError, match="middle_share must be in"):
        Traction(mu=0.8, middle_share=0.6)
    with pytest.raises(ParameterError, match="breakaway_deflection must be in"):
        Traction(mu=0.8, breakaway_deflection=0.0)
    with pytest.raises(ParameterError, match="driven_share must be in"):
        Controller(traction_mu=0.8, driven_share=0.7)


def test_tread_sticks_below_grip_and_slides_at_it():
    # at rest under a force below the grip the LuGre tread holds it with no slip velocity
    f, dz = tread_force(0.0, 2e-4, 5.0, 14000.0, 100.0)
    assert f == pytest.approx(2.8) and dz == 0.0
    # sliding steadily, the force is the grip and the deflection stops changing
    z = 5.0 / 14000.0
    f, dz = tread_force(0.3, z, 5.0, 14000.0, 100.0)
    assert f == pytest.approx(5.0) and dz == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("torque, slips", [(0.15, False), (0.7, True)])
def test_slip_above_the_grip_only(torque, slips):
    plant = strong(dataclasses.replace(koala_lab_traction(), traction=dataclasses.replace(koala_lab_traction().traction, mu=0.35)))
    limit = plant.traction.side_limit(plant.robot.mass, plant.robot.wheel_radius_right)  # 0.26 N m
    assert (torque > limit) == slips
    states, err = run_open_loop(plant, lambda t: torque, 1.0)
    peak = float(np.max(np.abs(rim_slip(plant, states))))
    if slips:   # the rims run ahead of the body (until the envelope and the body catch up)
        assert peak > 0.1 and err[-1] > 0.005     # measured: 0.22 m/s, 13 mm
    else:       # the tread only deflects as the torque steps in; odometry keeps count
        assert peak < 0.01 and err[-1] < 5e-4     # measured: 0.006 m/s, 0.1 mm


def test_odometry_error_grows_only_while_slipping():
    plant = strong(dataclasses.replace(koala_lab_traction(), traction=dataclasses.replace(koala_lab_traction().traction, mu=0.35)))
    # from rest, 0.7 N m for 0.5 s (far above the grip) and then nothing for 1 s
    states, err = run_open_loop(plant, lambda t: 0.7 if t < 0.5 else 0.0, 1.5)
    slip = np.max(np.abs(rim_slip(plant, states)), axis=1)
    slipping = slip > 0.05
    assert slipping[1] and not slipping[4:].any()   # a burst of spin at the start, then grip
    assert err[3] > 0.005                            # the burst is in the odometry (13 mm) ...
    assert np.ptp(err[4:]) < 1e-3                    # ... and nothing is added once the wheels grip


def test_traction_aware_limit_prevents_the_startup_slip():
    peaks = {}
    for limit in ("driver", "traction"):  # the driver's limit alone, without traction control
        cfg = paper_experiment("ismc", "koala-lab-slippery", limit, "off", t_end=6.0, transient_s=5.0)
        cfg = cfg.replace(plant=strong(cfg.plant),
                          controller=dataclasses.replace(cfg.controller, torque_limit=0.8))
        r = simulate(cfg)
        peaks[limit] = float(np.max(np.abs(rim_slip(cfg.plant, r.state))))
    assert peaks["driver"] > 0.05    # 0.8 N m asked of a 0.26 N m grip: the wheels spin
    assert peaks["traction"] < 0.03  # kept within mu N_m R: the tread's wind-up only


def test_slippery_plant_ismc_within_a_centimetre_told_the_grip_or_finding_it_out():
    e = {(lim, tc): simulate(paper_experiment("ismc", "koala-lab-slippery", lim, tc), record=False)
         .kernel_metrics["max_error_after_transient_m"]
         for lim, tc in (("driver", "off"), ("traction", "auto"), ("driver", "auto"))}
    # told nothing and without traction control the start spins the wheels; told the grip, or
    # told nothing with the traction control (auto: on exactly then), within a centimetre
    assert e[("traction", "auto")] <= 0.01 < e[("driver", "off")]
    assert e[("driver", "auto")] <= 0.01


def test_layer_off_is_the_old_plant_bit_for_bit():
    # koala-lab-traction with the layer off is koala-lab: the numbers quoted before the layer existed
    cfg = paper_experiment("ismc", "koala-lab-traction", "driver", "off")
    off = cfg.replace(plant=dataclasses.replace(cfg.plant, traction=Traction()))
    r = simulate(off)
    assert r.kernel_metrics["max_error_after_transient_m"] == pytest.approx(0.0058962648340236574, rel=1e-15)
    assert np.all(r.state[:, L.X_SPIN_R] == 0.0) and np.all(r.state[:, L.X_TREAD_L] == 0.0)
    # and a traction-aware controller on a plant whose grip exceeds the driver's limit changes nothing
    aware = off.replace(controller=dataclasses.replace(off.controller, traction_mu=0.8, driven_share=0.475))
    np.testing.assert_array_equal(simulate(aware).record, r.record)


def test_koala_lab_with_traction_reproduces_the_papers_two_numbers():
    """The koala-lab reproduction with traction keeps the ISMC within 1 cm after the transient
    (issue: traction layer). Measured: PID 8.04 cm, ISMC 0.79 cm (koala-lab without: 7.19, 0.59)."""
    m = {n: simulate(paper_experiment(n, "koala-lab-traction"), record=False).kernel_metrics
         for n in ("pid", "ismc")}
    assert m["ismc"]["max_error_after_transient_m"] == pytest.approx(0.0079, rel=0.03)
    assert m["pid"]["max_error_after_transient_m"] == pytest.approx(0.0804, rel=0.03)
    assert m["ismc"]["max_error_after_transient_m"] <= 0.01
