"""Try bad inputs against the API and the CLI and write docs/errors.md (`python docs/make_errors.py`).

Each case is (area, what, a callable or CLI argv). An API case ends "refused" when it raises a
one-line ParameterError, a CLI case when it exits 2 with one line on stderr and no traceback;
anything else (another exception, a traceback, a silent success) is listed as NOT REFUSED.
"""
from __future__ import annotations

import contextlib
import dataclasses as dc
import io
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from ismc.cli import main
from ismc.control.laws import ISMC, PID, Controller, make_controller
from ismc.errors import ParameterError
from ismc.experiments.parameters import ParameterSpace, draw_configs, vary
from ismc.experiments.scenarios import paper_experiment
from ismc.models.layers import Actuator, Disturbance, Friction, Link, Sensors, SpeedInterface
from ismc.models.plant import Plant
from ismc.models.robot import RobotParams
from ismc.references.trajectories import Circle, FigureEight, Line, make_reference
from ismc.simulation.batch import simulate_batch
from ismc.simulation.config import SimulationConfig
from ismc.simulation.step import StepController
from ismc.control.registry import module_named, register_law
from ismc.experiments.campaign import CampaignSpec
from ismc.experiments.compare import CompareSpec
from ismc.experiments.reproduce import configs as reproduce_configs
from ismc.experiments.tune import TuneSpec
from ismc.simulation.metrics import compute_metrics
from ismc.simulation.simulate import simulate

TMP = Path(tempfile.mkdtemp(prefix="ismc-errors-"))
(TMP / "afile").write_text("")
BASE = paper_experiment("pid", "ideal", t_end=1.0)
STEP = StepController(make_controller("ismc"), FigureEight(), ts=0.05)
S0 = STEP.init(0.0, (0, 0, 0, 0, 0))
NUMBER_BAD = [("'3.6'", "3.6"), ("True", True), ("None", None), ("nan", math.nan), ("inf", math.inf), ("[1]", [1.0])]
CASES: list[tuple[str, str, object]] = []


def api(area, what, fn):
    CASES.append((area, what, fn))


def cli(what, *argv):
    CASES.append(("CLI", what, list(argv)))


# --- every numeric field of every parameter class: wrong types, NaN, inf, out of range
RANGE_BAD = {RobotParams: {"mass": [0.0, -3.6], "inertia": [-0.054], "wheel_radius_left": [0.0], "axle_length": [-0.3],
                           "max_speed": [0.0]},
             Friction: {"coulomb_right": [-0.03], "viscous_left": [-0.002], "smoothing_speed": [0.0]},
             Actuator: {"lag": [-0.02], "torque_limit": [0.0], "stall_torque": [-1.0], "no_load_speed": [0.0]},
             Sensors: {"encoder_ppr": [-1, 5850.5, 10**10], "position_noise": [-0.1], "odometry": ["sloppy"]},
             Link: {"delay_samples": [21, -1, 1.5], "command_latency": [-0.01]},
             SpeedInterface: {"unit": [0.0], "max_units": [0, 10**7], "loop": ["p"], "loop_period": [0.0],
                              "kp": [-1.5], "ki": [-15.0], "lag_time": [0.0], "enabled": ["no", 1, "true"]},
             Disturbance: {"kind": ["gust"], "start_time": [-1.0], "frequency": [0.0], "bandwidth": [-0.5],
                           "components": [0, 17, 8.5]},
             PID: {"kp": [-9.17], "ki": [-0.72], "kd": [-10.59], "anti_windup": ["yes", 1]},
             ISMC: {"c2": [0.0], "gain": [-1.0], "switching": ["tanh"], "boundary_layer": [0.0], "pid": [{"kp": 1}]},
             Controller: {"lookahead": [0.0, -0.1], "torque_limit": [0.0], "command": ["voltage"], "speed_limit": [-1.0],
                          "law": ["pid", 3], "nominal": [Friction()]},
             FigureEight: {"period": [0.0, -40.0]}, Circle: {"radius": [0.0, -1.0], "period": [0.0]}, Line: {},
             SimulationConfig: {"ts": [0.0, -0.05], "t_end": [0.0, 1.02, 0.02, 1e308], "max_step": [0.0],
                                "seed": [-1, 2**63, 1.5], "transient_s": [0.0], "max_error": [0.0],
                                "max_speed": [-1.0], "initial_pose": [(0.0, 0.0), (0, math.nan, 0)],
                                "initial_velocity": [(0.0,)], "plant": [Friction()], "reference": ["eight"]}}
for cls, fields in RANGE_BAD.items():
    numeric = [f.name for f in dc.fields(cls) if isinstance(getattr(cls(), f.name), float)]
    for name in numeric:
        for label, value in NUMBER_BAD[:2] + NUMBER_BAD[3:4]:
            api(f"{cls.__name__}", f"{name}={label}", lambda c=cls, n=name, v=value: c(**{n: v}))
    for name, bad in fields.items():
        for value in bad:
            api(f"{cls.__name__}", f"{name}={value!r}", lambda c=cls, n=name, v=value: c(**{n: v}))
    api(cls.__name__, "unknown keyword", lambda c=cls: c(not_a_field=1.0))
    api(cls.__name__, "positional argument", lambda c=cls: c(1.0))

