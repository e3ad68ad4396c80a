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

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np

from quadadapt.config import build
from quadadapt.control.xp import FLOAT
from quadadapt.errors import Interrupted  # noqa: F401  (public here: raised by signal handlers)
from quadadapt.estimators.base import as_rows
from quadadapt.plant.engine import profiler_off
from quadadapt.plant.vehicle import Vehicle
from quadadapt.config import Scenario
from quadadapt.sim import compiled
from quadadapt.sim.compiled import single as compiled_single
from quadadapt.estimators.guard import (EstimatorFault, Guarded, finite_components, fmt, raise_lost_signal, signal_behind,
                                        signal_count, unguarded, watch_sigint)
from quadadapt.sim.loop import ControlLoop, Fault, control_callback, guard_estimators  # noqa: F401  (control_callback: public here)
from quadadapt.sim.monitor import divergence_reason
from quadadapt.sim import plant_io
from quadadapt.sim.recorder import LOG_COLUMNS, Recorder, shadow_column  # noqa: F401  (LOG_COLUMNS: public)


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
    # Every estimator's final answers, by name: role ("control"/"shadow"), log column,
    # inertia_kg_m2 (3,), and where the method has them ci95_kg_m2, products_kg_m2, torque_bias_nm.
    estimators: dict[str, dict] = field(default_factory=dict)
    events: list = field(default_factory=list)  # applied events, with the truth after each


def _final(answer, j: int = 0) -> np.ndarray:
    """An estimator's final (3,) answer for flight j; NaN where it cannot give one."""
    try:
        rows = as_rows(answer())
    except EstimatorFault:
        return np.full(3, np.nan)
    return rows[j if rows.shape[0] > 1 else 0].copy()


def estimator_answers(control, shadows, j: int = 0, fault=None, gate=None) -> dict[str, dict]:
    """The final answers of every estimator of flight ``j`` (see FlightResult.estimators). A
    failed estimator's entry has ``failed``: method, at_s, reason (estimators/guard.py); its
    answers are NaN. ``fault``: the flight's :class:`~quadadapt.sim.loop.Fault`, if it ended on one.
    ``gate``: the control role's trust gate (its entry gains ``trust_gate``, TrustGate.summary)."""
    def row(values) -> np.ndarray:
        rows = as_rows(values)  # one row when every flight of a batch holds the same value
        return rows[j if rows.shape[0] > 1 else 0].copy()

    out = {}
    for est, role in [(control, "control"), *((s, "shadow") for s in shadows)]:
        entry = {"role": role, "log_column": "w2_hat_kg_m2" if role == "control" else shadow_column(est.name),
                 "inertia_kg_m2": _final(lambda: est.inertia_kg_m2, j)}
        for key in ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm"):
            try:
                value = getattr(est, key)()
            except EstimatorFault:
                value = None
            entry[key] = None if value is None else row(value)
        # The CoM (regression estimators' com option): rz is NaN by design (not observable from
        # thrust), so it is read past the guard's finiteness check.
        inner = unguarded(est)
        for key in ("com_m", "com_ci95_m"):
            fn = getattr(inner, key, None)
            value = fn() if fn is not None else None
            entry[key] = None if value is None else row(value)
        # Change-detection alarms (rls/iv cusum_threshold): s since the estimator's reset.
        alarms = getattr(inner, "alarm_times_s", None)
        if alarms is not None and getattr(inner, "cusum_threshold", None) is not None:
            per = alarms()
            entry["alarms_s"] = list(per[j if len(per) > 1 else 0])
        failure = est.failure(j) if isinstance(est, Guarded) else None
        if role == "control" and fault is not None and fault.estimator == est.name:
            failure = {"method": fault.method, "at_s": fault.t_s, "reason": fault.reason}
        if failure is not None:
            entry["failed"] = dict(failure)
            entry["inertia_kg_m2"] = np.full(3, np.nan)
            for key in ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm", "com_m", "com_ci95_m"):
                if entry[key] is not None:
                    entry[key] = np.full(3, np.nan)
        if role == "control" and gate is not None:
            entry["trust_gate"] = gate.summary(j)
        out[est.name] = entry
    return out


