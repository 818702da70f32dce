"""Regenerate the tables of docs/traction.md:

    python docs/make_traction.py [--runs 1000] [--skip-campaign] [--skip-mujoco] [--only speed|told]

1. Floors: koala-lab-traction at several mu, load shares and masses, the controller told nothing
   of the floor (the driver's limit alone) with traction control off and on, and told the true
   grip; max error after 40 s and the odometry's error at 80 s (from q(0) = 0, encoder odometry).
2. The MuJoCo Koala and the MuJoCo two-wheel robot at several floors, the same three ways.
3. Why the nominal model's bound alone cannot see the Koala's start: the rims' measured
   acceleration against it at the samples the wheels really slip, and its largest value on
   plants that never slip (koala-lab, the campaign's masses), traction control off.
4. The campaign of issue 17 per law, traction control off and on.
Prints markdown; every number comes from the simulator.
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from ismc.control.traction_control import TractionControl
from ismc.experiments.parameters import draw_configs
from ismc.experiments.scenarios import paper_experiment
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--skip-mujoco", action="store_true")
    ap.add_argument("--only", choices=("speed", "told"), default=None,
                    help="just one table: the speed path, or the campaign told the grip")
    args = ap.parse_args()
    if args.only == "speed":
        speed_table()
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
