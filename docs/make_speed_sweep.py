"""The speed-path tables behind docs/koala-lab.md ("The speed path"): `python docs/make_speed_sweep.py`.

On the koala-speed plant (koala-lab behind the Koala's firmware speed PID), the max output error
after the transient (t >= 40 s) and the motors' torque total variation of the PID and the ISMC:

1. the host's set-point rule: the paper's plain integration, the same from the measured velocity,
   and from the measured velocity led by the on-board loop's ramp lag (koala-speed's rule);
2. quantization: the same runs with a 45 times finer speed unit (0.1 mm/s, same speed range);
3. the on-board gains: Kp, Ki, Kd each, and all three together, over a factor of 4 each way
   (the host's lead is recomputed from the gains it set, as `speed_path` does);
4. the ISMC's boundary layer on the speed path;
5. the velocity-level laws (velocity-pi, velocity-ismc: set-points from the kinematic
   linearization y' = D(q) eta) on the same path: against the torque-level laws, with the finer
   unit, without the feedforward's lead, over the same gain sweep, and the velocity ISMC's
   switching gain M and sampled sliding gain g = M Ts / phi.
Prints Markdown tables; runs in one compiled batch per kernel.
"""
from __future__ import annotations

import dataclasses

from ismc.experiments.scenarios import koala_speed, paper_experiment, speed_path
from ismc.simulation.batch import simulate_batch

LAWS = ("pid", "ismc")
VLAWS = ("velocity-pi", "velocity-ismc")


def config(law, *, si=None, anchor=None, lead=None, law_changes=None):
    cfg = paper_experiment(law, "koala-speed")
    plant = cfg.plant
    ctrl = cfg.controller
    if si:
        plant = dataclasses.replace(plant, speed_interface=dataclasses.replace(plant.speed_interface, **si))
        ctrl = speed_path(ctrl, plant)  # the host recomputes its lead from the gains it set
    if law_changes:
        law = ctrl.law
        nested = {k: v for k, v in law_changes.items() if k in ("lead",) and hasattr(law, "pi")}
        if nested:  # the velocity ISMC's feedforward belongs to its nominal PI
            law = dataclasses.replace(law, pi=dataclasses.replace(law.pi, **nested))
        law = dataclasses.replace(law, **{k: v for k, v in law_changes.items() if k not in nested})
        ctrl = dataclasses.replace(ctrl, law=law)
    if anchor is not None:
        ctrl = dataclasses.replace(ctrl, speed_anchor=anchor)
    if lead is not None:
        ctrl = dataclasses.replace(ctrl, speed_lead=lead)
    return cfg.replace(plant=plant, controller=ctrl)


def evaluate(cases):
    """{label: (max error after 40 s [cm], torque TV [N m], status)} for {label: config}."""
    labels = list(cases)
    res = simulate_batch([cases[k] for k in labels])
    e = res.metric("max_error_after_transient_m")
    tv = res.metric("torque_total_variation")
    return {k: (100 * e[i], tv[i], res.status[i]) for i, k in enumerate(labels)}


def cell(r):
    e, tv, st = r
    return f"{e:.2f} cm / TV {tv:.0f}" + ("" if st == "ok" else f" ({st})")