# --- the laws added with the open kernel, and the traction layer: ranges from their annotations
from ismc.control import registry  # noqa: E402
from ismc.models.layers.traction import Traction  # noqa: E402

LAW_BAD = {"super-twisting": {"c2": [0.0], "k1": [-1.5], "reset_on_unsaturate": [1]},
           "adaptive-ismc": {"band": [0.0], "gain_min": [-1.0], "adapt_rate": [0.0]},
           "discrete-ismc": {"alpha": [0.0, 1.5], "rho": [1.0, -0.1], "estimate_bound": [0.0]},
           "discrete-ismc-fast": {"rho": [1.0], "pid": [3]},
           "kanayama": {"kx": [0.0], "ky": [-64.0], "kv": [0.0]},
           "backstepping": {"kc": [-16.0], "kc_theta": [-0.5], "ktheta": [0.0]},
           "velocity-pi": {"kp": [0.0], "ki": [-1.0], "lead": ["yes"]},
           "velocity-ismc": {"gain": [-0.05], "switching": ["tanh"], "boundary_layer": [0.0], "pi": [1.0]}}
for law, fields in LAW_BAD.items():
    cls = type(registry.default_law(law))
    for name, bad in fields.items():
        for value in bad:
            api(cls.__name__, f"{name}={value!r}", lambda c=cls, n=name, v=value: c(**{n: v}))
api("AdaptiveISMC", "gain_max < gain_min", lambda: type(registry.default_law("adaptive-ismc"))(gain_min=3.0, gain_max=2.0))
for name, bad in {"mu": [-0.8, "0.8"], "middle_share": [0.0, 0.6], "wheel_inertia": [0.0], "slip_speed": [0.0],
                  "breakaway_deflection": [-1e-3], "tread_damping": [-100.0], "gravity": [0.0]}.items():
    for value in bad:
        api("Traction", f"{name}={value!r}", lambda n=name, v=value: Traction(**{n: v}))

# --- the traction control (ismc.control.traction_control)
from ismc.control.traction_control import TractionControl  # noqa: E402
for name, bad in {"mode": ["maybe", True], "wheel_inertia": [-1e-3], "encoder_ppr": [0.0], "margin": [-1.0],
                  "cut": [0.0, 1.5], "recovery": [0.0], "start": [0.0, 2.0], "floor": [-0.1], "id_margin": [-0.2],
                  "id_samples": [0.0], "id_memory": [0.0]}.items():
    for value in bad:
        api("TractionControl", f"{name}={value!r}", lambda n=name, v=value: TractionControl(**{n: v}))
api("vary", "load_share=0.7", lambda: __import__("ismc.experiments.parameters", fromlist=["vary"]).vary(
    __import__("ismc.experiments.scenarios", fromlist=["paper_experiment"]).paper_experiment("ismc", "koala-lab-traction"),
    {"load_share": 0.7}))

# --- cross-field checks
api("PID", "kd kp <= ki (unstable)", lambda: PID(kp=1.0, kd=1.0, ki=2.0))
api("Line", "velocity 0", lambda: Line(velocity_x=0.0, velocity_y=0.0))
api("SimulationConfig", "latency >= Ts", lambda: SimulationConfig(plant=Plant(link=Link(command_latency=0.05))))
api("SimulationConfig", "speed robot, torque controller", lambda: SimulationConfig(plant=Plant(speed_interface=SpeedInterface(enabled=True))))
api("SimulationConfig", "speed-loop lag_time 1e-9 (1e8 substeps)", lambda: SimulationConfig(
    plant=Plant(speed_interface=SpeedInterface(enabled=True, loop="lag", lag_time=1e-9)), controller=Controller(command="speed")))
api("SimulationConfig", "max_step 1e-9", lambda: SimulationConfig(max_step=1e-9))
api("SimulationConfig", "ts 1e-7 (8e8 samples)", lambda: SimulationConfig(ts=1e-7))
api("SimulationConfig", "ts not a multiple of the speed loop", lambda: SimulationConfig(
    plant=Plant(speed_interface=SpeedInterface(enabled=True, loop_period=0.03)), controller=Controller(command="speed")))
api("make_reference", "unknown name", lambda: make_reference("spiral"))
api("make_controller", "unknown name", lambda: make_controller("lqr"))
api("paper_experiment", "unknown scenario", lambda: paper_experiment("pid", "mars"))