class Flight:
    """Build everything a scenario describes; :meth:`run` flies it once."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator | None = None, path: str | None = None) -> None:
        """``path``: ``auto`` (default: ``$QUADADAPT_PATH``, else auto), ``python`` or
        ``compiled`` (:mod:`quadadapt.sim.compiled`)."""
        # A stopping signal after this that a handler raised where Python dropped it (in numba's
        # cache loading, say) stops the flight at its next loop turn (guard.raise_lost_signal).
        self._signals_since = signal_count()
        self.scenario = scenario
        self.path_requested = path
        self.rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        self.vehicle = build.build_vehicle(scenario)
        self.model = self.vehicle.model
        self.data = self.vehicle.new_data(keyframe=None)
        self.trajectory = scenario.trajectory_fn()
        self.dt_s = scenario.control_dt_s
        self.steps_per_control = scenario.steps_per_control
        self.n_updates = scenario.control_updates
        truth = self.vehicle.truth
        self.law = build.control_law([scenario], FLOAT)
        with watch_sigint():  # a user's estimator is imported, built and reset here
            control, shadows = build.estimators([scenario], [truth], FLOAT)
        self.estimator, self.shadows, control_label = guard_estimators(scenario, control, shadows, None)
        with watch_sigint():  # a failure here shows again at the first update, which ends the flight
            self._w1_0, self._w2_0 = _final(lambda: self.estimator.w1), _final(lambda: self.estimator.inertia_kg_m2)
        # Realism (sensors, actuation delay, wind, events): only when the scenario asks for it.
        self.io = plant_io.PlantIO([scenario], plant_io.SinglePlant(self.vehicle, self.data), [truth], scalar=True) \
            if plant_io.wants_plant_io([scenario]) else None
        recorder = Recorder(1, scenario.controls_per_log, self.law.mixer, truth.w1, truth.diag_kg_m2, self.estimator,
                            self.shadows, extra_columns=None if self.io is None else self.io.log_columns())
        self.recorder = recorder
        self.loop = ControlLoop(self.law, self.estimator, self.shadows, recorder)
        self.loop.control_label = control_label
        self.loop.gate = build.trust_gate([scenario], self.estimator)
        self.fault: Fault | None = None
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
        self._bad_ctrl = self.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL]
        # Hot-path views (reads and writes of single elements without numpy dispatch).
        d = self.data
        self._qpos_mv, self._qvel_mv, self._ctrl_mv = memoryview(d.qpos), memoryview(d.qvel), memoryview(d.ctrl)
        self._act_mv = memoryview(d.act) if self._rotor_act is not None else None
        self._rotor_id_list = [int(i) for i in self._rotor_ids]
        self._rotor_act_list = [int(i) for i in self._rotor_act] if self._rotor_act is not None else None
        self._ref_rows: list[list[float]] = []
        self._ref_next = 0
        sim = scenario.simulation
        # Squared limits with a relative margin; anything near a limit gets the exact test.
        self._limits = ((sim.max_position_error_m * (1 - 1e-9)) ** 2, (sim.max_body_rate_rad_s * (1 - 1e-9)) ** 2,
                        math.cos(math.radians(sim.max_tilt_deg)) + 1e-9)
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
        # Cleared until the loop installs it for the next period: the period's other invocations
        # (every physics step, four per step with RK4) then cost no Python dispatch.
        mujoco.set_mjcb_control(None)
        self._control_update(data)

    def _reference(self, t: float):
        # The divergence test at a period's end and the next update share one time: one sample.
        if t != self._ref_t:
            self._ref_t, self._ref = t, self.trajectory(t)
        return self._ref

    def _reference_row(self, t: float) -> list[float]:
        """The reference at t as one row ``[t, pos (3), vel (3), acc (3), yaw]`` of floats.
        Sampled a block of control periods ahead (Trajectory.sample_rows, the same bits as a
        sample at t), at the clock MuJoCo will show: time += timestep per physics step."""
        rows, j = self._ref_rows, self._ref_next
        while j < len(rows) and rows[j][0] < t:
            j += 1
        if j < len(rows) and rows[j][0] == t:
            self._ref_next = j
            return rows[j]
        if not hasattr(self.trajectory, "sample_rows"):  # a custom trajectory: one sample at t
            r = self.trajectory(t)
            return [t, *r.pos_m.tolist(), *r.vel_m_s.tolist(), *r.acc_m_s2.tolist(), float(r.yaw_rad)]
        h, steps = self.model.opt.timestep, self.steps_per_control
        times, tk = [], t
        for _ in range(self._progress_every + 1):
            times.append(tk)
            for _ in range(steps):
                tk = tk + h
        self._ref_rows, self._ref_next = self.trajectory.sample_rows(np.array(times)).tolist(), 0
        return self._ref_rows[0]

    def _write_thrust(self, thrust_n: tuple) -> list[float]:
        # The mixer's policy keeps commands inside [0, f_max] (and MuJoCo clamps to ctrlrange).
        # Element writes through memoryviews: a fancy-indexed numpy write costs microseconds.
        ctrl, ids = self._ctrl_mv, self._rotor_id_list
        ctrl[ids[0]], ctrl[ids[1]], ctrl[ids[2]], ctrl[ids[3]] = thrust_n
        if self._act_mv is not None:
            act, adr = self._act_mv, self._rotor_act_list
            return [act[adr[0]], act[adr[1]], act[adr[2]], act[adr[3]]]
        return [ctrl[ids[0]], ctrl[ids[1]], ctrl[ids[2]], ctrl[ids[3]]]

    def _control_update(self, d: mujoco.MjData) -> None:
        t = d.time
        row = self._reference_row(t)
        q0, v0 = self._q0, self._v0
        qpos, qvel = self._qpos_mv[q0:q0 + 7].tolist(), self._qvel_mv[v0:v0 + 6].tolist()
        self.loop.update(self._update_index, t, qpos[0:3], qvel[0:3], qpos[3:7], qvel[3:6], row[1:4], row[4:7],
                         row[7:10], row[10], self._write_thrust)
        self._update_index += 1

    def _may_have_diverged(self) -> bool:
        """A conservative, cheap form of :meth:`_divergence` (False: it would return None)."""
        q0, v0 = self._q0, self._v0
        qpos, qvel = self._qpos_mv[q0:q0 + 7].tolist(), self._qvel_mv[v0:v0 + 6].tolist()
        row = self._reference_row(self.data.time)
        ex, ey, ez = row[1] - qpos[0], row[2] - qpos[1], row[3] - qpos[2]
        p, q, r = qvel[3], qvel[4], qvel[5]
        x, y = qpos[4], qpos[5]
        lim = self._limits
        return not (ex * ex + ey * ey + ez * ez <= lim[0] and p * p + q * q + r * r <= lim[1]
                    and 1.0 - 2.0 * (x * x + y * y) >= lim[2] and self._bad_qacc.number == 0 and self._bad_ctrl.number == 0
                    and math.isfinite(sum(qpos) + sum(qvel)))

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
            self._bad_ctrl.number > 0,
        )

    # ------------------------------------------------------------------ compiled path hook
    def choose_path(self) -> str:
        """'compiled' or 'python' for this flight as it is now (see :mod:`quadadapt.sim.compiled`)."""
        why = compiled_single.unsupported(self)
        if why is None and (type(self).__call__ is not Flight.__call__
                            or type(self)._control_update is not Flight._control_update):
            why = "a modified control callback"
        return compiled.choose(self.path_requested, why)

    def run(self, progress: Callable[[float], None] | None = None) -> FlightResult:
        """Fly the scenario to its duration, until it diverges, or until interrupted (SIGINT, or
        :class:`Interrupted` raised by a signal handler): the flight keeps what it has. MuJoCo's
        process-wide profiler is off while it steps, and as it was afterwards
        (:func:`quadadapt.plant.engine.profiler_off`)."""
        self.path = self.choose_path()
        start = time.perf_counter()
        reason, at, interrupted = None, None, None
        # A KeyboardInterrupt an estimator raises itself is its failure; an estimator's overflow
        # is reported by its guard (failed or diverged, with the time), not as a numpy warning.
        with watch_sigint(), np.errstate(all="ignore"), profiler_off():
            try:
                if self.path == "compiled":  # same numbers as the loop below (tested to 1e-12)
                    reason, at = compiled_single.fly_single(self, progress)
                else:
                    reason, at = self._fly_python(progress)
            except Fault as fault:  # raised in the control callback, before the period's step
                self.fault, reason, at = fault, fault.reason, fault.t_s
            except KeyboardInterrupt:
                interrupted = "SIGINT"
            except Interrupted as exc:
                interrupted = exc.signal_name
            except (TypeError, SystemError) as exc:
                behind = signal_behind(exc, self._signals_since)
                if behind is None:
                    raise
                interrupted = getattr(behind, "signal_name", None) or "SIGINT"
            if reason is None and interrupted is None:
                reason, at = self._final_check()
            return self._result(reason, at, time.perf_counter() - start, interrupted)

    def _final_check(self) -> tuple[str | None, float | None]:
        """The control role's estimates after its last update (a NaN there is never a result)."""
        t = float(self.data.time)
        est = self.estimator
        try:
            both = (*est.w1, *est.inertia_kg_m2)
            for key in ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm"):  # what the summary will read
                getattr(est, key)()
        except EstimatorFault as exc:
            self.fault = Fault(f"control-role estimator {exc} at the end of the flight, t = {t:.4f} s", t,
                               self.estimator.name, exc.method)
            return self.fault.reason, t
        if finite_components(both):
            return None, None
        self.fault = Fault(f"non-finite estimate: control-role {self.loop.control_label} gave w1 = {fmt(both[:3])}, "
                           f"inertia_kg_m2 = {fmt(both[3:])} at the end of the flight, t = {t:.4f} s", t,
                           self.estimator.name, "w1/inertia_kg_m2")
        return self.fault.reason, t

    def _fly_python(self, progress: Callable[[float], None] | None) -> tuple[str | None, float | None]:
        model, data, io = self.model, self.data, self.io
        step, install, steps = mujoco.mj_step, mujoco.set_mjcb_control, self.steps_per_control
        since = self._signals_since
        with control_callback(self):
            for k in range(self.n_updates):
                if k % 64 == 0:
                    raise_lost_signal(since)  # a Ctrl-C a handler raised where Python dropped it
                if io is not None:  # events, wind: applied at the start of the period
                    io.before_period(data.time)
                self._armed = True
                install(self)  # the callback clears itself after the period's update
                step(model, data, nstep=steps)
                if self._armed:
                    raise RuntimeError("the control callback did not run during mj_step")
                if self._may_have_diverged():
                    reason = self._divergence()
                    if reason is not None:
                        return reason, data.time
                if progress is not None and k % self._progress_every == 0:
                    progress(data.time)
        return None, None

    def _result(self, reason: str | None, at: float | None, wall: float, interrupted: str | None = None) -> FlightResult:
        data, q0, io = self.data, self._q0, self.io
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
            w1_final=_final(lambda: self.estimator.w1),
            w2_final_kg_m2=_final(lambda: self.estimator.inertia_kg_m2),
            diverged_reason=reason,
            diverged_at_s=at,
            stats=self.recorder.stats(0, final_error),
            interrupted=interrupted,
            estimators=estimator_answers(self.estimator, self.shadows, 0, self.fault, self.loop.gate),
            events=[] if io is None else io.applied[0],
        )


def fly(scenario: Scenario, rng: np.random.Generator | None = None) -> FlightResult:
    """Build and fly a scenario once."""
    return Flight(scenario, rng).run()
