"""One closed-loop flight: MuJoCo steps the true vehicle while the controller runs in
``mjcb_control`` at its own fixed rate with zero-order hold.

Timing: the stepping loop arms the callback, then calls ``mj_step`` for one control period
(``steps_per_control`` physics steps) in C. The first callback of that call, the first stage of
its first step, sees the true state at the start of the period and runs the one controller
update; every later call in the period (other steps, and RK4's three extra stages per step)
finds the callback disarmed and leaves ``ctrl`` as it is. So there is exactly one update per
control period for every integrator.

The update itself is :class:`~quadadapt.sim.loop.ControlLoop` on floats, the same code a batch
runs on arrays (:mod:`quadadapt.sim.batch`).
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import mujoco
import numpy as np

from quadadapt.config import build
from quadadapt.control.xp import FLOAT
from quadadapt.plant.vehicle import Vehicle
from quadadapt.scenario import Scenario
from quadadapt.sim.loop import ControlLoop
from quadadapt.sim.monitor import divergence_reason
from quadadapt.sim import plant_io
from quadadapt.sim.recorder import LOG_COLUMNS, Recorder  # noqa: F401  (LOG_COLUMNS: public)


@contextlib.contextmanager
def control_callback(callback: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> Iterator[None]:
    """Install a process-global ``mjcb_control`` for the duration of a ``with`` block, and put
    back whatever was there before, even on error."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)


@dataclass
class FlightResult:
    """What a flight produced: its log (numpy columns at the log rate), and the facts a summary
    needs. ``diverged_reason`` is None for a flight that completed."""

    scenario: Scenario
    vehicle: Vehicle
    log: dict[str, np.ndarray]
    sim_time_s: float
    wall_time_s: float
    physics_steps: int
    control_updates: int
    w1_initial: np.ndarray
    w2_initial_kg_m2: np.ndarray
    w1_final: np.ndarray
    w2_final_kg_m2: np.ndarray
    diverged_reason: str | None = None
    diverged_at_s: float | None = None
    stats: dict[str, float] = field(default_factory=dict)
    interrupted: str | None = None  # what stopped an incomplete flight (SIGINT, SIGTERM)
    events: list = field(default_factory=list)  # applied events, with the truth after each (issue 11)


class Interrupted(Exception):
    """Raised (by a signal handler) to stop a flight early; the flight keeps what it has."""

    def __init__(self, signal_name: str, exit_code: int) -> None:
        super().__init__(signal_name)
        self.signal_name, self.exit_code = signal_name, exit_code


