"""References from data (ismc.references.tabulated): the C2 spline against theory, the time law
against the limits, each door (API, CLI, experiment file, `ismc drive` on the emulator), and
bad files refused in one line.

The spline is the clamped cubic spline, so its errors have closed-form bounds (Hall & Meyer,
"Optimal error bounds for cubic spline interpolation", J. Approx. Theory 16, 1976): on knots
spaced h, |f - s| <= 5/384 h^4 max|f''''|, |f' - s'| <= (sqrt(3)/216 + 1/24) h^3 max|f''''|,
|f'' - s''| <= (1/12 + h / 3 h) ... = (1/12 + 1/3) h^2 max|f''''|.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ismc.errors import ParameterError
from ismc.experiments.scenarios import paper_experiment
from ismc.models.robot import RobotParams
from ismc.references import Circle, FigureEight, Reference, Tabulated
from ismc.references.spline import TABLE_HEADER
from ismc.references.tabulated import KOALA_TORQUE_LIMIT, MARGIN, TIME_QUANTUM, from_waypoints
from ismc.simulation.packing import N_REF, pack, reference_vector
from ismc.simulation.simulate import simulate


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def _pieces(ref: Tabulated):
    """(knots (n + 1,), coefficients (n, 2, 4)) of the packed table."""
    p = reference_vector(ref)
    n = int(p[0])
    knots = p[TABLE_HEADER:TABLE_HEADER + n + 1]
    return knots, p[TABLE_HEADER + n + 1:].reshape(n, 2, 4)


RNG = np.random.default_rng(7)
T_RAND = np.cumsum(RNG.uniform(0.2, 1.5, 25)) - 0.2
XY_RAND = RNG.normal(0.0, 1.0, (25, 2))


# --------------------------------------------------------------------------- the spline, theory

def test_the_spline_interpolates_the_samples_exactly():
    ref = Reference.from_samples(T_RAND, XY_RAND)
    y, _, _ = ref.evaluate(T_RAND)
    np.testing.assert_allclose(y, XY_RAND, rtol=0, atol=1e-12)


def test_the_spline_is_scipys_clamped_spline():
    """The same end conditions give scipy's CubicSpline (an independent implementation) to
    rounding: values, first and second derivatives, between and at the knots."""
    from scipy.interpolate import CubicSpline
    v0, v1 = (0.3, -0.2), (-0.1, 0.4)
    ref = Reference.from_samples(T_RAND, XY_RAND, start_velocity=v0, end_velocity=v1)
    cs = CubicSpline(T_RAND, XY_RAND, bc_type=((1, v0), (1, v1)))
    t = np.linspace(T_RAND[0], T_RAND[-1], 1001)
    y, y1, y2 = ref.evaluate(t)
    np.testing.assert_allclose(y, cs(t), atol=1e-12)
    np.testing.assert_allclose(y1, cs(t, 1), atol=1e-11)
    np.testing.assert_allclose(y2, cs(t, 2), atol=1e-10)
    np.testing.assert_allclose(ref.evaluate(T_RAND[0])[1], v0, atol=1e-12)
    np.testing.assert_allclose(ref.evaluate(T_RAND[-1])[1], v1, atol=1e-12)


def test_derivatives_match_central_differences():
    ref = Reference.from_samples(T_RAND, XY_RAND)
    knots, _ = _pieces(ref)
    mid = 0.5 * (knots[:-1] + knots[1:])       # inside the segments: y''' is constant there
    h = 1e-5
    y, y1, y2 = ref.evaluate(mid)
    yp, y1p, _ = ref.evaluate(mid + h)
    ym, y1m, _ = ref.evaluate(mid - h)
    np.testing.assert_allclose((yp - ym) / (2 * h), y1, atol=1e-8)   # exact for a cubic, up to rounding
    np.testing.assert_allclose((y1p - y1m) / (2 * h), y2, atol=1e-6)


def test_the_spline_is_c2_at_every_knot():
    """Each segment's cubic at its right end equals the next one's at its left end in value,
    slope and curvature (to rounding); the third derivative jumps (a cubic spline is not C3)."""
    ref = Reference.from_samples(T_RAND, XY_RAND)
    knots, c = _pieces(ref)
    h = np.diff(knots)[:-1, None]
    left = c[:-1]
    right = c[1:]
    value = left[..., 0] + h * (left[..., 1] + h * (left[..., 2] + h * left[..., 3]))
    slope = left[..., 1] + h * (2 * left[..., 2] + 3 * h * left[..., 3])
    curv = 2 * left[..., 2] + 6 * h * left[..., 3]
    scale = 1.0 + np.abs(c).max()
    np.testing.assert_allclose(value, right[..., 0], atol=1e-12 * scale)
    np.testing.assert_allclose(slope, right[..., 1], atol=1e-11 * scale)
    np.testing.assert_allclose(curv, 2 * right[..., 2], atol=1e-10 * scale)
    assert np.max(np.abs(6 * left[..., 3] - 6 * right[..., 3])) > 1e-3   # the guard: y''' does jump


def test_a_cubic_is_reproduced_exactly():
    """A cubic with its exact end slopes is its own clamped spline: from_samples returns it."""
    t = np.array([0.0, 0.7, 1.1, 2.5, 3.0, 4.2])
    f = lambda s: np.stack([0.2 - 0.1 * s + 0.05 * s ** 3, 1.0 + 0.3 * s ** 2 - 0.02 * s ** 3], -1)  # noqa: E731
    df = lambda s: np.stack([-0.1 + 0.15 * s ** 2, 0.6 * s - 0.06 * s ** 2], -1)  # noqa: E731
    ref = Reference.from_samples(t, f(t), start_velocity=df(0.0), end_velocity=df(4.2))
    s = np.linspace(0, 4.2, 97)
    y, y1, y2 = ref.evaluate(s)
    np.testing.assert_allclose(y, f(s), atol=1e-13)
    np.testing.assert_allclose(y1, df(s), atol=1e-12)
    np.testing.assert_allclose(y2, np.stack([0.3 * s, 0.6 - 0.12 * s], -1), atol=1e-11)


@pytest.mark.parametrize("dt", [0.05, 0.2])
def test_the_sampled_eight_is_within_the_hall_meyer_bounds(dt):
    """from_function(FigureEight()) against the analytic eight: within the clamped spline's
    closed-form bounds with max|y''''| = a1 (2 pi / T)^4 (the x component's)."""
    eight = FigureEight()
    ref = Reference.from_function(eight, 80.0, dt=dt)
    f4 = eight.amplitude_x * (2 * np.pi / eight.period) ** 4
    t = np.linspace(0.0, 80.0, 4001)
    y, y1, y2 = ref.evaluate(t)
    e, e1, e2 = eight.evaluate(t)
    assert np.max(np.abs(y - e)) <= 5 / 384 * dt ** 4 * f4 * 1.0001 + 1e-15
    assert np.max(np.abs(y1 - e1)) <= (math.sqrt(3) / 216 + 1 / 24) * dt ** 3 * f4 * 1.0001 + 1e-14
    assert np.max(np.abs(y2 - e2)) <= (1 / 12 + 1 / 3) * dt ** 2 * f4 * 1.0001 + 1e-13


def test_outside_the_samples_the_ends_are_held_at_rest():
    ref = Reference.from_samples(T_RAND + 1.0, XY_RAND)
    y, y1, y2 = ref.evaluate(np.array([0.0, 0.5, T_RAND[-1] + 2.0, 1e6]))
    np.testing.assert_array_equal(y[:2], [XY_RAND[0]] * 2)
    np.testing.assert_allclose(y[2:], [XY_RAND[-1]] * 2, atol=1e-12)
    assert not np.any(y1) and not np.any(y2)
    assert ref.duration == T_RAND[-1] + 1.0
    with pytest.raises(ParameterError, match=rf"t_end = 40 s is beyond the reference's last sample at "
                                             rf"{ref.duration:g} s \(after it the table holds its end point at rest\)"):
        paper_experiment("ismc", "ideal", reference=ref, t_end=40.0)


def test_a_function_of_t_and_a_reference_subclass_are_tracked_as_tables():
    """A user subclass of Reference that defines only `evaluate` is refused by the kernel with a
    pointer to from_function, and tracked through it."""
    class Spiral(Reference):
        name = "spiral"

        def evaluate(self, t):
            t = np.asarray(t, dtype=float)
            r, w = 0.5 + 0.01 * t, 2 * np.pi / 20
            y = np.stack([r * np.cos(w * t), r * np.sin(w * t)], -1)
            y1 = np.stack([0.01 * np.cos(w * t) - r * w * np.sin(w * t), 0.01 * np.sin(w * t) + r * w * np.cos(w * t)], -1)
            return y, y1, np.zeros_like(y)

    with pytest.raises(ParameterError, match=r"reference Spiral has kind None, which the kernel does not evaluate.*"
                                             r"Reference.from_function\(ref, t_end\)"):
        simulate(paper_experiment("ismc", "ideal", reference=Spiral(), t_end=2.0))
    ref = Reference.from_function(Spiral(), 20.0)
    np.testing.assert_allclose(ref.evaluate(7.3)[0], Spiral().evaluate(7.3)[0], atol=1e-7)
    np.testing.assert_allclose(ref.evaluate(0.0)[1], Spiral().evaluate(0.0)[1], atol=1e-15)
    g = Reference.from_function(lambda t: (0.3 * np.cos(t / 5), 0.3 * np.sin(t / 5)), 10.0)
    # end velocities from f's one-sided differences: (0, 0.06) at t = 0 to ~1e-9
    np.testing.assert_allclose(g.evaluate(0.0)[1], [0.0, 0.06], atol=1e-8)
    with pytest.raises(ParameterError, match=r"f\(0\) must return 2 finite numbers"):
        Reference.from_function(lambda t: (np.nan, 0.0), 1.0)
    with pytest.raises(ParameterError, match=r"f\(0\) raised ZeroDivisionError: float division by zero"):
        Reference.from_function(lambda t: (1.0 / t, 0.0), 1.0)
    with pytest.raises(ParameterError, match=r"t_end must be a whole number \(>= 2\) of dt = 0.05 s, got 1.01 s"):
        Reference.from_function(lambda t: (t, t), 1.01)


def test_the_table_round_trips_through_plain_data():
    from ismc.simulation.config import SimulationConfig
    ref = Reference.from_waypoints([(0, 0), (0.5, 0.2), (1.0, 0.0)], speed=0.2)
    cfg = paper_experiment("ismc", "ideal", reference=ref)
    back = SimulationConfig.from_dict(cfg.to_dict())
    assert back == cfg and back.reference.source == "waypoints"
    assert np.array_equal(_bits(reference_vector(back.reference)), _bits(reference_vector(ref)))


# --------------------------------------------------------------------------- feasibility and the time law

def test_the_torque_the_nominal_model_needs_is_the_closed_form():
    """A straight run at constant acceleration a: omega = 0, so each wheel needs r m a / 2."""
    a = 0.02
    t = np.linspace(0.0, 6.0, 31)
    ref = Reference.from_samples(t, np.stack([0.5 * a * t ** 2, 0 * t], -1), start_velocity=(0, 0),
                                 end_velocity=(a * 6.0, 0))
    robot = RobotParams()
    rep = ref.feasibility(robot, torque_limit=0.3)
    assert rep["peak_wheel_torque_Nm"] == pytest.approx(robot.wheel_radius_right * robot.mass * a / 2, rel=1e-9)
    assert rep["peak_wheel_accel_m_s2"] == pytest.approx(a, rel=1e-9)
    assert rep["peak_speed_m_s"] == pytest.approx(a * 6.0, rel=1e-12)
    assert rep["torque_ok"] and rep["feasible"]
    assert not ref.feasibility(robot, torque_limit=0.001)["feasible"]
    # a circle at constant speed and turn rate needs no torque at all (no drag in the nominal model)
    assert Circle(radius=0.5, period=20.0).feasibility(robot)["peak_wheel_torque_Nm"] < 1e-12


POINTS = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.3)]


@pytest.mark.parametrize("limits, binding", [
    ({}, "speed"),                                        # the Koala's limits: the speed binds
    ({"max_wheel_accel": 0.01}, "accel"),
    ({"torque_limit": 0.0004}, "torque"),
    ({"robot": RobotParams(max_speed=0.2)}, "wheel"),
])
def test_the_time_law_keeps_within_the_limits_and_meets_the_binding_one(limits, binding):
    speed = 0.2 if binding != "wheel" else 0.2
    ref = from_waypoints(POINTS, speed=speed, **limits)
    robot = limits.get("robot", RobotParams())
    acc = limits.get("max_wheel_accel", 1.0)
    tau = limits.get("torque_limit", KOALA_TORQUE_LIMIT)
    rep = ref.feasibility(robot, max_wheel_accel=acc, torque_limit=tau)
    ratios = {"speed": rep["peak_speed_m_s"] / speed,
              "wheel": rep["peak_wheel_speed_m_s"] / (MARGIN * robot.max_speed),
              "accel": rep["peak_wheel_accel_m_s2"] / (MARGIN * acc),
              "torque": rep["peak_wheel_torque_Nm"] / (MARGIN * tau)}
    assert max(ratios.values()) <= 1.0 + 1e-9, ratios
    # the binding limit is met, but for the duration's rounding up to a whole TIME_QUANTUM
    # (speeds scale by 1 / k, accelerations and torques by 1 / k^2)
    power = 1 if binding in ("speed", "wheel") else 2
    slack = (1 - TIME_QUANTUM / ref.duration) ** power
    assert ratios[binding] >= slack - 1e-9, ratios
    assert ref.duration / TIME_QUANTUM == pytest.approx(round(ref.duration / TIME_QUANTUM), abs=1e-9)
    # through every waypoint, at rest at both ends
    y, y1, _ = ref.evaluate(np.asarray(ref.t))
    np.testing.assert_allclose(y, POINTS, atol=1e-12)
    np.testing.assert_allclose(y1[[0, -1]], 0.0, atol=1e-15)


def test_scaling_the_knots_is_scaling_time():
    """The time law's premise: the spline clamped at rest with knots k t_i is s(t / k)."""
    a = Reference.from_waypoints(POINTS, times=[0, 5, 10, 15, 18], torque_limit=math.inf)
    b = Reference.from_waypoints(POINTS, times=[0, 15, 30, 45, 54], torque_limit=math.inf)
    t = np.linspace(0, 54, 541)
    ya, y1a, y2a = a.evaluate(t / 3)
    yb, y1b, y2b = b.evaluate(t)
    np.testing.assert_allclose(yb, ya, atol=1e-12)
    np.testing.assert_allclose(y1b, y1a / 3, atol=1e-13)
    np.testing.assert_allclose(y2b, y2a / 9, atol=1e-13)


def test_infeasible_waypoint_times_are_refused_in_one_line():
    with pytest.raises(ParameterError) as info:
        Reference.from_waypoints(POINTS, times=[0, 1, 2, 3, 4])
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("waypoints at these times are infeasible: peak wheel speed ")
    assert "m/s > 0.4 m/s" in msg and "peak wheel torque" in msg
    for kw, want in [({}, "give the waypoints a speed"), ({"speed": 0.2, "times": [0, 1, 2, 3, 4]}, "not both"),
                     ({"speed": 0.5}, r"speed must be in \(0, 0.4\] m/s"),
                     ({"times": [0, 1, 1, 3, 4]}, r"times\[2\] = 1 s is not after times\[1\] = 1 s")]:
        with pytest.raises(ParameterError, match=want):
            Reference.from_waypoints(POINTS, **kw)
    with pytest.raises(ParameterError, match=r"points\[2\] repeats points\[1\]"):
        Reference.from_waypoints([(0, 0), (1, 0), (1, 0)], speed=0.1)
    with pytest.raises(ParameterError, match=r"points must hold 2 to 100000 points, got 1"):
        Reference.from_waypoints([(0, 0)], speed=0.1)


# --------------------------------------------------------------------------- in the kernel

@pytest.fixture(scope="module")
def eight_runs():
    """The paper's eight and its table (sampled every 0.05 s) on koala-lab and ideal, ISMC."""
    eight = FigureEight()
    table = Reference.from_function(eight, 80.0)
    out = {}
    for scenario in ("ideal", "koala-lab"):
        out[scenario] = [simulate(paper_experiment("ismc", scenario, reference=r)) for r in (eight, table)]
    return out


def test_the_sampled_eight_tracks_like_the_eight(eight_runs):
    """The table differs from eq. (30) by < 1e-10 m, 1e-8 m/s, 1e-6 m/s^2 (Hall-Meyer, dt =
    0.05 s), so the closed loop's error differs by what the plant amplifies: on the ideal plant
    by < 1e-6 m at any sample, on koala-lab (whose encoder quantization and friction switch can
    flip on a 1e-9 change) its metrics within 0.1 mm. Measured: ideal 2e-9 m; koala-lab metrics
    0.01-0.02 mm."""
    (ea, ta), (la, lt) = eight_runs["ideal"], eight_runs["koala-lab"]
    from ismc.simulation.metrics import compute_metrics
    assert ea.status == ta.status == la.status == lt.status == "ok"
    assert np.max(np.abs(ea.error - ta.error)) < 1e-6
    assert np.max(np.abs(ea.reference - ta.reference)) < 1e-9
    mk, mt = compute_metrics(la), compute_metrics(lt)
    for key in ("max_error_after_transient_m", "rms_error_after_transient_m", "rms_error_m", "max_error_m"):
        assert abs(mk[key] - mt[key]) < 1e-4, (key, mk[key], mt[key])


def test_a_batch_of_tables_and_analytic_references_is_each_run_alone(eight_runs):
    """RP is as wide as the widest table; the narrower rows' padding is never read: every run
    of a mixed batch is the run alone, bit for bit."""
    from ismc.simulation.batch import simulate_batch
    eight = FigureEight()
    table = Reference.from_function(eight, 80.0)
    small = Reference.from_waypoints([(0, 0), (0.5, 0.3), (1.0, 0.0)], speed=0.15)
    cfgs = [paper_experiment("ismc", "koala-lab", reference=eight, t_end=6.0),
            paper_experiment("ismc", "koala-lab", reference=table, t_end=6.0),
            paper_experiment("ismc", "koala-lab", reference=small, t_end=6.0)]
    p = pack(cfgs)
    assert p.RP.shape == (3, len(reference_vector(table))) and len(reference_vector(eight)) == N_REF
    b = simulate_batch(cfgs, record=[0, 1, 2])
    for i, c in enumerate(cfgs):
        assert np.array_equal(_bits(b.records(i).record), _bits(simulate(c).record))
    # and the analytic run is the one of the whole 80-s run's first 6 s
    k = len(b.records(0).t)
    assert np.array_equal(_bits(b.records(0).error), _bits(eight_runs["koala-lab"][0].error[:k]))


def test_the_step_api_gives_the_kernels_commands_on_a_table():
    from ismc.simulation.step import StepController
    ref = Reference.from_waypoints([(0.1, 0), (0.6, 0.0), (0.6, 0.4)], speed=0.15)
    cfg = paper_experiment("ismc", "koala-lab", reference=ref)
    r = simulate(cfg)
    assert r.status == "ok"
    step = StepController(cfg.controller, cfg.reference, ts=cfg.ts)
    state = step.init(r.t[0], r.measurement[0])
    cmds = np.empty_like(r.command)
    for k, t in enumerate(r.t):
        cmds[k], state, _ = step.update(t, r.measurement[k], state)
    assert np.array_equal(_bits(cmds), _bits(r.command))


# --------------------------------------------------------------------------- files and their refusals

def _csv(path, text):
    path.write_text(text)
    return str(path)


TRACK = "t,x,y\n" + "".join(f"{0.5 * i:g},{0.04 * i:.4f},{0.1 * math.sin(0.25 * i):.6f}\n" for i in range(13))


def test_csv_and_parquet_give_the_same_reference(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq
    csv = _csv(tmp_path / "track.csv", TRACK)
    a = Reference.from_file(csv)
    rows = np.loadtxt(csv, delimiter=",", skiprows=1)
    pq.write_table(pa.table({"x": rows[:, 1], "t": rows[:, 0], "y": rows[:, 2], "note": ["a"] * len(rows)}),
                   tmp_path / "track.parquet")
    b = Reference.from_file(tmp_path / "track.parquet")
    assert a.t == b.t and a.x == b.x and a.y == b.y and a.source == "track.csv"
    np.testing.assert_allclose(a.evaluate(rows[:, 0])[0], rows[:, 1:], atol=1e-12)
    way = Reference.from_file(_csv(tmp_path / "way.csv", "x,y\n0,0\n0.5,0\n0.5,0.5\n"), speed=0.1)
    np.testing.assert_allclose(way.evaluate(np.asarray(way.t))[0], [(0, 0), (0.5, 0), (0.5, 0.5)], atol=1e-12)


BAD_FILES = [
    ("missing.csv", None, "reference file '{p}' cannot be read: [Errno 2] No such file or directory"),
    ("nocol.csv", "t,x\n0,0\n1,1\n2,2\n", "reference file '{p}' has no column 'y' (its columns: t, x); it needs "
                                         "columns t, x, y (samples) or x, y (waypoints, with a speed)"),
    ("order.csv", "t,x,y\n0,0,0\n1,1,0\n1,2,0\n3,3,0\n", "reference file '{p}': row 3 (line 4): t = 1 s is not after "
                                                         "the previous row's 1 s; t must be strictly increasing"),
    ("nan.csv", "t,x,y\n0,0,0\n1,nan,0\n2,2,0\n", "reference file '{p}': row 2 (line 3): x = nan; every value must be finite"),
    ("text.csv", "t,x,y\n0,0,0\n1,one,0\n2,2,0\n", "reference file '{p}': row 2 (line 3): x = 'one' is not a number"),
    ("short.csv", "t,x,y\n0,0,0\n1,1,0\n", "reference file '{p}' has 2 rows; a sampled reference (t, x, y) needs 3 to 100000"),
    ("empty.csv", "", "reference file '{p}' is empty; it needs a header row and columns t, x, y"),
    ("way.csv", "x,y\n0,0\n1,0\n", "reference file '{p}' holds waypoints (columns x, y, no t): give their peak speed"),
    ("junk.parquet", "not parquet at all", "reference file '{p}' cannot be read: Could not open Parquet input source"),
    ("track.txt", "t,x,y\n", "reference file '{p}' must be a .csv or .parquet file"),
]


@pytest.mark.parametrize("name, text, want", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_a_bad_file_is_refused_in_one_line(tmp_path, name, text, want):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(ParameterError) as info:
        Reference.from_file(path)
    msg = str(info.value)
    assert "\n" not in msg and want.format(p=path) in msg, msg


def _ismc(*args, cwd=None, timeout=300):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "ismc.cli", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)


def test_the_cli_refuses_bad_files_and_flags_before_any_work(tmp_path):
    for name, text, want in BAD_FILES[1:5]:
        path = _csv(tmp_path / name, text)
        out = _ismc("simulate", "--reference", path)
        assert out.returncode == 2 and out.stdout == "", out
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ismc simulate: error: ") and want.format(p=path) in lines[0]
    for args, want in [(["--reference", "eight", "--radius", "2"], "--radius applies to circle, not eight"),
                       (["--reference", "circle", "--radius", "-1"], "--radius must be in (0, inf), got -1"),
                       (["--reference", "spiral"], "--reference must be one of eight, circle, line or a .csv/.parquet file"),
                       (["--waypoints", "0,0 1,0"], "--waypoints needs --speed M/S"),
                       (["--waypoints", "0,0 1;0", "--speed", "0.1"], "--waypoints point 2 '1' must be X,Y in metres"),
                       (["--reference", "circle", "--radius", "2", "--period", "10"],
                        "reference circle is infeasible for --scenario koala-lab: peak wheel speed 1.357 m/s > 0.4 m/s")]:
        out = _ismc("simulate", *args)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and want in lines[0], (args, out.stderr)


# --------------------------------------------------------------------------- every door

def test_a_csv_and_waypoints_through_simulate_and_batch(tmp_path):
    csv = _csv(tmp_path / "track.csv", TRACK)
    out = _ismc("simulate", "--reference", csv, "--scenario", "koala-lab", "--transient", "3")
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("feasibility of table over 6 s: peak speed ") and lines[0].endswith(": feasible")
    assert lines[1] == "ismc on track.csv, scenario koala-lab, 6 s, Ts = 0.05 s: ok"
    # the same run through the API: the same metrics
    from ismc.simulation.metrics import compute_metrics
    cfg = paper_experiment("ismc", "koala-lab", reference=Reference.from_file(csv), transient_s=3.0)
    m = compute_metrics(simulate(cfg))
    assert f"{m['rms_error_after_transient_m'] * 100:.2f}" in next(x for x in lines if x.startswith("rms |e| t>=3s"))
    out = _ismc("simulate", "--waypoints", "0,0 0.5,0 0.5,0.5", "--speed", "0.15", "--scenario", "ideal")
    assert out.returncode == 0 and "ismc on waypoints, scenario ideal, " in out.stdout, out.stderr
    out = _ismc("simulate", "--reference", "circle", "--radius", "0.5", "--period", "20", "--t-end", "2")
    assert out.returncode == 0 and "feasibility of circle over 2 s: peak speed 0.157 m/s" in out.stdout, out.stderr
    out = _ismc("batch", "--runs", "2", "--controller", "pid", "--reference", csv, "--vary", "mass=3:4",
                "--out", str(tmp_path / "camp"), "--no-progress")
    assert out.returncode == 0, out.stderr
    assert "ismc batch: feasibility of table over 6 s" in out.stderr
    assert "2 runs of pid on koala-lab (track.csv, 6 s)" in out.stdout


def test_an_experiment_file_with_a_file_and_waypoints_reruns_bit_for_bit(tmp_path):
    """name = "file" and name = "waypoints" expand into the table's samples, which the resolved
    experiment.toml stores: it runs again bit for bit without the CSV."""
    from ismc.experiments.experiment import load_experiment, run_experiment
    from ismc.io.store import load_result
    csv = _csv(tmp_path / "track.csv", TRACK)
    head = 'kind = "simulate"\nout = "{out}"\n[start]\nscenario = "{sc}"\ncontroller = "{law}"\n[config]\ntransient_s = 3.0\n'
    (tmp_path / "a.toml").write_text(head.format(out=tmp_path / "a", sc="koala-lab", law="ismc")
                                     + f'[config.reference]\nname = "file"\npath = "{csv}"\n')
    (tmp_path / "b.toml").write_text(head.format(out=tmp_path / "b", sc="ideal", law="pid")
                                     + '[config.reference]\nname = "waypoints"\npoints = [[0, 0], [0.5, 0], [0.5, 0.5]]\n'
                                       'speed = 0.15\n')
    for name in ("a", "b"):
        exp = load_experiment(tmp_path / f"{name}.toml")
        assert exp.config.reference.name == "table" and exp.config.t_end is None
        lines = []
        assert run_experiment(exp, echo=lines.append) == 0
        assert lines[0].startswith("feasibility of table over ") and lines[0].endswith(": feasible")
        assert lines[1].startswith({"a": "ismc on track.csv, 6 s", "b": "pid on waypoints, "}[name])
    (tmp_path / "track.csv").unlink()  # the resolved file holds the samples: it runs without the CSV
    again = load_experiment(tmp_path / "a", out=str(tmp_path / "a2"))
    assert again.config == load_experiment(tmp_path / "a").config
    assert run_experiment(again, echo=lambda _: None) == 0
    assert np.array_equal(_bits(load_result(tmp_path / "a2").record), _bits(load_result(tmp_path / "a").record))
    for key, text, want in [("typo", 'name = "file"\npath = "x.csv"\nspeeed = 1\n',
                             "config.reference.speeed is not a key of a 'file' reference (its keys: name, path, speed)"),
                            ("missing", f'name = "file"\npath = "{tmp_path / "gone.csv"}"\n', "cannot be read"),
                            ("too fast", 'name = "waypoints"\npoints = [[0, 0], [3, 0]]\ntimes = [0, 2]\n',
                             "waypoints at these times are infeasible"),
                            ("infeasible", 'name = "circle"\nradius = 2.0\nperiod = 10.0\n',
                             "reference circle is infeasible for the start's scenario koala-lab")]:
        (tmp_path / "bad.toml").write_text(f'kind = "simulate"\nout = "{tmp_path / "bad"}"\n[config.reference]\n{text}')
        with pytest.raises(ParameterError) as info:
            load_experiment(tmp_path / "bad.toml")
        assert "\n" not in str(info.value) and want in str(info.value), (key, str(info.value))


# --------------------------------------------------------------------------- on the emulator

@pytest.fixture
def emulator():
    from ismc.hardware.emulator import KoalaEmulator
    emu = KoalaEmulator(baud=38400).start()
    yield emu
    emu.stop()


def _drive(emulator, *args, out=None):
    from test_hardware_pty import _ismc as ismc_popen  # the drive tests' own launcher
    proc = ismc_popen("drive", "--port", emulator.port, "--baud", "38400", "--controller", "pid", *args,
                      *(["--out", str(out)] if out else []))
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, stdout, stderr


def test_a_waypoint_list_driven_on_the_emulator(emulator, tmp_path):
    """`ismc drive --waypoints` against the emulated Koala through a real pty: the whole path,
    the feasibility line first, the robot stopped at the end; the measured error stays within
    the 2 cm the simulation of the same run (koala-speed) shows plus the drive's timing noise."""
    code, out, err = _drive(emulator, "--waypoints", "0.1,0 0.4,0 0.4,0.25", "--speed", "0.12", out=tmp_path / "w")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("ismc drive: feasibility of table over ") and lines[0].endswith(": feasible")
    n = round(float(lines[0].split(" over ")[1].split(" s:")[0]) / 0.05)
    assert f"pid on waypoints: {n}/{n} samples" in out and "robot stopped: D,0,0 sent, speeds read back 0, 0" in out
    assert emulator.wait_stopped(timeout=0.5)
    from ismc.io.store import load_result
    res = load_result(tmp_path / "w")
    assert res.status == "ok" and res.config.reference.source == "waypoints"
    assert np.max(np.hypot(*res.error.T)) < 0.02


def test_a_csv_driven_on_the_emulator(emulator, tmp_path):
    csv = _csv(tmp_path / "track.csv", "t,x,y\n" + "".join(
        f"{0.5 * i:g},{0.1 + 0.04 * i:.4f},{0.05 * math.sin(0.3 * i):.6f}\n" for i in range(9)))
    code, out, err = _drive(emulator, "--reference", csv)
    assert code == 0, err
    assert out.splitlines()[0].startswith("ismc drive: feasibility of table over 4 s: ")
    assert "pid on track.csv: 80/80 samples" in out and "robot stopped: D,0,0 sent" in out
    assert emulator.wait_stopped(timeout=0.5)
    err_max = float(out.split("measured error max ")[1].split(" m")[0])
    assert err_max < 0.02
    code, out, err = _drive(emulator, "--reference", str(tmp_path / "gone.csv"))
    assert code == 2 and out == "" and err.count("\n") == 1 and "cannot be read" in err
