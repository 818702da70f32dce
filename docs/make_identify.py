"""The table of docs/identify.md: `python docs/make_identify.py`.

For each plant (koala-speed, and on-board loops whose ramp lag is not the firmware's documented
one), the ramp lag identified by `ismc.control.identify` through the simulated speed path
(`SimulatedRobot`: the plant's loop, units, encoders and command latency), then the max output
error after the transient (t >= 40 s, the paper's 80-s eight) of the PID and the velocity PI
with the firmware-derived lead (0.112 s, `SpeedInterface.ramp_lag` of the documented gains)
and with the identified lead; and, for scale, the best lead of a 10-ms grid. Prints Markdown.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ismc.control.identify import SimulatedRobot, identify
from ismc.experiments.scenarios import koala_speed, paper_experiment
from ismc.simulation.batch import simulate_batch

LAWS = ("pid", "velocity-pi")
GRID = tuple(np.round(np.arange(0.0, 0.161, 0.01), 3))


def plants() -> dict:
    base = koala_speed()
    si = base.speed_interface

    def loop(**changes):
        return dataclasses.replace(base, speed_interface=dataclasses.replace(si, **changes))

    return {"koala-speed (firmware PID, documented gains)": base,
            "firmware PID, Ki x1.5 (fw_ki = 1200)": loop(fw_ki=1200.0),
            "firmware PID, divisor 2^11 (every gain x2)": loop(pid_shift=11),
            "torque PI loop (loop = pi, kp 1.5, ki 15)": loop(loop="pi"),
            "first-order lag loop, tau = 20 ms (loop = lag)": loop(loop="lag", lag_time=0.02)}


def main():
    firmware = paper_experiment("pid", "koala-speed").controller.speed_lead
    rows, cases = {}, {}
    for name, plant in plants().items():
        ident = identify(SimulatedRobot(plant), source=name)
        rows[name] = ident
        for law in LAWS:
            cfg = paper_experiment(law, "koala-speed")
            for lead in (firmware, ident.ramp_lag) + GRID:
                ctrl = dataclasses.replace(cfg.controller, speed_lead=float(lead))
                cases[(name, law, float(lead))] = cfg.replace(plant=plant, controller=ctrl)
    keys = list(cases)
    res = simulate_batch([cases[k] for k in keys])
    err = dict(zip(keys, 100 * res.metric("max_error_after_transient_m")))
    bad = [k for k, st in zip(keys, res.status) if st != "ok"]
    print(f"firmware-derived lead: {firmware:.4f} s\n")
    print("| plant | identified T [s] | residual [mm/s] | PID, lead 0.112 | PID, identified | PID, best of grid "
          "| velocity PI, lead 0.112 | velocity PI, identified | velocity PI, best of grid |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, ident in rows.items():
        cells = [name, f"{ident.ramp_lag:.4f}", f"{1000 * ident.residual:.2f}"]
        for law in LAWS:
            grid = {g: err[(name, law, float(g))] for g in GRID}
            best = min(grid, key=grid.get)
            cells += [f"{err[(name, law, firmware)]:.2f} cm", f"**{err[(name, law, ident.ramp_lag)]:.2f} cm**",
                      f"{grid[best]:.2f} cm at {best:.2f} s"]
        print("| " + " | ".join(cells) + " |")
    if bad:
        print(f"\nruns not ok: {bad}")


if __name__ == "__main__":
    main()
