"""Print the validation tables of docs/mujoco.md: the MuJoCo Koala against the analytic plant with
the same physical content (koala-lab-traction: koala-lab plus the wheel trains' inertia, the
outer wheels' turning resistance and LuGre treads), open loop (torque steps and sinusoids, same commands held over Ts = 0.05 s), and the
closed-loop ISMC with the driver and the traction-aware torque limit. `python docs/make_mujoco_validation.py`"""
import time

import numpy as np

from ismc.experiments.scenarios import koala_lab, koala_lab_traction, paper_experiment
from ismc.plants import mujoco_koala as mk
from ismc.simulation import layout as L

TS = 0.05


def runs():
    t = np.arange(int(6.0 / TS)) * TS
    step = lambda a, b: np.stack([np.full_like(t, a), np.full_like(t, b)], 1)  # noqa: E731
    sine = lambda base, amp, per, turn: np.stack([base + amp * np.sin(2 * np.pi * t / per) + turn * np.sin(2 * np.pi * t / 4),  # noqa: E731
                                                 base + amp * np.sin(2 * np.pi * t / per) - turn * np.sin(2 * np.pi * t / 4)], 1)
    return {"step 0.1/0.1 N m": step(0.1, 0.1), "step 0.2/0.2 N m": step(0.2, 0.2),
            "step 0.15/0.05 N m (turn)": step(0.15, 0.05), "step 0.2/-0.2 N m (spin)": step(0.2, -0.2),
            "sine 0.09+0.02 sin, turn 0.015": sine(0.09, 0.02, 6.0, 0.015),
            "sine 0.05 sin(2 pi t/2)": sine(0.0, 0.05, 2.0, 0.0)}


def main():
    f = mk.model_facts()
    print(f"model: mass {f.mass:.3f} kg, Izz {f.yaw_inertia:.4f} kg m^2, rolling radius {1000 * f.wheel_radius:.4f} mm, axle {f.axle_length} m, "
          f"driven share {f.driven_share:.4f}, traction limit {f.traction_limit:.4f} N m")
    print("\n| open-loop run (6 s) | max dv [m/s] (of peak v) | max dw [rad/s] (of peak w) | end-pose gap [cm, deg] | peak driven-wheel slip [m/s] |")
    print("|---|---|---|---|---|")
    for name, cmd in runs().items():
        a = mk.open_loop_analytic(koala_lab_traction(), cmd, TS)
        m = mk.open_loop_mujoco(koala_lab(), cmd, TS)
        dv = np.max(np.abs(m[:, L.X_V] - a[:, L.X_V])); pv = np.max(np.abs(a[:, L.X_V]))
        dw = np.max(np.abs(m[:, L.X_W] - a[:, L.X_W])); pw = np.max(np.abs(a[:, L.X_W]))
        gap = 100 * np.hypot(*(m[-1, :2] - a[-1, :2])); dth = np.degrees(m[-1, 2] - a[-1, 2])
        rim = np.diff(m[:, 5:7], axis=0) * f.wheel_radius / TS
        mid = 0.5 * (m[1:] + m[:-1]); half = 0.5 * f.axle_length
        slip = np.max(np.abs(rim - np.stack([mid[:, 3] + half * mid[:, 4], mid[:, 3] - half * mid[:, 4]], 1)))
        print(f"| {name} | {dv:.4f} ({100 * dv / max(pv, 1e-9):.0f} %) | {dw:.4f} ({100 * dw / max(pw, 1e-9):.0f} %) | {gap:.1f}, {dth:.1f} | {slip:.4f} |")
    print("\n| ISMC, figure-eight, q(0) = 0, encoder odometry | torque limit [N m] | max error t >= 40 s [cm] | rms [cm] | odometry error at 80 s [cm] | wall time [s] |")
    print("|---|---|---|---|---|---|")
    base = paper_experiment("ismc", "koala-lab")
    for label, cfg in (("driver limit", base), ("traction-aware", base.replace(controller=mk.traction_aware(base.controller)))):
        t0 = time.perf_counter(); r = mk.simulate_mujoco(cfg); wall = time.perf_counter() - t0
        km = r.kernel_metrics
        odo = 100 * np.hypot(*(r.measurement[-1, :2] - r.state[-1, :2]))
        print(f"| {label} | {cfg.controller.torque_limit:.3f} | {100 * km['max_error_after_transient_m']:.2f} | "
              f"{100 * km['rms_error_after_transient_m']:.2f} | {odo:.2f} | {wall:.1f} |")


if __name__ == "__main__":
    main()