# --- from_dict
D = BASE.to_dict()
api("from_dict", "unknown law name", lambda: SimulationConfig.from_dict({**D, "controller": {**D["controller"], "law": {"name": "lqr"}}}))
api("from_dict", "law without name", lambda: SimulationConfig.from_dict({**D, "controller": {**D["controller"], "law": {"kp": 1.0}}}))
api("from_dict", "unknown top key", lambda: SimulationConfig.from_dict({**D, "sead": 1}))
api("from_dict", "missing key", lambda: SimulationConfig.from_dict({k: v for k, v in D.items() if k != "controller"}))
api("from_dict", "missing nested key", lambda: SimulationConfig.from_dict({**D, "plant": {**D["plant"], "robot": {"mass": 3.6}}}))
api("from_dict", "unknown reference", lambda: SimulationConfig.from_dict({**D, "reference": {"name": "spiral"}}))
api("from_dict", "plant not a table", lambda: SimulationConfig.from_dict({**D, "plant": 3}))
api("from_dict", "string number", lambda: SimulationConfig.from_dict({**D, "ts": "0.05"}))
api("from_dict", "not a dict", lambda: SimulationConfig.from_dict([1, 2]))

# --- campaigns
for name, rng in [("lookahead", (-0.1, 0.1)), ("lag", (-0.01, 0.02)), ("mass", (0.0, 1.0)),
                  ("mass", (4.0, 3.0)), ("mass", (3.0, math.nan)), ("kd", (0.0, math.inf)), ("mas", (3.0, 4.0)),
                  ("gain", (0.5, 1.0)), ("kp", (-9.17, 9.17)), ("command_latency", (0.0, 0.06)), ("torque_limit", (0.0, 1.0)),
                  ("x0", (-math.inf, 0.0)), ("law.kp", (-1.0, 2.0)), ("law.nope", (1.0, 2.0))]:
    api("draw_configs", f"{name}={rng[0]:g}:{rng[1]:g}", lambda n=name, r=rng: draw_configs(BASE, {n: r}, 4, seed=0))
ISMC_BASE = paper_experiment("ismc", "ideal", t_end=1.0)
for name, rng in [("law.kp", (5.0, 10.0)), ("law.gian", (1.0, 2.0)), ("law.switching", (1.0, 2.0)),
                  ("law.gain", (-1.0, 2.0)), ("law.pid.kp", (0.05, 10.0))]:
    api("draw_configs (ismc)", f"{name}={rng[0]:g}:{rng[1]:g}", lambda n=name, r=rng: draw_configs(ISMC_BASE, {n: r}, 4, seed=0))
api("draw_configs (ismc)", "law.pid.kp=0.07:10, law.pid.ki=0.5:0.9",
    lambda: draw_configs(ISMC_BASE, {"law.pid.kp": (0.07, 10.0), "law.pid.ki": (0.5, 0.9)}, 4, seed=0))
api("CampaignSpec", "law.gain on a PID", lambda: CampaignSpec.from_config(BASE, {"law.gain": (0.5, 2.0)}, runs=2, seed=0))
api("draw_configs", "runs 0", lambda: draw_configs(BASE, {}, 0, seed=0))
api("draw_configs", "seed -1", lambda: draw_configs(BASE, {}, 2, seed=-1))
api("draw_configs", "range not a pair", lambda: draw_configs(BASE, {"mass": 3.0}, 2, seed=0))
api("vary", "string value", lambda: vary(BASE, {"mass": "heavy"}))
api("vary", "bool value", lambda: vary(BASE, {"mass": True}))
api("simulate_batch", "empty", lambda: simulate_batch([]))
api("simulate_batch", "not configs", lambda: simulate_batch([1, 2]))
api("simulate_batch", "record out of range", lambda: simulate_batch([BASE], record=[3]))
api("simulate_batch", "chunk_size 0", lambda: simulate_batch([BASE], chunk_size=0))

# --- step API
for label, t in [("nan", math.nan), ("inf", math.inf), ("'0'", "0"), ("True", True), ("None", None)]:
    api("StepController.update", f"t={label}", lambda t=t: STEP.update(t, (0, 0, 0, 0, 0), S0))
for label, m in [("nan x", (math.nan, 0, 0, 0, 0)), ("inf v", (0, 0, 0, math.inf, 0)), ("4 values", (0, 0, 0, 0)),
                 ("strings", ("a",) * 5), ("digit strings", ("1",) * 5), ("bools", (True,) * 5), ("None", None), ("(5, 1) array", np.zeros((5, 1)))]:
    api("StepController.update", f"measurement {label}", lambda m=m: STEP.update(0.0, m, S0))
api("StepController.update", "state not a ControllerState", lambda: STEP.update(0.0, (0, 0, 0, 0, 0), (0, 0)))
api("StepController.update", "state with NaN", lambda: STEP.update(0.0, (0, 0, 0, 0, 0), S0._replace(law=(math.nan,) * 4)))
api("StepController", "ts 0", lambda: StepController(make_controller("pid"), FigureEight(), ts=0.0))
api("StepController", "controller not a Controller", lambda: StepController(PID(), FigureEight()))

# --- the after-transient window
RES = simulate(BASE)
for label, tr in [("nan", math.nan), ("-1", -1.0), ("'1'", "1"), ("True", True), ("t_end", 1.0), ("inf", math.inf)]:
    api("compute_metrics", f"transient_s={label}", lambda tr=tr: compute_metrics(RES, transient_s=tr))
