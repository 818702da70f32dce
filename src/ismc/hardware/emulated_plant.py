"""The physics behind the Koala emulator: the koala-speed plant with its on-board speed loop.

One small class, `EmulatedPlant`, advanced by arbitrary wall-clock intervals. It is built from
the simulator's compiled plant (`ismc.simulation.openloop.OpenLoop`: the generated kernel's
`plant_rhs` and `rk4`), the encoders' `pulses` and the on-board loop's `firmware_pid` (or
`pi_torque`), and mirrors the on-board loop of `ismc.simulation.kernel.loop.run_one`: every
loop_period (10 ms) the wheel rim speed is measured from the encoder increment over the tick;
speed interface "pid" (koala-speed, the default): the firmware PID on (set-point - increment)
in pulses per tick sets the PWM duty, which drives the motors in voltage inside the compiled
plant; "pi": a PI in SI units sets the torque command, clipped at the actuator's torque limit
with the integrator held (anti-windup). In between, the plant (torque
lag, motor envelope, friction, rigid body) is integrated by RK4 with substeps of at most the
plant's step bound (`ismc.simulation.timing.plant_max_step`), cut short at the end of an
`advance` interval. "lag" (an idealized loop, `SpeedInterface`): the set-point taken at each
tick is the rim speeds the plant's first-order lag follows (a loop of known ramp lag, lag_time,
plus the tick's sampling: for identification tests, `ismc.control.identify`).

Every import of the simulation kernel is in this file, so the kernel can be replaced beneath it.
Its public interface is exactly `reset`, `set_speed_command`, `set_speed_gains`,
`speed_gains`, `set_pwm`, `pwm`, `tick_hook`, `advance`, `counters`, `set_counters`, `speeds` and
`pose`; the emulator uses nothing else. The speed gains (``A,Kp,Ki,Kd``) replace the firmware
PID's fw_kp, fw_ki, fw_kd from the next loop tick and are kept until `reset` (a power-on);
`set_pwm` (``P,l,r``) drives the motors open loop, bypassing the PID, until the next speed
command; `tick_hook`, if set, is called at the start of every loop tick (the firmware's
position controller, ``C``, sets the speed set-point from it). Not thread-safe: the
emulator holds a lock around every call.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ismc.errors import ParameterError, check_nonnegative
from ismc.models.layers import firmware_pid, pi_torque, pulses, voltage_torque
from ismc.models.plant import Plant
from ismc.simulation import layout as L
from ismc.simulation.openloop import OpenLoop
from ismc.simulation.timing import plant_max_step

from ismc.hardware.protocol import wrap_counter

TWO_PI = 2.0 * math.pi
_EPS = 1e-12  # [s] time below this is rounding of the wall-clock slices


def _default_plant() -> Plant:
    """The koala-speed scenario's plant (firmware speed PID, 4.5 mm/s units, -127..127)."""
    from ismc.experiments.scenarios import koala_speed
    return koala_speed()


