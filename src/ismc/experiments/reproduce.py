"""`ismc reproduce`: the paper's experiment (section 6) on the built-in simulated Koala.

Runs the paper's PID and our ISMC (plus the paper's literal sign() ISMC) on the figure-eight,
stores the results, then - from the stored results only - draws figures 3-7 (both ISMC laws side
by side), the sliding variable and a comparison, and writes metrics.json and a self-contained
report.html. One progress line per step goes to `progress` (the CLI sends them to stderr).
"""
from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from pathlib import Path

import ismc
from ismc.experiments.scenarios import SCENARIOS, paper_experiment
from ismc.errors import ParameterError, check_choice, check_int_range
from ismc.plants import MUJOCO_PLANTS, check_mu
from ismc.simulation.metrics import compute_metrics
from ismc.simulation.simulate import simulate
from ismc.simulation.ahead import precompile

# The paper's numbers (section 6): errors after the initial transient, on the real robot.
PAPER = {
    "pid": {"max_error_after_transient_m": 0.10, "note": "tracking errors up to 10 cm on x, y"},
    "ismc": {"max_error_after_transient_m": 0.01, "note": "residual errors of 1 cm maximum"},
}
SCENARIO_DOCS = {
    "ideal": "The nominal Koala (m = 3.6 kg, I = 0.054 kg m^2, R = 45 mm, D = 0.30 m) with every "
             "imperfection off: feedback linearization is exact and only sampling remains.",
    "koala-lab": "The Koala as a lab meets it: effective wheel radius 41.9 mm against the nominal "
                 "45 mm, effective axle 0.32 m, yaw inertia 0.06 kg m^2, gearbox and rolling "
                 "friction (Coulomb 0.030/0.035 N m right/left, viscous 0.002 N m s/rad), a 20 ms "
                 "torque lag, a 0.3 N m driver limit inside a DC-motor envelope (stall 0.6 N m, "
                 "no-load 12 rad/s), 5850-pulse encoders with odometry, and an 11 ms command latency (a serial "
                 "exchange at 38400 baud). Reasons: docs/koala-lab.md.",
    "koala-speed": "koala-lab's physics behind the Koala's own command path: the host sends wheel-speed "
                   "set-points (D command) in units of 1 pulse / 10 ms = 4.5 mm/s, rounded and clamped to "
                   "-127..127, once per 50-ms sample; every 10 ms the firmware's speed PID (K-Team's default "
                   "gains Kp 1000, Ki 800, Kd 100, sum / 2**12, 8-bit PWM) compares them with the encoder "
                   "increment of the last 10 ms and sets the PWM duty that drives the gearmotors in voltage "
                   "(back-EMF, 20 ms electrical lag, 0.3 N m current limit). The host integrates the law's "
                   "pseudo-acceleration from the measured velocity and leads the set-point by the firmware "
                   "loop's ramp lag (0.11 s). Reasons: docs/koala-lab.md, 'The speed path'.",
}
RUNS = ("pid", "ismc", "ismc_sign")
#: Present in a reproduction directory while it is being written (and after a stop): the
#: directory is complete when it is absent and metrics.json is there.
INCOMPLETE_FILE = "INCOMPLETE"


def configs(scenario: str, *, t_end: float | None = None, transient_s: float | None = None,
            torque_limit: str = "traction", speed_lead=None, traction_control: str = "auto") -> dict:
    """The three runs of the reproduction; ismc_sign is the ISMC with the paper's sign().

    t_end [s] shortens the runs (default: the paper's 80 s) and transient_s [s] moves the start
    of the after-transient window (default: 40 s, or half a run of up to 40 s,
    `ismc.simulation.metrics.default_transient`), e.g. for a quick look at a 10-s run; a
    window that would hold no sample (transient_s >= t_end) is refused. speed_lead: the
    identified lead of a speed scenario's set-points (`speed_path`; None: the firmware's).
    traction_control: the controllers' own traction control, "auto", "on" or "off" (docs/traction.md)."""
    from ismc.simulation.metrics import check_window, default_transient

    changes = {}
    if t_end is not None:
        changes["t_end"] = t_end
    end = paper_experiment("pid", scenario, torque_limit, traction_control, speed_lead=speed_lead, **changes).end_time  # checks t_end
    try:
        changes["transient_s"] = (default_transient(end) if transient_s is None
                                  else check_window(transient_s, end))
    except ParameterError as exc:  # the path lets an experiment file point at the key's line
        raise ParameterError(str(exc), path=("transient_s",)) from None
    return {name: paper_experiment(law, scenario, torque_limit, traction_control, speed_lead=speed_lead, **changes)
            for name, law in (("pid", "pid"), ("ismc", "ismc"), ("ismc_sign", "ismc-sign"))}