api("CompareSpec", "transient_s >= t_end", lambda: CompareSpec(t_end=4.0, transient_s=5.0))
api("reproduce.configs", "transient_s >= t_end", lambda: reproduce_configs("koala-lab", t_end=10.0, transient_s=12.0))
api("register_law", "not importable", lambda: register_law("no_such_package.law"))
api("registry.module_named", "'ismcc'", lambda: module_named("ismcc"))

# --- CLI
out = str(TMP / "o")
cli("ismc simulat", "simulat")
cli("simulate --traction-control maybe", "simulate", "--traction-control", "maybe")
cli("batch --vary load_share=0.2:0.7", "batch", "--runs", "2", "--controller", "ismc", "--scenario", "koala-lab-traction",
    "--vary", "load_share=0.2:0.7", "--out", out + "-tc")
cli("simulate --t-edn 3", "simulate", "--t-edn", "3")
cli("simulate --controller ismcc", "simulate", "--controller", "ismcc")
for extra in (["--transient", "10", "--t-end", "10"], ["--transient", "90"], ["--transient", "nan"],
              ["--transient", "-1"], ["--transient", "abc"]):
    cli("simulate " + " ".join(extra), "simulate", *extra)
cli("reproduce --transient 80", "reproduce", "--transient", "80", "--out", out)
cli("compare --t-end 4 --transient 5", "compare", "--t-end", "4", "--transient", "5", "--out", out)
for extra in (["--gain", "law.kp=0.01:12"], ["--gain", "law.gain=1:2"], ["--gain", "mass=3:4"], ["--gain", "law.kp"],
              ["--gain", "law.kp=5:12", "--quantile", "120"], ["--gain", "law.kp=5:12", "--vary", "law.kp=5:6"],
              ["--gain", "law.kp=5:12", "--trials", "0"]):
    cli("tune " + " ".join(extra), "tune", "--controller", "pid", *extra, "--out", out)
api("TuneSpec", "no gains", lambda: TuneSpec(law="pid", gains={}))
api("TuneSpec", "tv_max -1", lambda: TuneSpec(law="pid", gains={"law.kp": (5.0, 12.0)}, tv_max=-1.0))
cli("compare --vary law.gain=0.5:2 with pid", "compare", "--controller", "pid,ismc", "--vary", "law.gain=0.5:2", "--out", out)
cli("--out a file", "simulate", "--t-end", "1", "--out", str(TMP / "afile"))
cli("--out under a file", "simulate", "--t-end", "1", "--out", str(TMP / "afile" / "x"))
cli("--out read-only", "simulate", "--t-end", "1", "--out", "/sys/ismc-x")
cli("--out ''", "simulate", "--t-end", "1", "--out", "")
for flag, values in [("--t-end", ["1e308", "0", "-1", "nan", "inf", "1.02", "abc", ""]), ("--ts", ["1e-7", "0", "nan", "x", "1e308"]),
                     ("--seed", ["-1", "1.5", "9" * 20]), ("--controller", ["lqr"]), ("--reference", ["spiral"]),
                     ("--scenario", ["mars"])]:
    for v in values:
        cli(f"simulate {flag} {v!r}", "simulate", flag, v)
for extra in (["--scenario", "koala-speed"], ["--scenario", "koala-lab-slippery"], ["--ts", "0.0125"]):
    cli(f"simulate --plant mujoco {' '.join(extra)}", "simulate", "--plant", "mujoco", "--t-end", "1", *extra)
DRV = ["drive", "--port", "/nonexistent/koala", "--controller", "pid", "--t-end", "1"]
import os as _os  # noqa: E402
for _a, _b in (("loop1", "loop2"), ("loop2", "loop1"), ("dangling", "nothere")):
    if not _os.path.lexists(TMP / _a):
        _os.symlink(TMP / _b, TMP / _a)
for extra in (["--timeout", "1e308"], ["--timeout", "1e-320"], ["--period", "1e308"], ["--period", "1e-320"],
              ["--stop-proximity", "5000"], ["--min-battery", "nan"], ["--min-battery", "-1"], ["--sensor-every", "0"],
              ["--out", str(TMP / "afile")], ["--out", str(TMP / "afile" / "x")], ["--out", str(TMP / "loop1")],
              ["--out", str(TMP / "dangling")], ["--out", "/sys/ismc-x"]):
    cli("drive " + " ".join(extra).replace(str(TMP), "TMP"), *DRV, *extra)
cli("drive --speed-lead 9", *DRV, "--speed-lead", "9")
# --- references from data (docs/references.md)
from ismc.references import Reference  # noqa: E402
for _name, _text in [("nocol.csv", "t,x\n0,0\n1,1\n2,2\n"), ("order.csv", "t,x,y\n0,0,0\n1,1,0\n1,2,0\n"),
                     ("nan.csv", "t,x,y\n0,0,0\n1,nan,0\n2,2,0\n"), ("short.csv", "t,x,y\n0,0,0\n1,1,0\n"),
                     ("way.csv", "x,y\n0,0\n1,0\n"), ("junk.parquet", "not parquet")]:
    (TMP / _name).write_text(_text)
    api("Reference.from_file", _name, lambda n=_name: Reference.from_file(TMP / n))
    cli(f"simulate --reference {_name}", "simulate", "--reference", str(TMP / _name))
