"""The MuJoCo plants to prove traction control on (real MuJoCo, short runs): the floor's mu set at
build time reaches the contact, the two-wheel robot with ball casters (diffdrive.xml) is what its
MJCF says, its odometry follows the truth when nothing slips, and ``--mu`` / ``--plant
mujoco-diffdrive`` on the command line (a controller told nothing of the floor with
``--torque-limit driver``)."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from ismc.cli import main
from ismc.errors import ParameterError
from ismc.experiments.scenarios import koala_lab, paper_experiment
from ismc.plants import mujoco_koala as mk
from ismc.simulation import layout as L
from ismc.simulation.openloop import OpenLoop

TS = 0.05


def wheel_slip(states, radius: float, half_axle: float) -> np.ndarray:
    """Rim speed R phi' minus the body's speed at each driven wheel (right, left) [m/s], per sample."""
    body = np.stack([states[:, L.X_V] + half_axle * states[:, L.X_W],
                     states[:, L.X_V] - half_axle * states[:, L.X_W]], axis=1)
    return radius * states[:, [L.X_SPIN_R, L.X_SPIN_L]] - body


@pytest.mark.parametrize("robot, torque, mu, spins", [
    ("koala", 0.3, 0.1, True),       # a side's three geared wheels hold 0.1 x 0.5 m g R = 0.074 N m
    ("koala", 0.3, 0.8, False),      # ... and 0.59 N m on rubber, more than the driver's 0.3
    ("diffdrive", 0.2, 0.2, True),   # a driven wheel holds 0.053 N m at mu 0.2
    ("diffdrive", 0.2, 0.8, False),  # ... and 0.212 N m at 0.8
])
def test_the_floor_mu_reaches_the_contact(robot, torque, mu, spins):
    facts = mk.model_facts(robot=robot, mu=mu)
    assert facts.mu == mu  # what the model is built with is what it reports
    assert (torque > facts.traction_limit) == spins
    states = mk.open_loop_mujoco(koala_lab(), np.full((10, 2), torque), TS, robot=robot, mu=mu)  # 0.5 s step
    slip = np.abs(wheel_slip(states, facts.wheel_radius, 0.5 * facts.axle_length)).max()
    if spins:
        assert slip > 0.1, slip    # the rims run ahead of the body
    else:
        # rolling: what is left is MuJoCo's soft-friction creep and, on the Koala, the chassis'
        # pitch on the outer wheels' springs at the step (1.1 cm/s at P, the same at mu 0.4 to 1.2)
        assert slip < 0.02, slip


def test_the_mu_is_refused_outside_its_range():
    with pytest.raises(ParameterError, match=r"^mu must be a tyre-floor friction coefficient in \[0.05, 2\], got 3$"):
        mk.model_facts(mu=3.0)
    with pytest.raises(ParameterError, match="robot must be one of koala, diffdrive"):
        mk.model_facts(robot="pioneer")


def test_the_diffdrive_robot_is_what_its_mjcf_says():
    import mujoco

    f = mk.model_facts(robot="diffdrive")
    m = mujoco.MjModel.from_xml_path(mk.model_path("diffdrive"))
    assert f.mass == pytest.approx(float(m.body_subtreemass[m.body("chassis").id]))
    assert f.mass == pytest.approx(3.6)
    assert f.axle_length == pytest.approx(2 * abs(m.body("wheel_r").pos[1]))
    assert f.axle_length == pytest.approx(0.25)
    # rolling radius: the geom's minus half its sink under a sixth of the weight, 45.0 mm to 2 um
    assert f.wheel_radius == pytest.approx(0.045, abs=2e-6)
    assert f.wheel_radius < float(m.geom_size[m.geom("wheel_r").id, 0])
    assert f.driven_share == pytest.approx(1 / 6, abs=0.002)  # the driven pair carries a third
    assert f.mu == 0.8 and f.yaw_inertia == pytest.approx(0.033, rel=0.01)
    assert f.traction_limit == pytest.approx(0.21, abs=0.005)     # 0.212 N m measured
    assert f.traction_limit < koala_lab().actuator.torque_limit    # below the driver's 0.3 N m
    # the controller's data sheet of it (`prepare` gives it to the controller)
    nominal = mk.ROBOTS["diffdrive"].nominal
    assert (nominal.mass, nominal.wheel_radius_right, nominal.axle_length) == (3.6, 0.045, 0.25)
    assert nominal.inertia == pytest.approx(f.yaw_inertia, rel=0.01)
    # two driven hinges and two ball casters on springs, nothing else jointed
    j = mujoco.mjtJoint
    assert sorted(int(t) for t in m.jnt_type[1:]) == sorted(int(t) for t in (j.mjJNT_HINGE, j.mjJNT_HINGE, j.mjJNT_SLIDE,
                                                                             j.mjJNT_SLIDE, j.mjJNT_BALL, j.mjJNT_BALL))


def test_diffdrive_odometry_tracks_the_true_pose_when_nothing_slips():
    # a slow arc: 0.6 s of push, then about the gearbox friction (0.030 / 0.035 N m), right a little more
    plant = koala_lab()
    cmd = np.concatenate([np.tile([0.09, 0.08], (12, 1)), np.tile([0.036, 0.036], (68, 1))])  # 4 s
    states = mk.open_loop_mujoco(plant, cmd, TS, robot="diffdrive")
    facts = mk.model_facts(robot="diffdrive")
    sensors = OpenLoop(dataclasses.replace(plant, robot=facts.robot()), facts.robot())
    odo = sensors.odometry_init(states[0])
    err = []
    for k, x in enumerate(states):
        meas, odo = sensors.measure(x, TS, odo, k == 0)
        err.append(np.hypot(meas[0] - x[0], meas[1] - x[1]))
    path = np.sum(np.hypot(*np.diff(states[:, :2], axis=0).T))
    turned = abs(states[-1, L.X_TH] - states[0, L.X_TH])
    assert path > 0.3 and turned > 0.1   # it did drive an arc
    assert np.abs(wheel_slip(states, facts.wheel_radius, 0.125)).max() < 0.005
    assert max(err) < 0.003, max(err)    # a few mm over the arc


def _error_line(capsys, *args) -> str:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert captured.out == "" and len(lines) == 1 and "Traceback" not in captured.err, captured.err
    return lines[0]


@pytest.mark.parametrize("args, match", [
    (("--plant", "mujoco", "--mu", "3"), "argument --mu: must be a tyre-floor friction coefficient in [0.05, 2], got 3"),
    (("--plant", "mujoco-diffdrive", "--mu", "slippery"), "in [0.05, 2], got 'slippery'"),
    (("--mu", "0.2"), "--mu sets a MuJoCo plant's floor: give --plant mujoco or mujoco-diffdrive"),
], ids=["range", "not-a-number", "analytic"])
def test_cli_refuses_a_bad_mu_in_one_line(args, match, capsys, tmp_path):
    line = _error_line(capsys, "reproduce", *args, "--out", str(tmp_path / "x"))
    assert line.startswith("ismc reproduce: error: ") and match in line, line
    assert not (tmp_path / "x").exists()


def test_reproduce_on_the_diffdrive_tells_the_controller_nothing_with_driver(tmp_path, monkeypatch, capsys):
    import ismc.experiments.reproduce as R

    real = R.configs
    monkeypatch.setattr(R, "configs", lambda scenario, **kw: real(scenario, t_end=2.0, transient_s=1.0,
                                                                 torque_limit=kw.get("torque_limit", "traction")))
    assert main(["reproduce", "--plant", "mujoco-diffdrive", "--mu", "0.5", "--torque-limit", "driver",
                 "--workers", "1", "--out", str(tmp_path), "--no-progress"]) == 0
    capsys.readouterr()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["command"].endswith("--plant mujoco-diffdrive --mu 0.5 --torque-limit driver")
    assert metrics["plant"] == "mujoco-diffdrive" and metrics["floor_mu"] == 0.5
    for run in ("pid", "ismc", "ismc_sign"):
        ctrl = metrics[run]["config"]["controller"]
        assert metrics[run]["status"] == "ok"
        assert ctrl["traction_mu"] == 0.0                      # told nothing of the floor
        assert ctrl["nominal"]["axle_length"] == 0.25          # but told which robot it drives
        assert metrics[run]["config"]["plant"]["robot"]["axle_length"] == pytest.approx(0.25)
    cfg = mk.prepare(paper_experiment("ismc", "koala-lab", "traction"), "driver", robot="diffdrive")
    assert cfg.controller.traction_mu == 0.0 and cfg.controller.wheel_torque_limit == 0.3
    told = mk.prepare(paper_experiment("ismc", "koala-lab"), robot="diffdrive", mu=0.5)
    assert told.controller.wheel_torque_limit == pytest.approx(mk.model_facts(robot="diffdrive", mu=0.5).traction_limit,
                                                               rel=0.01)