class EmulatedPlant:
    """A Koala taking wheel-speed set-points, integrated in real time by the caller.

    Parameters
    ----------
    plant_config : Plant, optional
        The plant; default koala-speed. Its speed interface must be enabled with loop "pid"
        or "pi" (a sampled on-board loop), or "lag" (sampled every loop_period), and its encoders on (encoder_ppr > 0). Sensor noise and delays are not used: the
        emulator reports raw counters, and the link's own delays are the emulator's.
    """

    def __init__(self, plant_config: Plant | None = None):
        plant = _default_plant() if plant_config is None else plant_config
        if not isinstance(plant, Plant):
            raise ParameterError(f"plant_config must be a Plant, got {type(plant).__name__}")
        si = plant.speed_interface
        if not si.enabled:
            raise ParameterError("plant_config.speed_interface must be enabled with loop 'pid', 'pi' or 'lag' "
                                 f"(the Koala's on-board speed loop), got enabled={si.enabled}, loop={si.loop!r}")
        if plant.sensors.encoder_ppr <= 0:
            raise ParameterError("plant_config.sensors.encoder_ppr must be > 0 (the counters are "
                                 f"the encoders), got {plant.sensors.encoder_ppr}")
        self._plant = plant
        self._ol = OpenLoop(plant, plant.robot, np.random.default_rng(0))
        self._tick = si.loop_period
        max_step = plant_max_step(plant, 0.01)
        self._per_tick = max(1, math.ceil(self._tick / max_step - 1e-9))
        self._h = self._tick / self._per_tick
        self._ppr = float(plant.sensors.encoder_ppr)
        self.reset()
        self.advance(self._tick)  # load the compiled functions now, not at the first command
        self.reset()

    # ---------------------------------------------------------------- state
    def reset(self, pose=(0.0, 0.0, 0.0)) -> None:
        """At rest at pose (x [m], y [m], theta [rad]), counters 0, set-point 0, loop reset."""
        if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
            raise ParameterError(f"pose must be 3 finite numbers (x, y, theta), got {pose!r}")
        self._x = np.zeros(L.N_STATE)
        self._x[:3] = [float(v) for v in pose]
        self._t = 0.0                   # time of the committed state [s]
        self._pending = 0.0             # wall-clock time not yet committed (< one substep) [s]
        self._substep = 0               # substeps committed since the last loop tick
        self._preview = None
        self._cmd = (0, 0)              # held set-point (left, right) [units]
        self._u = (0.0, 0.0)            # torque command (right, left) [N m] from the PI
        self._int = [0.0, 0.0]          # loop integrators (right, left) [m, or pulses/tick for "pid"]
        self._prev = [0.0, 0.0]         # the firmware PID's previous errors [pulses/tick]
        self._last = None               # raw counts at the last tick (right, left)
        self._speed = (0, 0)            # last measured increments (left, right) [pulses / tick]
        self._offset = [0, 0]           # counter offsets (left, right) set by set_counters
        self._tick_pending = True
        si = self._plant.speed_interface
        self._gains = (float(si.fw_kp), float(si.fw_ki), float(si.fw_kd))
        self._pwm = None                # open-loop duty (left, right) [PWM counts], or None
        self.tick_hook = None

    def set_speed_command(self, left_units: int, right_units: int) -> None:
        """Hold the set-point (left, right) [units]; the loop takes it at its next tick. Ends
        an open-loop (`set_pwm`) drive."""
        self._cmd = (int(left_units), int(right_units))
        self._pwm = None

    def set_speed_gains(self, kp, ki, kd) -> None:
        """The firmware speed PID's gains [PWM counts * 2**pid_shift per pulse/tick], each >= 0
        (``A,Kp,Ki,Kd``); only a "pid" loop has them."""
        if self._plant.speed_interface.loop != "pid":
            raise ParameterError("set_speed_gains needs the firmware PID (speed_interface.loop 'pid')")
        self._gains = tuple(check_nonnegative(n, float(v)) for n, v in (("kp", kp), ("ki", ki), ("kd", kd)))

    def speed_gains(self) -> tuple[float, float, float]:
        """The speed PID's (kp, ki, kd) in use."""
        return self._gains

    def set_pwm(self, left: int, right: int) -> None:
        """Drive open loop at duty (left, right) [PWM counts], clipped to +-pwm_max, from the next
        loop tick; the PID's integrators are cleared, as the loop restarts from rest of its
        own state when a speed command follows. Needs a "pid" loop (a duty to set)."""
        si = self._plant.speed_interface
        if si.loop != "pid":
            raise ParameterError("set_pwm needs the firmware PID (speed_interface.loop 'pid')")
        m = si.pwm_max
        self._pwm = (max(-m, min(m, int(left))), max(-m, min(m, int(right))))
        self._int = [0.0, 0.0]
        self._prev = [0.0, 0.0]

    def pwm(self):
        """The open-loop duty (left, right) [PWM counts], or None in speed control."""
        return self._pwm

    def _raw(self) -> tuple[float, float]:
        x = self._state()
        return (pulses(x[L.X_PHI_R], self._ppr), pulses(x[L.X_PHI_L], self._ppr))

    def counters(self) -> tuple[int, int]:
        """(left, right) position counters [pulses], signed 32-bit, wrapping around."""
        r, l = self._raw()
        return (wrap_counter(int(l) + self._offset[0]), wrap_counter(int(r) + self._offset[1]))

    def set_counters(self, left: int, right: int) -> None:
        """Make the counters read (left, right) now [pulses]."""
        r, l = self._raw()
        self._offset = [int(left) - int(l), int(right) - int(r)]

    def speeds(self) -> tuple[int, int]:
        """(left, right) speeds the on-board loop measured at its last tick [units = pulses/10 ms]."""
        return self._speed

    def pose(self) -> tuple[float, float, float]:
        """True (x [m], y [m], theta [rad]) of the axle midpoint."""
        x = self._state()
        return (float(x[0]), float(x[1]), float(x[2]))

    # ---------------------------------------------------------------- dynamics
    def _loop_tick(self) -> None:
        """One tick of the on-board PI, as in the kernel's speed-interface loop."""
        x = self._x
        pl = self._plant
        unit = pl.speed_interface.unit
        rr, rl = pl.robot.wheel_radius_right, pl.robot.wheel_radius_left
        cr, cl = pulses(x[L.X_PHI_R], self._ppr), pulses(x[L.X_PHI_L], self._ppr)  # committed state
        if self._last is None:  # first tick: the robot's speed is known (at rest or as reset)
            half = 0.5 * pl.robot.axle_length
            sp = (x[L.X_V] + half * x[L.X_W], x[L.X_V] - half * x[L.X_W])
            inc = (0.0, 0.0)
        else:
            inc = (cr - self._last[0], cl - self._last[1])
            sp = (inc[0] * TWO_PI * rr / self._ppr / self._tick,
                  inc[1] * TWO_PI * rl / self._ppr / self._tick)
        self._last = (cr, cl)
        self._speed = (int(inc[1]), int(inc[0]))
        if self.tick_hook is not None:
            # the hook reads the state at this tick (committed), not the bridge to the end of
            # the interval being advanced
            pending, self._pending, self._preview = self._pending, 0.0, None
            try:
                self.tick_hook()
            finally:
                self._pending, self._preview = pending, None
        target = (self._cmd[1] * unit, self._cmd[0] * unit)   # (right, left) [m/s]
        si = pl.speed_interface
        u = []
        for i, radius in enumerate((rr, rl)):
            if si.loop == "lag":  # the rim speeds follow the set-point taken at this tick
                u.append(target[i])
            elif si.loop == "pid" and self._pwm is not None:  # open loop: the duty as set
                u.append(float(self._pwm[1 - i]))
            elif si.loop == "pid":  # error in pulses per tick, duty out (as the kernel's loop)
                rate = TWO_PI * radius / self._ppr / self._tick
                err = (target[i] - sp[i]) / rate
                duty, self._int[i] = firmware_pid(err, self._int[i], self._prev[i], *self._gains,
                                                  2.0 ** si.pid_shift, si.pwm_max)
                self._prev[i] = err
                u.append(duty)
            else:
                tq, self._int[i] = pi_torque(target[i] - sp[i], self._int[i], si.kp, si.ki,
                                             pl.actuator.torque_limit, self._tick)
                u.append(tq)
        self._u = (u[0], u[1])
        if not pl.actuator.has_lag and si.loop != "lag":
            if si.loop == "pid":
                half = 0.5 * pl.robot.axle_length
                pd = ((x[L.X_V] + half * x[L.X_W]) / rr, (x[L.X_V] - half * x[L.X_W]) / rl)
                x[L.X_TAU_R], x[L.X_TAU_L] = (voltage_torque(u[i], pd[i], pl.actuator.stall_torque,
                                                            pl.actuator.no_load_speed, pl.actuator.torque_limit)
                                             for i in range(2))
            else:
                x[L.X_TAU_R], x[L.X_TAU_L] = u

    def advance(self, dt: float) -> None:
        """Integrate the plant dt [s] with the held set-point, the on-board loop ticking every
        loop_period on its own grid (a tick at the start of each period, taking the set-point
        held when time first moves past it). The state is committed only on whole RK4
        substeps; the remainder (< one substep) is carried to the next call and bridged by a
        provisional partial step when the state is read, so the motion does not depend on how
        the wall-clock time was sliced."""
        self._pending += check_nonnegative("dt", dt)
        self._preview = None
        while self._pending > _EPS:
            if self._tick_pending:
                self._loop_tick()
                self._tick_pending = False
            if self._pending < self._h - _EPS:
                break
            self._x = self._ol.step(self._t, self._x, self._h, self._u[0], self._u[1])
            self._t += self._h
            self._pending = max(0.0, self._pending - self._h)
            self._substep += 1
            if self._substep == self._per_tick:
                self._substep = 0
                self._tick_pending = True

    def _state(self) -> np.ndarray:
        """The state now: the committed one, bridged over the carried remainder."""
        if self._pending <= _EPS:
            return self._x
        if self._preview is None:
            self._preview = self._ol.step(self._t, self._x, self._pending, self._u[0], self._u[1])
        return self._preview