api("Reference.from_file", "missing file", lambda: Reference.from_file(TMP / "missing.csv"))
api("Reference.from_waypoints", "neither speed nor times", lambda: Reference.from_waypoints([(0, 0), (1, 0)]))
api("Reference.from_waypoints", "times too fast", lambda: Reference.from_waypoints([(0, 0), (3, 0)], times=[0, 2]))
api("Reference.from_waypoints", "repeated point", lambda: Reference.from_waypoints([(0, 0), (0, 0)], speed=0.1))
api("Reference.from_samples", "t not increasing", lambda: Reference.from_samples([0, 2, 1], [(0, 0), (1, 0), (2, 0)]))
api("Reference.from_function", "f returns NaN", lambda: Reference.from_function(lambda t: (math.nan, 0.0), 1.0))
api("paper_experiment", "t_end past a table's end", lambda: paper_experiment(
    "pid", "ideal", t_end=10.0, reference=Reference.from_samples([0, 1, 2], [(0, 0), (0.1, 0), (0.2, 0)])))
for extra in (["--reference", "circle", "--radius", "2", "--period", "10"], ["--reference", "eight", "--radius", "1"],
              ["--waypoints", "0,0 1,0"], ["--waypoints", "0,0 1,0", "--reference", "eight", "--speed", "0.1"]):
    cli("simulate " + " ".join(extra), "simulate", *extra)
cli("drive --period 20 (infeasible eight)", *DRV[:-2], "--period", "20")
IDF = ["identify", "--plant", "koala-speed"]
for extra in (["--peak", "0.6"], ["--accel", "0"], ["--accel", "5"], ["--settle", "-1"], ["--period", "nan"],
              ["--speed-interface", "lag_time=-1"], ["--speed-interface", "nope=1"], ["--out", "x.csv"]):
    cli("identify " + " ".join(extra), *IDF, *extra)
cli("identify --plant koala-lab", "identify", "--plant", "koala-lab")
cli("identify --port /nonexistent/koala", "identify", "--port", "/nonexistent/koala")
(TMP / "empty.toml").write_text("")
for lead in ("2.5", "-1", "nan", "nope", str(TMP / "missing.toml"), str(TMP / "empty.toml")):
    cli(f"simulate --speed-lead {lead}".replace(str(TMP), "TMP"), "simulate", "--scenario", "koala-speed",
        "--t-end", "1", "--speed-lead", lead)
cli("simulate --speed-lead 0.05 on koala-lab", "simulate", "--t-end", "1", "--speed-lead", "0.05")
api("speed_path", "lead=3", lambda: __import__("ismc.experiments.scenarios", fromlist=["x"]).speed_path(
    paper_experiment("pid", "koala-speed").controller, paper_experiment("pid", "koala-speed").plant, lead=3.0))
cli("koala-emulator --fault delay:5:1e308", "koala-emulator", "--link", str(TMP / "k"), "--fault", "delay:5:1e308")
cli("koala-emulator --wall 1,2,3", "koala-emulator", "--link", str(TMP / "k"), "--wall", "1,2,3")
cli("koala-emulator --obstacle 1,1,-0.2", "koala-emulator", "--link", str(TMP / "k"), "--obstacle", "1,1,-0.2")
cli("koala-emulator --battery 99", "koala-emulator", "--link", str(TMP / "k"), "--battery", "99")
# --- issue 20: the Koala 2.5 dialect, the world from a file
cli("drive --stop-distance 10", *DRV, "--stop-distance", "10")
cli("drive --robot koala25 --stop-proximity 500", *DRV, "--robot", "koala25", "--stop-proximity", "500")
cli("drive --robot koala --stop-distance 40", *DRV, "--robot", "koala", "--stop-distance", "40")
cli("drive --robot koala3", *DRV, "--robot", "koala3")
cli("koala-emulator --robot koala3", "koala-emulator", "--link", str(TMP / "k"), "--robot", "koala3")
cli("identify --port --robot koala3", "identify", "--port", "/nonexistent/koala", "--robot", "koala3")
(TMP / "world-bad.toml").write_text("[world]\nwalls = [[1.0, 2.0, 3.0]]\n")
(TMP / "world-none.toml").write_text("[emulator]\nlink = 'x'\n")
cli("koala-emulator --world: a wall of 3 numbers", "koala-emulator", "--link", str(TMP / "k"), "--world",
    str(TMP / "world-bad.toml"))
cli("koala-emulator --world: no [world]", "koala-emulator", "--link", str(TMP / "k"), "--world",
    str(TMP / "world-none.toml"))
cli("koala-emulator --world: a missing file", "koala-emulator", "--link", str(TMP / "k"), "--world",
    str(TMP / "world-missing.toml"))