class Flight:
    """Build everything a scenario describes; :meth:`run` flies it once."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator | None = None) -> None:
        self.scenario = scenario
        self.rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        self.vehicle = build.build_vehicle(scenario)
        self.model = self.vehicle.model
        self.data = self.vehicle.new_data(keyframe=None)
        self.trajectory = scenario.trajectory_fn()
        self.dt_s = scenario.control_dt_s
        self.steps_per_control = scenario.steps_per_control
        self.n_updates = int(round(scenario.simulation.duration_s / self.dt_s))
        truth = self.vehicle.truth
        self.law = build.control_law([scenario], FLOAT)
        self.estimator = build.control_estimator([scenario], [truth], FLOAT)
        self._w1_0, self._w2_0 = np.array(self.estimator.w1), np.array(self.estimator.inertia_kg_m2)
        # Realism (sensors, actuation delay, wind, events): only when the scenario asks for it.
        self.io = plant_io.PlantIO([scenario], plant_io.SinglePlant(self.vehicle, self.data), [truth], scalar=True) \
            if plant_io.wants_plant_io([scenario]) else None
        recorder = Recorder(1, scenario.controls_per_log, self.law.mixer, truth.w1, truth.diag_kg_m2, self.estimator,
                            extra_columns=None if self.io is None else self.io.log_columns())
        self.recorder = recorder
        self.loop = ControlLoop(self.law, self.estimator, [], recorder)
        if self.io is not None:
            self.loop.io, recorder.extra_source = self.io, self.io.log_values
        self._ref_t, self._ref = math.nan, None
        self._update_index = 0
        self._armed = False
        self._progress_every = max(1, int(round(1.0 / self.dt_s)))
        v = self.vehicle
        self._q0, self._v0 = v.qpos_adr, v.qvel_adr
        self._rotor_ids, self._rotor_act = v.rotor_ids, v.rotor_act_adr
        self._bad_qacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]  # a view: cheap to read
        self._set_initial_state()

    # ------------------------------------------------------------------ set-up
    def _set_initial_state(self) -> None:
        pos, vel, quat, nu, u0 = build.initial_state(self.scenario, self.rng)
        d, q0, v0 = self.data, self._q0, self._v0
        d.qpos[q0:q0 + 3], d.qpos[q0 + 3:q0 + 7] = pos, quat
        d.qvel[v0:v0 + 3], d.qvel[v0 + 3:v0 + 6] = vel, nu
        per_rotor = build.initial_rotor_thrust(u0, self.vehicle.max_thrust_n)
        d.ctrl[self.vehicle.rotor_ids] = per_rotor
        if self.vehicle.rotor_act_adr is not None:
            d.act[self.vehicle.rotor_act_adr] = per_rotor  # the motors spin at the thrust the start asks for
        mujoco.mj_forward(self.model, d)
        self.law.reset(quat[None], nu[None], self.trajectory(0.0).yaw_rad)
        if self.io is not None:
            self.io.reset(pos.tolist(), vel.tolist(), quat.tolist(), nu.tolist(), (float(per_rotor),) * 4)

    # ------------------------------------------------------------------ the callback
    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if not self._armed or data is not self.data:
            return
        self._armed = False
        self._control_update(data)

    def _reference(self, t: float):
        # The divergence test at a period's end and the next update share one time: one sample.
        if t != self._ref_t:
            self._ref_t, self._ref = t, self.trajectory(t)
        return self._ref

    def _write_thrust(self, thrust_n: tuple) -> list[float]:
        # The mixer's policy keeps commands inside [0, f_max] (and MuJoCo clamps to ctrlrange).
        d = self.data
        d.ctrl[self._rotor_ids] = thrust_n
        return (d.act[self._rotor_act] if self._rotor_act is not None else d.ctrl[self._rotor_ids]).tolist()

    def _control_update(self, d: mujoco.MjData) -> None:
        t = d.time
        ref = self._reference(t)
        q0, v0 = self._q0, self._v0
        qpos, qvel = d.qpos[q0:q0 + 7].tolist(), d.qvel[v0:v0 + 6].tolist()
        self.loop.update(self._update_index, t, qpos[0:3], qvel[0:3], qpos[3:7], qvel[3:6], ref.pos_m.tolist(),
                         ref.vel_m_s.tolist(), ref.acc_m_s2.tolist(), ref.yaw_rad, self._write_thrust)
        self._update_index += 1

    # ------------------------------------------------------------------ the loop
    def _divergence(self) -> str | None:
        d, q0, v0 = self.data, self._q0, self._v0
        qpos, qvel = d.qpos[q0:q0 + 7].tolist(), d.qvel[v0:v0 + 6].tolist()
        pos_d = self._reference(d.time).pos_m.tolist()
        ex, ey, ez = pos_d[0] - qpos[0], pos_d[1] - qpos[1], pos_d[2] - qpos[2]
        p, q, r = qvel[3:6]
        return divergence_reason(
            self.scenario.simulation,
            math.sqrt(ex * ex + ey * ey + ez * ez),
            math.sqrt(p * p + q * q + r * r),
            qpos[3:7],
            math.isfinite(sum(qpos) + sum(qvel)),
            self._bad_qacc.number > 0,
        )

    def run(self, progress: Callable[[float], None] | None = None) -> FlightResult:
        """Fly the scenario to its duration or until it diverges."""
        model, data = self.model, self.data
        reason, at, interrupted = None, None, None
        start = time.perf_counter()
        io = self.io
        try:
            with control_callback(self):
                for k in range(self.n_updates):
                    if io is not None:
                        io.before_period(data.time)
                    self._armed = True
                    mujoco.mj_step(model, data, nstep=self.steps_per_control)
                    if self._armed:
                        raise RuntimeError("the control callback did not run during mj_step")
                    reason = self._divergence()
                    if reason is not None:
                        at = data.time
                        break
                    if progress is not None and k % self._progress_every == 0:
                        progress(data.time)
        except KeyboardInterrupt:
            interrupted = "SIGINT"
        except Interrupted as exc:
            interrupted = exc.signal_name
        wall = time.perf_counter() - start
        q0 = self._q0
        final_error = float(np.linalg.norm(self.trajectory(data.time).pos_m - data.qpos[q0:q0 + 3]))
        if io is not None and io.applied[0]:  # the truth at the end, read back from the edited model
            self.vehicle.truth = io.plant.truth(0)
        return FlightResult(
            scenario=self.scenario,
            vehicle=self.vehicle,
            log=self.recorder.flight_log(0),
            sim_time_s=float(data.time),
            wall_time_s=wall,
            physics_steps=self._update_index * self.steps_per_control,
            control_updates=self._update_index,
            w1_initial=self._w1_0,
            w2_initial_kg_m2=self._w2_0,
            w1_final=np.array(self.estimator.w1),
            w2_final_kg_m2=np.array(self.estimator.inertia_kg_m2),
            diverged_reason=reason,
            diverged_at_s=at,
            stats=self.recorder.stats(0, final_error),
            interrupted=interrupted,
            events=[] if io is None else io.applied[0],
        )


def fly(scenario: Scenario, rng: np.random.Generator | None = None) -> FlightResult:
    """Build and fly a scenario once."""
    return Flight(scenario, rng).run()