def table(header, rows):
    print("\n| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for r in rows:
        print("| " + " | ".join(r) + " |")


def main():
    base_si = koala_speed().speed_interface
    cases = {}
    rules = {"plain integration v_cmd(k+1) = v_cmd(k) + Ts u": dict(anchor=0.0, lead=0.0),
             "from the measured velocity, no lead": dict(anchor=1.0, lead=0.0),
             "from the measured velocity + ramp-lag lead (koala-speed)": {}}
    for r, kw in rules.items():
        for law in LAWS + ("ismc-sign",):
            cases[("rule", r, law)] = config(law, **kw)
    fine = dict(unit=0.0001, max_units=base_si.max_units * 45)
    for law in LAWS + ("ismc-sign",) + VLAWS:
        cases[("fine", law)] = config(law, si=fine)
    for law in VLAWS:
        cases[("vel", law)] = config(law)
        cases[("nolead", law)] = config(law, law_changes=dict(lead=False))
    factors = (0.25, 0.5, 1.0, 2.0, 4.0)
    gains = {"Kp": ("fw_kp",), "Ki": ("fw_ki",), "Kd": ("fw_kd",), "all": ("fw_kp", "fw_ki", "fw_kd")}
    for g, fields in gains.items():
        for f in factors:
            si = {n: getattr(base_si, n) * f for n in fields}
            for law in LAWS + VLAWS:
                cases[("gain", g, f, law)] = config(law, si=si)
    phis = (0.15, 0.3, 0.6, 1.0)
    for p in phis:
        for m in (0.5, 1.0, 2.0):
            cases[("phi", p, m)] = config("ismc", law_changes=dict(boundary_layer=p, gain=m))
    steps = (0.05, 0.1, 0.2, 0.4)
    for m in (0.02, 0.05, 0.1):
        for g in steps:
            cases[("vphi", m, g)] = config("velocity-ismc", law_changes=dict(gain=m, boundary_layer=m * 0.05 / g))
    soft = {"Ki x0.25": {"fw_ki": base_si.fw_ki * 0.25},
            "all x0.25": {n: getattr(base_si, n) * 0.25 for n in ("fw_kp", "fw_ki", "fw_kd")}}
    for name, si in soft.items():  # a longer ramp lag is a longer delay in the sliding loop
        for g in (0.03, 0.05, 0.1):
            cases[("vsoft", name, g)] = config("velocity-ismc", si=si, law_changes=dict(boundary_layer=0.05 * 0.05 / g))
    out = evaluate(cases)

    print("Set-point rule (max error after 40 s / torque TV):")
    table(["rule", "PID", "ISMC", "ISMC sign"],
          [[r] + [cell(out[("rule", r, law)]) for law in LAWS + ("ismc-sign",)] for r in rules])
    print("\nQuantization: 4.5 mm/s units against 0.1 mm/s units:")
    table(["unit", "PID", "ISMC", "ISMC sign"],
          [["4.5 mm/s (koala-speed)"] + [cell(out[("rule", list(rules)[-1], law)]) for law in LAWS + ("ismc-sign",)],
           ["0.1 mm/s"] + [cell(out[("fine", law)]) for law in LAWS + ("ismc-sign",)]])
    print("\nOn-board gains scaled by a factor (PID | ISMC):")
    table(["gains"] + [f"x{f:g}" for f in factors],
          [[g] + [f"{out[('gain', g, f, 'pid')][0]:.2f} / {out[('gain', g, f, 'ismc')][0]:.2f}" for f in factors]
           for g in gains])
    print("\nTorque TV [N m] of the same runs (PID | ISMC):")
    table(["gains"] + [f"x{f:g}" for f in factors],
          [[g] + [f"{out[('gain', g, f, 'pid')][1]:.0f} / {out[('gain', g, f, 'ismc')][1]:.0f}" for f in factors]
           for g in gains])
    print("\nISMC boundary layer phi [m/s] and gain M [m/s^2] on koala-speed:")
    table(["phi"] + [f"M={m:g}" for m in (0.5, 1.0, 2.0)],
          [[f"{p:g}"] + [cell(out[("phi", p, m)]) for m in (0.5, 1.0, 2.0)] for p in phis])


    print("\nVelocity-level laws against the torque-level ones on koala-speed (max error after 40 s / torque TV):")
    table(["law", "4.5 mm/s (koala-speed)", "0.1 mm/s", "feedforward without the lead"],
          [[law, cell(out[("rule", list(rules)[-1], law)]), cell(out[("fine", law)]), "-"] for law in LAWS]
          + [[law, cell(out[("vel", law)]), cell(out[("fine", law)]), cell(out[("nolead", law)])] for law in VLAWS])
    print("\nOn-board gains scaled by a factor, velocity-level laws (velocity PI | velocity ISMC) [cm]:")
    table(["gains"] + [f"x{f:g}" for f in factors],
          [[g] + [f"{out[('gain', g, f, 'velocity-pi')][0]:.2f} / {out[('gain', g, f, 'velocity-ismc')][0]:.2f}"
                  for f in factors] for g in gains])
    print("\nTorque TV [N m] of the same runs (velocity PI | velocity ISMC):")
    table(["gains"] + [f"x{f:g}" for f in factors],
          [[g] + [f"{out[('gain', g, f, 'velocity-pi')][1]:.0f} / {out[('gain', g, f, 'velocity-ismc')][1]:.0f}"
                  for f in factors] for g in gains])
    print("\nVelocity ISMC: switching gain M [m/s] and sampled sliding gain g = M Ts / phi on koala-speed:")
    table(["M"] + [f"g={g:g}" for g in steps],
          [[f"{m:g}"] + [cell(out[("vphi", m, g)]) for g in steps] for m in (0.02, 0.05, 0.1)])

    print("\nVelocity ISMC (M = 0.05 m/s) on the soft firmware integrals, sampled sliding gain g:")
    table(["on-board gains"] + [f"g={g:g}" for g in (0.03, 0.05, 0.1)],
          [[name] + [cell(out[("vsoft", name, g)]) for g in (0.03, 0.05, 0.1)] for name in soft])


if __name__ == "__main__":
    main()