from ismc.hardware.world import World  # noqa: E402
from ismc.hardware.drive import DriveConfig  # noqa: E402
from ismc.hardware.driver import KoalaDriver  # noqa: E402
api("World", "walls=[[1, 2, 3]]", lambda: World(walls=[[1.0, 2.0, 3.0]]))
api("World", "obstacles radius 0", lambda: World(obstacles=[[1.0, 2.0, 0.0]]))
api("World", "sensor_range=20", lambda: World(sensor_range=20.0))
api("World", "ambient=2000", lambda: World(ambient=2000))
api("DriveConfig", "robot='koala3'", lambda: DriveConfig(robot="koala3"))
api("DriveConfig", "stop_distance=10", lambda: DriveConfig(robot="koala25", stop_distance=10))
api("KoalaDriver", "robot='koala3'", lambda: KoalaDriver("/nonexistent/koala", robot="koala3"))
api("KoalaDriver", "check_version=False without robot", lambda: KoalaDriver("/nonexistent/koala", check_version=False))
for name, text in [("emulate: a wall of 3 numbers", 'kind = "emulate"\nout = "o"\n[emulator]\nlink = "k"\n[world]\nwalls = [[1.0, 2.0, 3.0]]\n'),
                   ("emulate: obstacle radius -1", 'kind = "emulate"\nout = "o"\n[emulator]\nlink = "k"\n[world]\nobstacles = [[1.0, 2.0, -1.0]]\n'),
                   ("emulate: robot koala3", 'kind = "emulate"\nout = "o"\n[emulator]\nlink = "k"\nrobot = "koala3"\n'),
                   ("emulate: battery 31", 'kind = "emulate"\nout = "o"\n[emulator]\nlink = "k"\nbattery = 31\n'),
                   ("emulate: fault delay:5:1e308", 'kind = "emulate"\nout = "o"\n[emulator]\nlink = "k"\nfaults = ["delay:5:1e308"]\n'),
                   ("emulate: no link", 'kind = "emulate"\nout = "o"\n[emulator]\nrobot = "koala"\n'),
                   ("simulate with a [world]", 'kind = "simulate"\nout = "o"\n[world]\nwalls = []\n')]:
    f = TMP / f"{name.replace(' ', '_').replace(':', '')}.toml"
    f.write_text(text)
    cli(f"run: {name}", "run", str(f))
B = ["batch", "--controller", "pid", "--t-end", "1", "--out", out]
for extra in (["--runs", "0"], ["--runs", "1e3"], ["--runs", "1000000000"], ["--runs", "2", "--chunk-size", "1e12"],
              ["--runs", "2", "--chunk-size", "1000000000000"], ["--runs", "2", "--chunk-size", "0"],
              ["--runs", "2", "--record", "3"], ["--runs", "2", "--record", "-1"], ["--runs", "2", "--seed", "-1"],
              ["--runs", "2", "--vary", "lag=-0.01:0.02"], ["--runs", "2", "--vary", "lookahead=-0.1:0.1"],
              ["--runs", "2", "--vary", "mass"], ["--runs", "2", "--vary", "mass=a:b"], ["--runs", "2", "--vary", "mass=1:2:3"],
              ["--runs", "2", "--vary", "mass=3:4", "--vary", "mass=3:4"], ["--runs", "2", "--workers", "2"],
              ["--runs", "2", "--engine", "dask", "--workers", "0"], ["--runs", "2", "--engine", "spark"],
              ["--runs", "2", "--transient", "3"], ["--runs", "2", "--transient", "nan"], ["--runs", "2", "--sead", "3"],
              ["--runs", "2", "--vary", "law.gain=0.5:2"], ["--runs", "2", "--vary", "law.pid.kp=5:10"]):
    cli("batch " + " ".join(extra), *B, *extra)
cli("batch --out a file", "batch", "--controller", "pid", "--runs", "2", "--out", str(TMP / "afile"))
cli("batch --out ''", "batch", "--controller", "pid", "--runs", "2", "--out", "")
cli("batch --out read-only", "batch", "--controller", "pid", "--runs", "2", "--out", "/sys/ismc-x")
cli("batch --t-end 1e308", "batch", "--controller", "pid", "--runs", "2", "--out", out, "--t-end", "1e308")
cli("reproduce --out a file", "reproduce", "--out", str(TMP / "afile"))
cli("reproduce --scenario mars", "reproduce", "--scenario", "mars")
cli("report of a non-campaign", "report", str(TMP))
cli("report --out read-only", "report", str(TMP), "--out", "/sys/ismc-x")
cli("plot of a missing dir", "plot", str(TMP / "nothing"))
cli("plot --dpi 5", "plot", str(TMP), "--dpi", "5")
cli("run a missing file", "run", str(TMP / "missing.toml"))
cli("run a directory without experiment", "run", str(TMP))
for name, text in [("bad TOML", "kind = \n"), ("unknown kind", 'kind = "x"\nout = "o"\n'), ("no out", 'kind = "simulate"\n'),
                   ("mass -1", 'kind = "simulate"\nout = "o"\n[config.plant.robot]\nmass = -1.0\n'),
                   ("unknown key", 'kind = "simulate"\nout = "o"\n[config]\nmas = 1\n'),
                   ("unknown law", 'kind = "simulate"\nout = "o"\n[config.controller.law]\nname = "lqr"\n'),
                   ("ISMC gain on a PID", 'kind = "simulate"\nout = "o"\n[start]\ncontroller = "pid"\n[config.controller.law]\ngain = 1.0\n'),
                   ("string for a number", 'kind = "simulate"\nout = "o"\n[config]\nts = "0.05"\n'),
                   ("bool for a number", 'kind = "simulate"\nout = "o"\n[config]\nts = true\n'),
                   ("bad range", 'kind = "campaign"\nout = "o"\n[campaign.vary]\nlookahead = [-0.1, 0.1]\n'),
                   ("out is a file", f'kind = "simulate"\nout = "{TMP / "afile"}"\n'),
                   ("table for kind", 'kind = "reproduce"\nout = "o"\n[campaign]\nruns = 2\n'),
                   ("not UTF-8", None)]:
    f = TMP / f"{name.replace(' ', '_')}.toml"
    if text is None:
        f.write_bytes(b"kind = \"\xff\"\n")
    else:
        f.write_text(text)
    cli(f"run: {name}", "run", str(f))

