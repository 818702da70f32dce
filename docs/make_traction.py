"""Regenerate the tables of docs/traction.md:

    python docs/make_traction.py [--runs 1000] [--skip-campaign] [--skip-mujoco] [--only speed|told|demand|laws]

1. Floors: koala-lab-traction at several mu, load shares and masses, the controller told nothing
   of the floor (the driver's limit alone) with traction control off and on, and told the true
   grip; max error after 40 s and the odometry's error at 80 s (from q(0) = 0, encoder odometry).
2. The MuJoCo Koala and the MuJoCo two-wheel robot at several floors, the same three ways.
3. Why the nominal model's bound alone cannot see the Koala's start: the rims' measured
   acceleration against it at the samples the wheels really slip, and its largest value on
   plants that never slip (koala-lab, the campaign's masses), traction control off.
4. The campaign of issue 17 per law, traction control off and on.
5. What the campaign's reference demands of each of its robots (`--only demand`): the motor torque
   and tread force that exact tracking needs, against the driver's limit and the floor's grip,
   and each law's error by the turning resistance it meets.
6. The campaign for every torque law of `ismc compare`'s default set (`--only laws`).
Prints markdown; every number comes from the simulator.
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from ismc.control.traction_control import TractionControl
from ismc.experiments.compare import CompareSpec
from ismc.experiments.parameters import draw_configs
from ismc.experiments.scenarios import paper_experiment
from ismc.models.layers.friction import friction_torque
from ismc.simulation import layout as L
from ismc.simulation.batch import simulate_batch
from ismc.simulation.simulate import simulate

AFTER = "max_error_after_transient_m"  # metres, over the window after the transient (40 s)
FLOORS = [(0.15, 0.5, 3.6), (0.15, 0.33, 2.52), (0.15, 0.33, 5.04), (0.25, 0.33, 3.6), (0.35, 0.5, 3.6),
          (0.35, 0.33, 2.52), (0.5, 0.475, 3.6), (0.9, 0.475, 3.6)]
LAWS = ("pid", "ismc", "discrete-ismc-fast")


def floor_config(law, mu, share, mass, *, mode="off", told=False):
    """koala-lab-traction on floor (mu, load share) with the robot's mass, the controller told
    nothing (traction control `mode`), or told the true grip (traction control off)."""
    cfg = paper_experiment(law, "koala-lab-traction", torque_limit="driver")
    p = cfg.plant
    p = dataclasses.replace(p, traction=dataclasses.replace(p.traction, mu=mu, middle_share=share),
                            robot=dataclasses.replace(p.robot, mass=mass))
    c = dataclasses.replace(cfg.controller, traction_control=TractionControl(mode=mode))
    if told:  # the true grip: mu and the middle wheel's share
        c = dataclasses.replace(c, traction_mu=mu, driven_share=share)
    return cfg.replace(plant=p, controller=c)


def errors(result):
    rec = result.record
    e = np.hypot(rec[:, L.R_E], rec[:, L.R_E + 1])
    k40 = int(round(40.0 / result.config.ts))
    st, m = rec[-1, L.R_STATE:L.R_STATE + L.N_STATE], rec[-1, L.R_SEEN:L.R_SEEN + 5]  # the pose the law used
    flags = int(np.nansum(rec[:, L.R_SLIP:L.R_SLIP + 2].max(axis=1)))
    return 100 * np.nanmax(e[k40:]), 1000 * np.hypot(m[0] - st[0], m[1] - st[1]), flags, result.status


def cell(r):
    return f"{r[0]:.2f} / {r[1]:.1f}" + ("" if r[3] == "ok" else f" ({r[3]})")


def floors_table():
    print("| law | mu | load share | mass [kg] | told nothing, off: e after 40 s [cm] / odometry at 80 s [mm] | "
          "told nothing, traction control: e / odometry / samples flagged | told the grip: e / odometry |")
    print("|---|---|---|---|---|---|---|")
    for law in LAWS:
        for mu, share, mass in FLOORS:
            off = errors(simulate(floor_config(law, mu, share, mass)))
            on = errors(simulate(floor_config(law, mu, share, mass, mode="on")))
            told = errors(simulate(floor_config(law, mu, share, mass, told=True)))
            print(f"| {law} | {mu} | {share} | {mass} | {cell(off)} | {cell(on)} / {on[2]} | {cell(told)} |")


def mujoco_table():
    from ismc.plants.mujoco_koala import prepare, simulate_mujoco
    print("| robot | mu | law | told nothing, off: e after 40 s [cm] / odometry at 80 s [mm] | "
          "told nothing, traction control: e / odometry / samples flagged | told the grip: e / odometry |")
    print("|---|---|---|---|---|---|")
    for robot, mus in (("koala", (0.2, 0.35, 0.5, 0.8)), ("diffdrive", (0.2, 0.35, 0.5, 0.8))):
        for mu in mus:
            for law in ("pid", "ismc", "discrete-ismc-fast"):
                row = []
                for mode, limit in (("off", "driver"), ("on", "driver"), ("off", "traction")):
                    cfg = paper_experiment(law, "koala-lab", torque_limit="driver", traction_control=mode)
                    cfg = prepare(cfg, limit, robot=robot, mu=mu)
                    row.append(errors(simulate_mujoco(cfg, robot=robot, mu=mu)))
                print(f"| {robot} | {mu} | {law} | {cell(row[0])} | {cell(row[1])} / {row[1][2]} | {cell(row[2])} |",
                      flush=True)


def rim_excess(cfg):
    """Per sample and wheel: the measured rim acceleration over the nominal rolling bound of the
    last two commands, relative to that bound (the detector's test, margin 0), and the true slip."""
    r = simulate(cfg)
    rec, n, tc = r.record, cfg.controller.nominal, cfg.controller.traction_control
    half, rad = 0.5 * n.axle_length, 0.5 * (n.wheel_radius_right + n.wheel_radius_left)
    m = rec[:, L.R_MEAS:L.R_MEAS + 5]
    rim = np.stack([m[:, 3] + half * m[:, 4], m[:, 3] - half * m[:, 4]], axis=1)
    cmd = np.clip(rec[:, L.R_CMD:L.R_CMD + 2], -cfg.controller.torque_limit, cfg.controller.torque_limit)
    j = tc.wheel_inertia / rad ** 2

    def roll(t):
        dv = (t[:, 0] + t[:, 1]) / rad / (n.mass + 2 * j)
        dw = half * (t[:, 0] - t[:, 1]) / rad / (n.inertia + 2 * j * half ** 2)
        return np.stack([dv + half * dw, dv - half * dw], axis=1)

    a1, a2 = np.zeros_like(cmd), np.zeros_like(cmd)
    a1[1:], a2[2:] = roll(cmd[:-1]), roll(cmd[:-2])
    hi = np.maximum(a1, a2)
    a = np.zeros_like(rim)
    a[1:] = (rim[1:] - rim[:-1]) / cfg.ts
    rel = np.where((hi > 0.05) & (rim >= 0), a / np.where(hi > 0.05, hi, 1.0) - 1.0, -np.inf)
    st = rec[:, L.R_STATE:L.R_STATE + L.N_STATE]
    p = cfg.plant.robot
    slip = np.zeros_like(rim)
    if cfg.plant.traction.enabled:
        slip = np.stack([p.wheel_radius_right * st[:, L.X_SPIN_R] - (st[:, L.X_V] + 0.5 * p.axle_length * st[:, L.X_W]),
                         p.wheel_radius_left * st[:, L.X_SPIN_L] - (st[:, L.X_V] - 0.5 * p.axle_length * st[:, L.X_W])],
                        axis=1)
    return rel, np.abs(slip).max(axis=1)


def detector_table():
    print("| plant | law | true slip > 1 cm/s at samples | rim excess over the rolling bound there | "
          "largest excess where nothing slips |")
    print("|---|---|---|---|---|")
    for law in ("pid", "ismc", "discrete-ismc-fast"):
        for mass in (2.52, 3.6, 5.04):
            cfg = paper_experiment(law, "koala-lab")
            cfg = cfg.replace(plant=dataclasses.replace(cfg.plant, robot=dataclasses.replace(cfg.plant.robot, mass=mass)))
            rel, _ = rim_excess(cfg)
            print(f"| koala-lab, m = {mass} kg | {law} | none | - | {np.max(rel):+.2f} |")
        for mu, share, mass in FLOORS[:4]:
            rel, slip = rim_excess(floor_config(law, mu, share, mass))
            ks = np.nonzero(slip > 0.01)[0][:5]
            ex = ", ".join(f"{v:+.2f}" for v in rel[ks].max(axis=1))
            print(f"| mu {mu}, share {share}, m = {mass} kg | {law} | {ks.tolist()} | {ex} | "
                  f"{np.max(rel[slip <= 0.01]):+.2f} |")


def speed_table():
    from ismc.experiments.scenarios import koala_lab_traction
    print("| mu | law | told the floor (auto: off) | told nothing, off | told nothing, traction control |")
    print("|---|---|---|---|---|")
    for mu in (0.2, 0.35, 0.8):
        for law in ("pid", "ismc", "discrete-ismc-fast"):
            row = []
            for limit, mode in (("traction", "auto"), ("driver", "off"), ("driver", "auto")):
                cfg = paper_experiment(law, "koala-speed", limit, mode)
                plant = dataclasses.replace(cfg.plant, traction=dataclasses.replace(koala_lab_traction().traction, mu=mu))
                row.append(cell(errors(simulate(cfg.replace(plant=plant)))))
            print(f"| {mu} | {law} | " + " | ".join(row) + " |", flush=True)


CAMPAIGN = {"mu": (0.15, 0.9), "load_share": (0.33, 0.5), "mass": (2.52, 5.04), "coulomb": (0.0, 0.1)}


def campaign_table(runs: int, ranges=None, title="", laws=("pid", "ismc", "super-twisting", "discrete-ismc",
                                                            "discrete-ismc-fast"), modes=("off", "on")):
    ranges = ranges or CAMPAIGN
    print(f"{title}| law | traction control | runs | p50 [cm] | p95 [cm] | max [cm] | diverged |")
    print("|---|---|---|---|---|---|---|")
    for law in laws:
        for mode in modes:
            base = paper_experiment(law, "koala-lab-traction", torque_limit="driver",
                                    traction_control="off" if mode == "told the grip" else mode)
            cfgs = draw_configs(base, ranges, runs, seed=11)
            if mode == "told the grip":  # each run's floor given to its controller
                cfgs = [c.replace(controller=dataclasses.replace(
                    c.controller, traction_mu=c.plant.traction.mu, driven_share=c.plant.traction.middle_share))
                    for c in cfgs]
            b = simulate_batch(cfgs)
            e = 100 * b.metric(AFTER)
            ok = np.asarray(b.status) == "ok"
            print(f"| {law} | {mode} | {runs} | {np.percentile(e[ok], 50):.2f} | {np.percentile(e[ok], 95):.2f} | "
                  f"{np.max(e[ok]):.2f} | {int((~ok).sum())} |", flush=True)


def tracking_motion(reference, lookahead: float, t_end: float, dt: float = 2e-3):
    """(t, v, omega): the body motion that keeps the output point B exactly on y_d. The heading's
    zero dynamics theta' = (-sin theta y_d1' + cos theta y_d2') / L are integrated by RK4 from the
    reference's tangent at t = 0; v = cos theta y_d1' + sin theta y_d2', omega = theta'."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    _, yd1, _ = reference.evaluate(t)
    half = reference.evaluate(t[:-1] + dt / 2)[1]

    def f(d, th):
        return (-np.sin(th) * d[0] + np.cos(th) * d[1]) / lookahead

    th = np.empty_like(t)
    th[0] = np.arctan2(yd1[0, 1], yd1[0, 0])
    for k in range(len(t) - 1):
        x = th[k]
        k1 = f(yd1[k], x)
        k2 = f(half[k], x + dt / 2 * k1)
        k3 = f(half[k], x + dt / 2 * k2)
        k4 = f(yd1[k + 1], x + dt * k3)
        th[k + 1] = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return t, np.cos(th) * yd1[:, 0] + np.sin(th) * yd1[:, 1], f(yd1.T, th)


def demand(plant, motion, window=(40.0, 80.0)):
    """(peak |motor torque| / available torque, peak |tread force| / grip) over `window` [s], the
    larger of the two sides, for the plant to follow `motion` exactly. Per side (+ right, - left):
    F = m v' / 2 +- (I omega' + 4 mu N_o a q) / D (the traction layer's body equations, with its
    turning resistance), tau = R F + J phi'' + friction(phi'), available min(limit, envelope)."""
    t, v, w = motion
    r, tr, fr, ac = plant.robot, plant.traction, plant.friction, plant.actuator
    m, axle = r.mass, r.axle_length
    n_mid, n_out = tr.middle_share * m * tr.gravity, tr.outer_share * m * tr.gravity
    dv, dw = np.gradient(v, t), np.gradient(w, t)
    root = np.hypot(tr.arm * w, tr.slip_speed)
    turn = 4.0 * tr.mu * n_out * tr.arm * (tr.arm * w / root)
    grip = tr.mu * n_mid + 2.0 * tr.mu * n_out * tr.slip_speed / root
    sel = (t >= window[0]) & (t <= window[1])
    torque, force = 0.0, 0.0
    for sign, radius, coulomb, viscous in ((1.0, r.wheel_radius_right, fr.coulomb_right, fr.viscous_right),
                                           (-1.0, r.wheel_radius_left, fr.coulomb_left, fr.viscous_left)):
        f_side = 0.5 * m * dv + sign * (r.inertia * dw + turn) / axle
        spin, spin_rate = (v + sign * 0.5 * axle * w) / radius, (dv + sign * 0.5 * axle * dw) / radius
        tau = radius * f_side + tr.wheel_inertia * spin_rate + friction_torque(spin, coulomb, viscous,
                                                                                fr.smoothing_speed)
        up = np.minimum(ac.torque_limit, ac.stall_torque * (1.0 - spin / ac.no_load_speed))
        down = np.minimum(ac.torque_limit, ac.stall_torque * (1.0 + spin / ac.no_load_speed))
        torque = max(torque, float(np.max(np.abs(tau[sel]) / np.where(tau >= 0, up, down)[sel])))
        force = max(force, float(np.max(np.abs(f_side[sel]) / grip[sel])))
    return torque, force


def demand_table(runs: int, laws=("ismc", "discrete-ismc-fast", "adaptive-ismc")):
    """The campaign's robots by the turning resistance 4 mu N_o a they meet: what exact tracking
    demands of them, and each law's p50 / p95 error after 40 s there (told nothing, mode auto)."""
    base = paper_experiment(laws[0], "koala-lab-traction", torque_limit="driver")
    motion = tracking_motion(base.reference, base.controller.lookahead, base.t_end)
    cfgs = draw_configs(base, CAMPAIGN, runs, seed=11)
    need = np.array([demand(c.plant, motion) for c in cfgs])
    turn = np.array([4 * c.plant.traction.mu * c.plant.traction.outer_share * c.plant.robot.mass
                     * c.plant.traction.gravity * c.plant.traction.arm for c in cfgs])
    errs = {}
    for law in laws:
        b = simulate_batch(draw_configs(paper_experiment(law, "koala-lab-traction", torque_limit="driver"),
                                        CAMPAIGN, runs, seed=11))
        ok = np.asarray(b.status) == "ok"
        errs[law] = np.where(ok, 100 * b.metric(AFTER), np.inf)
    print(f"Of the {runs} robots, {int((need > 1).any(axis=1).sum())} would need more torque than the driver "
          f"gives or more force than the floor grips to track the eight exactly after 40 s; the largest "
          f"demands are {need[:, 0].max():.2f} of the available torque and {need[:, 1].max():.2f} of the grip.\n")
    print("| turning resistance [N m] | runs | peak torque / available | peak force / grip | "
          + " | ".join(f"{law} p50 / p95 [cm]" for law in laws) + " |")
    print("|---|---|---|---|" + "---|" * len(laws))
    for lo, hi in ((0.0, 0.25), (0.25, 0.5), (0.5, 1.0), (1.0, np.inf)):
        s = (turn >= lo) & (turn < hi)
        if not s.any():
            continue
        cells = " | ".join(f"{np.percentile(errs[law][s], 50):.2f} / {np.percentile(errs[law][s], 95):.2f}"
                           for law in laws)
        span = f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">= {lo:g}"
        print(f"| {span} | {int(s.sum())} | {need[s, 0].max():.2f} | {need[s, 1].max():.2f} | {cells} |")
    print("\nAll runs: " + ", ".join(f"{law} p50 {np.percentile(e, 50):.2f} / p95 {np.percentile(e, 95):.2f} cm"
                                   for law, e in errs.items()) + ".")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--skip-mujoco", action="store_true")
    ap.add_argument("--only", choices=("speed", "told", "demand", "laws"), default=None,
                    help="just one table: the speed path, the campaign told the grip, its demands, or every law")
    args = ap.parse_args()
    if args.only == "speed":
        speed_table()
        raise SystemExit(0)
    if args.only == "laws":
        campaign_table(args.runs, laws=CompareSpec().laws)
        raise SystemExit(0)
    if args.only == "demand":
        demand_table(args.runs)
        raise SystemExit(0)
    if args.only == "told":
        for share in ((0.33, 0.5), (0.4, 0.5)):
            campaign_table(args.runs, {**CAMPAIGN, "load_share": share}, laws=("ismc", "discrete-ismc-fast"),
                           modes=("told the grip",), title=f"load_share {share[0]}-{share[1]}:\n\n")
            print()
        raise SystemExit(0)
    print("### Floors\n")
    floors_table()
    if not args.skip_mujoco:
        print("\n### MuJoCo\n")
        mujoco_table()
    print("\n### The nominal model's bound at the start\n")
    detector_table()
    if not args.skip_campaign:
        print("\n### Campaign\n")
        campaign_table(args.runs)
        print()
        campaign_table(args.runs, {**CAMPAIGN, "load_share": (0.4, 0.5)}, laws=("ismc", "discrete-ismc-fast"),
                       title="The same with load_share 0.4 to 0.5 (the corner below 0.4 is a turning problem):\n\n")