def sliding_regained(result) -> tuple[float, float]:
    """(last saturated sample time, first later time from which |s| stays inside the boundary
    layer on both channels) [s]; NaN when the run never saturates or never regains it."""
    import numpy as np

    sat = np.flatnonzero(result.saturated)
    t_sat = float(result.t[sat[-1]]) if sat.size else float("nan")
    phi = getattr(result.config.controller.law, "boundary_layer", float("nan"))
    outside = np.flatnonzero(np.max(np.abs(result.sliding), axis=1) > phi)
    t_in = float(result.t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < result.t.size else float("nan")
    return t_sat, t_in


def narrative(metrics: dict, scenario: str, ismc_result=None) -> str:
    """An honest paragraph from the measured numbers."""
    cm = lambda k, key="max_error_after_transient_m": 100 * metrics[k][key]  # noqa: E731
    w = metrics["pid"]["transient_s"]
    lam = metrics["pid"]["config"]["controller"]["law"]
    text = [
        f"The paper reports, on the real Koala, PID tracking errors up to 10 cm on the figure-eight "
        f"and ISMC residual errors of at most 1 cm, after a large initial transient. On the simulated "
        f"'{scenario}' plant we measure, after the transient (t >= {w:g} s), a maximum output error of "
        f"{cm('pid'):.1f} cm for the PID and {cm('ismc'):.2f} cm for the ISMC with a boundary layer "
        f"(RMS {cm('pid', 'rms_error_after_transient_m'):.1f} cm and "
        f"{cm('ismc', 'rms_error_after_transient_m'):.2f} cm). The paper's literal sign() law, switched "
        f"every Ts = 0.05 s, reaches {cm('ismc_sign'):.2f} cm with a torque total variation of "
        f"{metrics['ismc_sign']['torque_total_variation']:.0f} N m against "
        f"{metrics['ismc']['torque_total_variation']:.1f} N m: it chatters.",
        f"Over the whole run the maximum error ({100 * metrics['pid']['max_error_m']:.0f} cm) is the "
        f"initial posture error: the robot starts at (0, 0, 0) while y_d(0) = (1, 0). The paper's gains "
        f"(kp = {lam['kp']}, kd = {lam['kd']}) ask for about 8 m/s^2 on that error, far beyond the torque the "
        f"Koala can deliver, so the command saturates ({100 * metrics['pid']['saturated_fraction']:.0f} % "
        f"of the samples) and anti-windup holds the integrators; the slow closed-loop pole near "
        f"-0.087 1/s then makes the transient last tens of seconds, which is why errors are reported "
        f"after {w:g} s.",
    ]
    if ismc_result is not None:
        t_sat, t_in = sliding_regained(ismc_result)
        text.append(
            f"The ISMC is robust from t = 0 only while its actuators have torque to spare: during the "
            f"saturated start (last saturated sample at t = {t_sat:.2f} s) the sliding variable leaves zero "
            f"(max |s| = {metrics['ismc']['max_abs_s']:.2f} m/s), and |s| stays inside the boundary layer "
            f"only from t = {t_in:.2f} s on. From there the error follows the ideal loop.")
    speed_path = metrics["pid"]["config"]["plant"]["speed_interface"]["enabled"]
    if speed_path:
        text.append(
            "Why the numbers differ from the paper's: on this speed path the robot's own wheel-speed loop "
            "integrates away the wheel friction that the host's PID has to fight on the torque path, so both "
            "laws are left with the ideal loop's slow transient plus the sampling, quantization and latency "
            "of the set-points; the side-by-side section below shows which path reproduces the paper's "
            "ratio of 10 cm to 1 cm and how much the 4.5 mm/s unit contributes.")
    else:
        text.append(
            "Why the numbers differ from the paper's: our plant is a model. Friction levels, the torque lag "
            "and the motor envelope are chosen to be plausible, not measured on a Koala; the PID's residual "
            "error is set mostly by the Coulomb friction it must fight through its slow integral, so a "
            "different floor or gearbox moves it proportionally. The ISMC's residual is close to the ideal "
            "loop's own slow transient (the ISMC makes the loop behave as the undisturbed PID, not better). "
            "We did not model the six-wheel skid-steer's yaw friction.")
    if "ismc_no_latency_max_error_after_transient_m" in metrics:
        text.append(
            f"Timing matters more to the ISMC than to the PID. Its boundary layer "
            f"(phi = {metrics['ismc']['config']['controller']['law']['boundary_layer']:g} m/s) was chosen so "
            f"that the plant's {1000 * metrics['ismc']['config']['plant']['link']['command_latency']:g} ms "
            f"command latency does not make it chatter: without the latency the same ISMC reaches "
            f"{100 * metrics['ismc_no_latency_max_error_after_transient_m']:.2f} cm after the transient. "
            f"A thinner layer, or the paper's sign(), chatters with the latency, and a full sample of "
            f"delay makes the ISMC no better than the PID (docs/koala-lab.md; `python docs/make_sweep.py`).")
    return "\n\n".join(text)


def reproduce(out_dir="out/reproduce", *, scenario: str = "koala-lab", echo=print, progress=None,
              t_end: float | None = None, transient_s: float | None = None,
              command: str | None = None, plant: str = "analytic", torque_limit: str = "traction",
              workers: int = 2, mu: float | None = None, speed_lead=None, traction_control: str = "auto") -> dict:
    """Run, store, plot and report. Returns the metrics dict written to metrics.json.

    Parameters
    ----------
    out_dir : path-like
        Output directory (created): results/<run>/, fig*.png/svg, metrics.json, report.html.
    scenario : str
        A key of `ismc.experiments.scenarios.SCENARIOS`.
    echo : callable
        Receives the summary table and the closing line (default `print`).
    progress : callable, optional
        Receives one line per step as it starts and ends ("[1/4] pid: simulating 80 s ...",
        "[1/4] pid: ok in 0.41 s"); default: no progress lines.
    t_end, transient_s : float, optional
        Run length and start of the after-transient window [s] (see `configs`).
    command : str, optional
        The command line shown in the report's provenance (default: this process's argv).
    plant : str
        "analytic" (the compiled kernel), "mujoco" (the MuJoCo Koala, `ismc.plants.mujoco_koala`)
        or "mujoco-diffdrive" (the MuJoCo two-wheel robot with ball casters); the MuJoCo runs go
        in `workers` processes, the controller's nominal model is the robot's (`prepare`).
    torque_limit : str
        "traction" (default: each wheel kept within the floor's grip as the controller models
        it; on a MuJoCo plant the MJCF's on the floor `mu`, `traction_aware`) or "driver" (the
        driver's limit alone: the controller is told nothing of the floor, traction_mu = 0).
    mu : float, optional
        The MuJoCo plant's tyre-floor friction (`ismc.plants.MU_RANGE`; default: the MJCF's 0.8).
        Refused on the analytic plant, whose floor is the scenario's.
    workers : int
        Processes the MuJoCo runs are spread over (default 2; the analytic runs are compiled and
        run in this process).
    speed_lead : float, Identification or path, optional
        On a speed scenario, the set-points' lead (`ismc.control.identify`; default: the
        firmware's ramp lag, `speed_path`).
    """
    from ismc.io.store import load_result, save_result, write_bytes_atomic, write_json_atomic
    from ismc.report.figures import paper_figures, save_figures
    from ismc.report.html import write_report
    from ismc.report.provenance import provenance

    say = progress if progress is not None else (lambda line: None)
    check_choice("scenario", scenario, tuple(SCENARIOS))
    check_choice("plant", plant, ("analytic", *MUJOCO_PLANTS))
    check_int_range("workers", workers, 1, 256)
    on_mujoco = plant != "analytic"
    if mu is not None:
        if not on_mujoco:
            raise ParameterError(f"mu (--mu) sets a MuJoCo plant's floor: give plant {' or '.join(MUJOCO_PLANTS)}; "
                                 f"the analytic plant's floor is the scenario's")
        mu = check_mu(mu)
    out = Path(out_dir)
    t0 = time.perf_counter()
    cfgs = configs(scenario, t_end=t_end, transient_s=transient_s, torque_limit=torque_limit,
                   speed_lead=speed_lead, traction_control=traction_control)  # checks t_end before any work
    if on_mujoco:
        from ismc.plants.mujoco_koala import model_facts, prepare, simulate_mujoco, simulate_mujoco_batch
        robot = MUJOCO_PLANTS[plant]
        cfgs = {n: prepare(c, torque_limit, robot=robot, mu=mu) for n, c in cfgs.items()}
        simulate_one = functools.partial(simulate_mujoco, robot=robot, mu=mu)
        floor_mu = model_facts(robot=robot, mu=mu).mu
    else:
        simulate_one = simulate
        # the laws' kernels not yet on disk, compiled side by side on the cores (announced)
        precompile((), singles=list(cfgs.values()), workers=workers, progress=say)
    out.mkdir(parents=True, exist_ok=True)
    # until the end, the directory says it is incomplete; metrics.json (written last) and
    # report.html of an earlier run go first, so a stop never leaves one without the other
    write_bytes_atomic(out / INCOMPLETE_FILE, b"ismc reproduce was stopped before it finished writing "
                       b"this directory: run it again\n")
    for name in ("metrics.json", "report.html"):
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    latency = cfgs["ismc"].plant.link.command_latency
    speed_path = cfgs["pid"].plant.speed_interface.enabled
    steps = len(cfgs) + (1 if latency > 0 else 0) + (1 if speed_path else 0) + 1
    results = {}
    if on_mujoco:  # in parallel over the cores: each run is a Python loop over MuJoCo steps
        say(f"[1/{steps}] {', '.join(cfgs)}: simulating {cfgs['pid'].end_time:g} s on MuJoCo {robot}, "
            f"floor mu {floor_mu:g} ({scenario}) ...")
        t_run = time.perf_counter()
        results = dict(zip(cfgs, simulate_mujoco_batch(list(cfgs.values()), workers=workers, robot=robot, mu=mu)))
        say(f"[{len(cfgs)}/{steps}] {', '.join(r.status for r in results.values())} in {time.perf_counter() - t_run:.2f} s")
    for i, (name, cfg) in enumerate(cfgs.items(), 1):
        if on_mujoco:
            break
        say(f"[{i}/{steps}] {name}: simulating {cfg.end_time:g} s on {scenario} ...")
        t_run = time.perf_counter()
        results[name] = simulate(cfg)
        say(f"[{i}/{steps}] {name}: {results[name].status} in {time.perf_counter() - t_run:.2f} s")
    t_sim = time.perf_counter() - t0
    for name, res in results.items():
        save_result(res, out / "results" / name)
    stored = {name: load_result(out / "results" / name) for name in results}

    metrics: dict = {"scenario": scenario, "plant": plant, "torque_limit": torque_limit,
                     "traction_control": traction_control,
                     "ismc_version": ismc.__version__,
                     "command": f"ismc reproduce --scenario {scenario}"
                                + (f" --plant {plant}" if plant != "analytic" else "")
                                + (f" --mu {mu:g}" if mu is not None else "")
                                + (f" --torque-limit {torque_limit}" if torque_limit != "traction" else "")
                                + (f" --traction-control {traction_control}" if traction_control != "auto" else "")}
    if on_mujoco:  # the floor the MuJoCo robot ran on, whether or not the controller was told it
        metrics["floor_mu"] = floor_mu
    for name, res in stored.items():
        m = compute_metrics(res)
        m["status"] = res.status
        m["config"] = res.config.to_dict()
        metrics[name] = m
    metrics["paper"] = PAPER
    if latency > 0:  # what the latency costs the ISMC: the same run with the command acting at t_k
        i = len(cfgs) + 1
        say(f"[{i}/{steps}] ismc without command latency: simulating ...")
        t_run = time.perf_counter()
        link = dataclasses.replace(cfgs["ismc"].plant.link, command_latency=0.0)
        prompt = cfgs["ismc"].replace(plant=dataclasses.replace(cfgs["ismc"].plant, link=link))
        metrics["ismc_no_latency_max_error_after_transient_m"] = \
            (simulate(prompt, record=False) if plant == "analytic" else simulate_one(prompt)) \
            .kernel_metrics["max_error_after_transient_m"]
        say(f"[{i}/{steps}] ismc without command latency: done in {time.perf_counter() - t_run:.2f} s")
    side = None
    if speed_path:  # the side-by-side: the torque path and the speed path's variants
        say(f"[{steps - 1}/{steps}] torque path and speed variants: simulating ...")
        t_run = time.perf_counter()
        metrics["paths"] = compare_paths(scenario, t_end=t_end, transient_s=transient_s, speed_lead=speed_lead)
        side = paths_table(metrics["paths"], metrics["pid"]["transient_s"])
        say(f"[{steps - 1}/{steps}] torque path and speed variants: done in {time.perf_counter() - t_run:.2f} s")
    say(f"[{steps}/{steps}] figures and report: drawing ...")
    t_fig = time.perf_counter()
    figures = paper_figures(stored)
    paths = save_figures(figures, out)
    # the report inlines the SVG files just written: rendering each figure again would double
    # the slowest step of reproduce
    svgs = {k: p["svg"].read_text(encoding="utf-8") for k, p in paths.items()}
    # the first paragraph (the measured numbers beside the paper's) leads the report; the
    # explanations follow the figures they refer to
    summary, _, discussion = narrative(metrics, scenario, stored["ismc"]).partition("\n\n")
    write_report(out / "report.html", results=stored,
                 metrics={k: metrics[k] for k in RUNS}, scenario=scenario,
                 scenario_doc=SCENARIO_DOCS[scenario] + (_mujoco_doc(plant, floor_mu, torque_limit) if on_mujoco else ""),
                 paper=PAPER, figures=svgs,
                 narrative=summary, discussion=discussion, provenance=provenance(command=command),
                 paths=side)
    write_json_atomic(out / "metrics.json", metrics)  # the commit mark: the report is there
    (out / INCOMPLETE_FILE).unlink()
    say(f"[{steps}/{steps}] figures and report: done in {time.perf_counter() - t_fig:.1f} s")
    elapsed = time.perf_counter() - t0
    echo(summary_table(metrics, scenario))
    if side is not None:
        echo(_text_table(side["header"], side["rows"]))
    echo(f"simulated in {t_sim:.2f} s; wrote {out}/ ({', '.join(figures)}, metrics.json, report.html) "
         f"in {elapsed:.1f} s")
    return metrics


def _mujoco_doc(plant: str, mu: float, torque_limit: str) -> str:
    """What the report's scenario paragraph adds on a MuJoCo plant: the body and the floor."""
    body = {"mujoco": "the MuJoCo Koala (six wheels, skid-steer)",
            "mujoco-diffdrive": "the MuJoCo two-wheel robot with a ball caster ahead and one behind"}[plant]
    told = ("the controller is told the floor's grip" if torque_limit == "traction"
            else "the controller is told nothing of the floor")
    return (f" Here these layers act around {body}, whose body, wheels and contacts are MuJoCo's, on a floor of "
            f"tyre friction mu = {mu:g}; {told} (docs/mujoco.md).")


def summary_table(metrics: dict, scenario: str) -> str:
    """The terminal table: our numbers beside the paper's."""
    w = metrics["pid"]["transient_s"]
    rows = [("", "PID", "ISMC (sat)", "ISMC (sign)", "paper PID", "paper ISMC")]
    def fmt(v, scale=100.0, digits=2):
        return f"{scale * v:.{digits}f}"
    spec = [("max |e| whole run [cm]", "max_error_m", 100, 1),
            (f"max |e| t>={w:g}s [cm]", "max_error_after_transient_m", 100, 2),
            (f"rms |e| t>={w:g}s [cm]", "rms_error_after_transient_m", 100, 2),
            ("IAE [m s]", "iae", 1, 3),
            ("torque TV [N m]", "torque_total_variation", 1, 1),
            ("energy [J]", "energy_j", 1, 1),
            ("peak torque [N m]", "peak_torque_nm", 1, 3),
            ("saturated [%]", "saturated_fraction", 100, 1)]
    for label, key, scale, digits in spec:
        paper = [fmt(PAPER[c][key]) if key in PAPER[c] else "" for c in ("pid", "ismc")]
        rows.append((label, *(fmt(metrics[r][key], scale, digits) for r in RUNS), *paper))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    cfg = metrics["pid"]["config"]
    t_end = cfg["t_end"] if cfg.get("t_end") is not None else 80.0
    lines = [f"ismc reproduce - scenario {scenario}, figure-eight (eq. 30), Ts = {cfg['ts']:g} s, "
             f"{t_end:g} s"]
    for r in rows:
        lines.append("  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(r)))
    return "\n".join(lines)


# --------------------------------------------------------------------------- torque path vs speed path

#: the velocity-level law beside each torque-level one in the side-by-side
VELOCITY_LAWS = {"pid": "velocity-pi", "ismc": "velocity-ismc"}


def compare_paths(scenario: str, *, t_end: float | None = None, transient_s: float | None = None,
                  speed_lead=None) -> dict:
    """The paper's two laws on the torque path (koala-lab: torques through eq. 4) and on the
    speed path of `scenario` three ways: the paper's plain integration of the
    pseudo-acceleration into set-points, koala-speed's rule (from the measured velocity, led by
    the on-board loop's ramp lag), and the same with a 45 times finer speed unit (0.1 mm/s) to
    see what the 4.5 mm/s rounding costs; then the velocity-level laws on the same speed path
    (`ismc.control.laws.velocity_pi`, `velocity_ismc`: set-points from the kinematic
    linearization, under the "pid" and "ismc" keys of their row). -> {variant: {law: {max error
    after the transient [m], torque total variation [N m], peak torque [N m], status}}}."""
    from ismc.experiments.scenarios import speed_path
    from ismc.simulation.batch import simulate_batch

    window = configs(scenario, t_end=t_end, transient_s=transient_s)["pid"].transient_s  # as the main runs'
    changes = {"transient_s": window, **({"t_end": t_end} if t_end is not None else {})}
    variants = {}
    for law in ("pid", "ismc"):
        variants[("torque path (koala-lab)", law)] = paper_experiment(law, "koala-lab", **changes)
        speed = paper_experiment(law, scenario, speed_lead=speed_lead, **changes)
        plain = dataclasses.replace(speed.controller, speed_anchor=0.0, speed_lead=0.0)
        variants[("speed path, plain integration", law)] = speed.replace(controller=plain)
        variants[(f"speed path ({scenario})", law)] = speed
        si = speed.plant.speed_interface
        fine_plant = dataclasses.replace(speed.plant, speed_interface=dataclasses.replace(
            si, unit=si.unit / 45, max_units=si.max_units * 45))
        variants[(f"speed path ({scenario}), 0.1 mm/s unit", law)] = speed.replace(
            plant=fine_plant, controller=speed_path(speed.controller, fine_plant, lead=speed_lead))
    for law, vel in VELOCITY_LAWS.items():
        variants[(f"speed path ({scenario}), velocity-level PI / ISMC", law)] = paper_experiment(
            vel, scenario, speed_lead=speed_lead, **changes)
    keys = list(variants)
    res = simulate_batch([variants[k] for k in keys])
    out: dict = {}
    for i, (variant, law) in enumerate(keys):
        out.setdefault(variant, {})[law] = {
            "max_error_after_transient_m": float(res.metric("max_error_after_transient_m")[i]),
            "torque_total_variation": float(res.metric("torque_total_variation")[i]),
            "peak_torque_nm": float(res.metric("peak_torque_nm")[i]),
            "status": str(res.status[i])}
    return out


def paths_table(paths: dict, window: float) -> dict:
    """The report's side-by-side table and its reading, from `compare_paths`' numbers."""
    header = ["path", f"PID max |e| t>={window:g}s [cm]", f"ISMC max |e| t>={window:g}s [cm]",
              "PID torque TV [N m]", "ISMC torque TV [N m]"]
    rows = [[v, f"{100 * r['pid']['max_error_after_transient_m']:.2f}",
             f"{100 * r['ismc']['max_error_after_transient_m']:.2f}",
             f"{r['pid']['torque_total_variation']:.1f}", f"{r['ismc']['torque_total_variation']:.1f}"]
            for v, r in paths.items()]
    rows.append(["paper (real Koala)", "10", "1", "-", "-"])
    names = list(paths)
    tq, plain, speed, fine, vel = (paths[n] for n in names)
    cm = lambda r, law: 100 * r[law]["max_error_after_transient_m"]  # noqa: E731
    text = (
        f"On the torque path the PID's residual ({cm(tq, 'pid'):.1f} cm) is the friction it fights "
        f"through its slow integral and the ISMC removes most of it ({cm(tq, 'ismc'):.2f} cm): the "
        f"paper's ordering and its order of magnitude (10 cm against 1 cm). Behind the Koala's speed "
        f"loop the firmware's own integral rejects the friction at the wheels, so with a set-point rule "
        f"that suits the loop both laws fall to the ideal loop's level ({cm(speed, 'pid'):.2f} and "
        f"{cm(speed, 'ismc'):.2f} cm), and a 45 times finer unit changes them to {cm(fine, 'pid'):.2f} "
        f"and {cm(fine, 'ismc'):.2f} cm: on this model the 4.5 mm/s quantization is not the residual "
        f"the paper names. With the paper's plain integration of the pseudo-acceleration "
        f"(v_cmd(k+1) = v_cmd(k) + Ts u) the ISMC is worse than the PID ({cm(plain, 'ismc'):.1f} "
        f"against {cm(plain, 'pid'):.1f} cm): the law's velocity feedback (kd = 10.6 1/s, plus the "
        f"ISMC's M/phi) closes through the set-point integrator and the on-board loop's 0.1-s lag, "
        f"a loop with too little phase, which winds the set-points onto the 127-unit clamp. "
        f"Designed at the velocity level instead (the set-point from y' = D(q) eta, the on-board loop "
        f"as the actuator, its lag and rounding the matched disturbance) the PI leaves "
        f"{cm(vel, 'pid'):.2f} cm and the ISMC {cm(vel, 'ismc'):.2f} cm at a torque total variation of "
        f"{vel['ismc']['torque_total_variation']:.1f} N m (torque-level ISMC: "
        f"{speed['ismc']['torque_total_variation']:.1f} N m): the sliding term removes what the PI "
        f"leaves, with no velocity measurement in the loop. "
        f"So the paper's numbers are matched in ratio by the torque path; on the speed path the "
        f"torque-level pair would show the paper's ordering only with an on-board loop that leaves "
        f"friction to the host, which the documented firmware does not, and the velocity-level pair "
        f"shows it at a smaller scale (PI {cm(vel, 'pid'):.2f} cm, ISMC {cm(vel, 'ismc'):.2f} cm). The torques of the paper's Fig. 7 are "
        f"what the host computes by eq. (4) on either path (a velocity-level law computes none); the velocities of Fig. 6 are, on the "
        f"speed path, the set-points the firmware tracks (docs/koala-lab.md, 'The speed path').")
    return {"header": header, "rows": rows, "text": text}


def _text_table(header, rows) -> str:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    lines = ["  ".join(str(c).ljust(widths[0]) if i == 0 else str(c).rjust(widths[i]) for i, c in enumerate(r))
             for r in [header] + rows]
    return "\n".join(lines)