# --- issue 21: the store's manifest, output paths that would break a dataset, files, arguments
import json as _json
import os as _os

from ismc.experiments.campaign import CampaignSpec, DaskEngine, execute, prepare
from ismc.hardware.emulator import Fault
from ismc.io.store import load_result
from ismc.simulation.metrics import compute_metrics
from ismc.simulation.simulate import simulate

CAMPAIGN = TMP / "campaign"
_spec = CampaignSpec.from_config(BASE, {"mass": (3.0, 4.5)}, runs=4, seed=3, chunk_size=2)
execute(prepare(_spec, CAMPAIGN))
for field, value in (("spec", 1), ("spec.runs", "4"), ("fingerprint", 3), ("columns", "run"), ("sessions", 7)):
    d = TMP / f"manifest-{field}"
    d.mkdir()
    m = _json.loads((CAMPAIGN / "_campaign.json").read_text())
    if "." in field:
        m["spec"]["runs"] = value
    else:
        m[field] = value
    (d / "_campaign.json").write_text(_json.dumps(m))
    cli(f"verify: manifest {field} = {value!r}", "verify", str(d))
    cli(f"report: manifest {field} = {value!r}", "report", str(d))
cli("verify of a non-campaign", "verify", str(TMP / "afile"))
cli("report --out DIR itself", "report", str(CAMPAIGN), "--out", str(CAMPAIGN))
cli("simulate --out inside a campaign", "simulate", "--t-end", "1", "--out", str(CAMPAIGN / "_records" / "run"))
cli("simulate --out a campaign", "simulate", "--t-end", "1", "--out", str(CAMPAIGN))
cli("batch --out inside a campaign", *B[:-1], str(CAMPAIGN / "_records" / "c"), "--runs", "2")
cli("reproduce --out inside a campaign", "reproduce", "--out", str(CAMPAIGN / "_report" / "r"))
cli("compare --out ''", "compare", "--out", "")
cli("compare --out inside a campaign", "compare", "--out", str(CAMPAIGN / "x"))
cli("plot ''", "plot", "")
(TMP / "loop").symlink_to(TMP / "loop")
(TMP / "dangling-out").symlink_to(TMP / "nowhere-out")
for label, path in (("name of 300 bytes", TMP / ("a" * 300)), ("path over PATH_MAX", TMP / "/".join(["b" * 200] * 25)),
                    ("a symlink loop", TMP / "loop" / "x"), ("a dangling symlink", TMP / "dangling-out")):
    cli(f"simulate --out {label}", "simulate", "--t-end", "1", "--out", str(path))
    cli(f"reproduce --out {label}", "reproduce", "--out", str(path))
    cli(f"batch --out {label}", *B[:-1], str(path), "--runs", "2")
    cli(f"report --out {label}", "report", str(CAMPAIGN), "--out", str(path))
own = TMP / "own"
own.mkdir()
(own / "experiment.toml").write_text('# mine\nkind = "simulate"\nout = "."\n[config]\nt_end = 1.0\n')
cli("run --out the file's own directory (would replace it)", "run", str(own / "experiment.toml"), "--out", str(own))
_os.mkfifo(TMP / "pipe.toml")
cli("run a FIFO", "run", str(TMP / "pipe.toml"))
cli("run /dev/zero", "run", "/dev/zero")
for name, text in [("[compare] in a simulate file", 'kind = "simulate"\nout = "o"\n[compare]\nruns = 2\n'),
                   ("[compare] in a campaign file", 'kind = "campaign"\nout = "o"\n[compare]\nruns = 2\n'),
                   ("[compare] in a reproduce file", 'kind = "reproduce"\nout = "o"\n[compare]\nruns = 2\n'),
                   ("5000 nested arrays", "a = " + "[" * 5000 + "]" * 5000 + "\n"),
                   ("2000 nested inline tables", "a = " + "{b = " * 2000 + "1" + "}" * 2000 + "\n"),
                   ("40 nested arrays", "a = " + "[" * 40 + "]" * 40 + "\n"),
                   ("a file over 1 MB", "# " + "x" * 1_000_001 + "\n")]:
    f = TMP / f"{name.replace(' ', '_')}.toml"
    f.write_text(text)
    cli(f"run: {name}", "run", str(f))
for address in ("", "not a url", "http://h:8786", "tcp://h", "tcp://h:99999"):
    cli(f"batch --scheduler {address!r}", *B, "--runs", "2", "--engine", "dask", "--scheduler", address)
cli("batch: kp, ki ranges allowed alone, not together", *B, "--runs", "2", "--vary", "kp=0.5:10", "--vary", "ki=0.5:30")
api("DaskEngine", "scheduler=3", lambda: DaskEngine(scheduler=3))
api("RobotParams", "mass=np.bool_(True)", lambda: RobotParams(mass=np.bool_(True)))
api("Controller", "lookahead=np.bool_(True)", lambda: Controller(lookahead=np.bool_(True)))
api("PID", "kp=np.bool_(True)", lambda: PID(kp=np.bool_(True)))
api("draw_configs", "range ('3', '4')", lambda: draw_configs(BASE, {"mass": ("3", "4")}, 2, 0))
api("draw_configs", "range (True, True)", lambda: draw_configs(BASE, {"mass": (True, True)}, 2, 0))
api("simulate", "record='yes'", lambda: simulate(BASE, record="yes"))
api("CampaignSpec.from_dict", "{'base': 1}", lambda: CampaignSpec.from_dict({"base": 1}))
api("CampaignSpec.from_dict", "ranges {'mass': 3}", lambda: CampaignSpec.from_dict({**_spec.to_dict(), "ranges": {"mass": 3}}))
api("prepare", "out ''", lambda: prepare(_spec, ""))
api("prepare", "out inside a campaign", lambda: prepare(_spec, CAMPAIGN / "_records" / "c"))
api("load_result", "None", lambda: load_result(None))
api("load_result", "''", lambda: load_result(""))
api("compute_metrics", "3", lambda: compute_metrics(3))
api("Fault.parse", "None", lambda: Fault.parse(None))
api("SimulationConfig", "initial_pose of 100 000 elements", lambda: SimulationConfig(initial_pose=(0.0,) * 100_000))


def outcome(case) -> tuple[str, str]:
    area, what, target = case
    err = io.StringIO()
    try:
        if callable(target):
            try:
                target()
            except ParameterError as exc:
                msg = str(exc)
                return ("refused" if "\n" not in msg else "MULTI-LINE"), msg
            except Exception as exc:  # noqa: BLE001 - what we look for
                return "NOT REFUSED", f"{type(exc).__name__}: {exc}"
            return "NOT REFUSED", "accepted"
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = main(target)
            except SystemExit as exc:
                code = exc.code
            except Exception as exc:  # noqa: BLE001
                return "NOT REFUSED", f"traceback: {type(exc).__name__}: {exc}"
        text = err.getvalue().strip()
        ok = code == 2 and len(text.splitlines()) == 1 and "Traceback" not in text
        return ("refused" if ok else f"NOT REFUSED (exit {code})"), text.splitlines()[-1] if text else ""
    finally:
        pass


def main_() -> int:
    rows = [(c[0], c[1], *outcome(c)) for c in CASES]
    bad = [r for r in rows if r[2] != "refused"]
    lines = ["# Bad inputs and how they end", "",
             "Generated by `python docs/make_errors.py`: each input is tried against the API (a "
             "one-line `ParameterError`, a `ValueError`, is *refused*) or the CLI (exit code 2 and one line "
             "on stderr, no traceback, is *refused*).", "",
             "Beyond this list, the fuzz harness of `make test` tries about 295 generated inputs a run "
             "(hypothesis, new ones each run): 60 parameter-class fields, 60 campaign values, 60 step-API "
             "calls and 40 `ismc simulate` argument sets (tests/test_fuzz.py); 25 corrupted campaign stores, "
             "each rerun to the clean table bit for bit (tests/test_store_verify.py); 40 experiment files of "
             "random tables, keys and values, each run or refused in one line, and 8 signals at random moments "
             "of `ismc simulate` and `ismc batch`, each ending in one line with whole outputs "
             "(tests/test_fuzz_files_signals.py). A failure it finds becomes a case here or a test.", "",
             f"**{len(rows)} bad inputs, {len(rows) - len(bad)} refused with one line naming the field or flag, "
             f"{len(bad)} not.**", "",
             "| # | where | input | ends | message |", "|---|---|---|---|---|"]
    for i, (area, what, ends, msg) in enumerate(rows, 1):
        msg = msg.replace(str(TMP), "TMP").replace("|", "\\|")
        lines.append(f"| {i} | {area} | `{what.replace('|', '/')}` | {ends} | {msg[:220]} |")
    Path(__file__).with_name("errors.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    for r in bad:
        print("NOT REFUSED:", r, file=sys.stderr)
    print(f"{len(rows)} cases, {len(bad)} not refused")
    return 0


if __name__ == "__main__":
    sys.exit(main_())
