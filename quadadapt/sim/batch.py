"""Many flights at once on ``mujoco.batch``: one model, per-simulation inertia and mass, and the
same vectorized controller between batch steps (a batch takes no Python callbacks).

Per control period: read every simulation's state, run one controller update for all of them
(the controller's leading axis), write the rotor commands, then step the still-flying
simulations for one control period. That is the order of the single-flight callback loop, and
the per-flight bookkeeping is the same :class:`~quadadapt.sim.Recorder`, so a flight in a batch
gives the numbers it gives alone (tested to 1e-9).

Flights in one batch must share everything that is one value for the whole batch: the nominal
vehicle, rotors, simulation and logging settings, the command filters and the law's switches.
They may differ in the true inertia (diagonal) and mass, the gains (kp, kd, k_eta, alpha, gamma1,
gamma2, projection bounds), the initial estimates, the trajectory, the initial state and the seed.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import mujoco
import mujoco.batch
import numpy as np

from quadadapt.config.batching import check_batchable
from quadadapt.config.log_layout import SUMMARY_COLUMNS
from quadadapt.config import build
from quadadapt.control.xp import ARRAY
from quadadapt.errors import ScenarioError
from quadadapt.plant.engine import profiler_off
from quadadapt.plant.vehicle import BODY, GroundTruth, Vehicle
from quadadapt.config import Scenario
from quadadapt.sim import compiled
from quadadapt.sim.compiled import many as compiled_many
from quadadapt.sim.compiled import single as compiled_single
from quadadapt.sim.flight import FlightResult, estimator_answers
from quadadapt.estimators.guard import (EstimatorFault, fmt, nonfinite_rows, raise_lost_signal, signal_behind, signal_count,
                                        watch_sigint)
from quadadapt.sim.loop import ControlLoop, Fault, guard_estimators
from quadadapt.sim.monitor import divergence_reason, suspects
from quadadapt.sim.recorder import BLOCK_SAMPLES, Recorder
from quadadapt.sim import plant_io
from quadadapt.control.reference import Reference

# The log columns a summary needs (offline fit, convergence times); full logs come from flying
# a flight alone, which gives the same numbers.

class BatchFlight:
    """Fly a list of compatible scenarios together on one ``mujoco.batch.Batch``."""

    def __init__(self, scenarios: list[Scenario], nthread: int = 1, full_log: bool = False,
                 path: str | None = None) -> None:
        """``nthread``: threads of the batch (results are bit-identical at any count);
        ``full_log``: log every column a single flight logs (default: what summaries need);
        ``path``: ``auto`` / ``python`` / ``compiled`` (:mod:`quadadapt.sim.compiled`)."""
        self._signals_since = signal_count()  # as Flight's: a lost stopping signal stops the batch
        self.path_requested = path
        if not scenarios:
            raise ScenarioError("sweep: no flights")
        check_batchable(scenarios)
        # A CoM offset is one value per batch (check_batchable): the base model carries it.
        for i, s in enumerate(scenarios):
            if any(s.vehicle.perturbation.products_kg_m2):
                raise ScenarioError(f"sweep: flight {i}: products of inertia are not batched; fly it alone")
        self.scenarios = scenarios
        n = self.n = len(scenarios)
        base = scenarios[0]
        # One model structure for the batch: general if any flight's events move the CoM or axes.
        self.base_vehicle = build.build_vehicle(base, general_inertia=build.needs_general_inertia(scenarios))
        model = self.base_vehicle.model
        self.batch = mujoco.batch.Batch(model, n, nthread)
        nominal = base.nominal()
        n = self.n
        # Each Scenario's inertia was checked when it was parsed (Scenario.check).
        body = self.batch.body(BODY)
        body.inertia = np.array([np.diag(s.perturbation().inertia_tensor(nominal)) for s in scenarios])
        body.mass = np.array([[s.perturbation().mass(nominal)] for s in scenarios])
        self.batch.set_const()  # without it the dynamics keep the base model's inertia
        self.vehicles = []
        for i in range(n):
            m = self.batch.get_model(i)
            v = self.base_vehicle
            self.vehicles.append(Vehicle(v.spec, m, v.nominal, v.rotors, GroundTruth.from_model(m), v.rotor_ids, v.max_thrust_n))

        self.law = build.control_law(scenarios, ARRAY)
        with watch_sigint():  # a user's estimator is imported, built and reset here
            control, shadows = build.estimators(scenarios, [v.truth for v in self.vehicles], ARRAY)
        self.estimator, self.shadows, control_label = guard_estimators(base, control, shadows, n)
        with watch_sigint():  # a failure here shows again at the first update, which ends the flights
            self._w1_0, self._w2_0 = self._rows(lambda: self.estimator.w1), self._rows(lambda: self.estimator.inertia_kg_m2)
        trajectories = [s.trajectory_fn() for s in scenarios]
        self._unique = list(dict.fromkeys(trajectories))
        self._traj_index = np.array([self._unique.index(t) for t in trajectories])
        self.n_updates = base.control_updates
        # Realism (issue 11): sensors, actuation delay, wind and events, per flight where they differ.
        self.io = plant_io.PlantIO(scenarios, plant_io.BatchPlant(self.batch, self.base_vehicle),
                                   [v.truth for v in self.vehicles], scalar=False) \
            if plant_io.wants_plant_io(scenarios) else None
        columns, extra = (None if full_log else SUMMARY_COLUMNS), None
        if self.io is not None:
            extra = self.io.log_columns() if full_log else {"true_mass_kg": 1, "true_inertia_kg_m2": 3, "true_com_m": 3}
            if not full_log and any(s.events for s in scenarios):  # the event report's tracking error
                columns = {**SUMMARY_COLUMNS, "pos_m": 3, "pos_d_m": 3}
        self.recorder = Recorder(n, base.controls_per_log, self.law.mixer, np.array([v.truth.w1 for v in self.vehicles]),
                                 np.array([v.truth.diag_kg_m2 for v in self.vehicles]), self.estimator, self.shadows,
                                 columns=columns, scalar=False, extra_columns=extra,
                                 block_samples=min(BLOCK_SAMPLES, self.n_updates // base.controls_per_log + 1))
        self.loop = ControlLoop(self.law, self.estimator, self.shadows, self.recorder)
        self.loop.control_label = control_label
        self.loop.gate = build.trust_gate(scenarios, self.estimator)
        self.faults: list[Fault | None] = [None] * n
        if self.io is not None:
            self.loop.io, self.recorder.extra_source = self.io, self.io.log_values
        self._set_initial_states()

    def _set_initial_states(self) -> None:
        b, n = self.batch, self.n
        qpos, qvel, ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        v = self.base_vehicle
        q0, v0, rotor_ids = v.qpos_adr, v.qvel_adr, v.rotor_ids
        quats, nus, yaws = np.zeros((n, 4)), np.zeros((n, 3)), np.zeros(n)
        poss, vels, thrusts = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n)
        for i, s in enumerate(self.scenarios):
            pos, vel, quat, nu, u0 = build.initial_state(s, np.random.default_rng(s.seed))
            qpos[i, q0:q0 + 3], qpos[i, q0 + 3:q0 + 7], qvel[i, v0:v0 + 3], qvel[i, v0 + 3:v0 + 6] = pos, quat, vel, nu
            per_rotor = build.initial_rotor_thrust(u0, v.max_thrust_n)
            ctrl[i, :] = 0.0
            ctrl[i, rotor_ids] = per_rotor
            if v.rotor_act_adr is not None:
                b.bind("act")[i, v.rotor_act_adr] = per_rotor
            quats[i], nus[i], yaws[i] = quat, nu, s.trajectory_fn()(0.0).yaw_rad
            poss[i], vels[i], thrusts[i] = pos, vel, per_rotor
        self.law.reset(quats, nus, yaws)
        if self.io is not None:
            if self.io.sensors is not None:
                b.forward()  # the accelerometer's first reading, as a single flight's mj_forward gives it

            def cols(a):
                return tuple(a[:, i].copy() for i in range(a.shape[1]))

            self.io.reset(cols(poss), cols(vels), cols(quats), cols(nus), (thrusts.copy(),) * 4)

    def _rows(self, answer) -> np.ndarray:
        """An estimator's answer as (n, 3) rows; NaN where it cannot give one."""
        try:
            values = answer()
        except EstimatorFault:
            return np.full((self.n, 3), np.nan)
        return np.array(np.broadcast_arrays(*values, np.zeros(self.n))[:3]).T.copy()

    def _reference(self, t: float) -> Reference:
        samples = [traj(t) for traj in self._unique]
        idx = self._traj_index
        if len(samples) == 1:  # every flight on one trajectory: broadcast, no gather
            r = samples[0]
            return Reference(np.broadcast_to(r.pos_m, (self.n, 3)), np.broadcast_to(r.vel_m_s, (self.n, 3)),
                             np.broadcast_to(r.acc_m_s2, (self.n, 3)), np.full(self.n, r.yaw_rad), np.full(self.n, r.yaw_rate_rad_s))

        def take(name):
            return np.array([getattr(r, name) for r in samples])[idx]

        return Reference(take("pos_m"), take("vel_m_s"), take("acc_m_s2"), take("yaw_rad"), take("yaw_rate_rad_s"))

    def run(self, progress: Callable[[int], None] | None = None) -> list[FlightResult]:
        """Fly all flights; ``progress(k)`` is called every 100 control periods. MuJoCo's
        profiler is off while they step (:func:`quadadapt.plant.engine.profiler_off`)."""
        # --- compiled fast path hook (quadadapt.sim.compiled): same numbers, tested to 1e-12.
        self.path = compiled.choose(self.path_requested, compiled_single.unsupported(self))
        try:
            if self.path == "compiled":
                start = time.perf_counter()
                with watch_sigint(), profiler_off():
                    out = compiled_many.fly_batch(self, progress)
                return self._results(out["reasons"], out["at"], out["updates"], time.perf_counter() - start)
            with watch_sigint(), profiler_off():  # a KeyboardInterrupt an estimator raises itself is its failure
                return self._run_python(progress)
        except (TypeError, SystemError) as exc:  # a signal numba turned into an unboxing error
            behind = signal_behind(exc, self._signals_since)
            if behind is None:
                raise
            raise behind from None

    def _run_python(self, progress: Callable[[int], None] | None) -> list[FlightResult]:
        b, n = self.batch, self.n
        base = self.scenarios[0]
        sim = base.simulation
        qpos, qvel, ctrl, clock = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
        v = self.base_vehicle
        q0, v0, rotor_ids, act_adr = v.qpos_adr, v.qvel_adr, v.rotor_ids, v.rotor_act_adr
        act = b.bind("act") if act_adr is not None else None
        f_max = v.max_thrust_n
        steps = base.steps_per_control
        active = np.ones(n, dtype=bool)
        reasons: list[str | None] = [None] * n
        at = np.full(n, np.nan)
        updates = np.zeros(n, dtype=int)
        start = time.perf_counter()
        bad_qacc, bad_ctrl_w = mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL
        ref_end: Reference | None = None
        ref_end_t = math.nan
        ids = np.flatnonzero(active)
        io = self.io

        def on_fault(mask: np.ndarray, fault_of: Callable[[int], Fault]) -> None:
            # The loop ends these flights at this update, before their commands are written.
            for i in np.flatnonzero(mask):
                fault = fault_of(int(i))
                self.faults[i], reasons[i], at[i], active[i] = fault, fault.reason, fault.t_s, False

        self.loop.on_fault = on_fault

        def write_thrust(thrust_n: tuple) -> tuple:
            ids = np.flatnonzero(active)  # without the flights a fault has just ended
            thrust = np.stack(np.broadcast_arrays(*thrust_n), axis=1)
            if f_max is not None:
                thrust = np.minimum(np.maximum(thrust, 0.0), f_max)
            ctrl[ids[:, None], rotor_ids] = thrust[ids]
            now = act[:, act_adr] if act is not None else ctrl[:, rotor_ids]
            return tuple(now[:, i].copy() for i in range(4))

        since = self._signals_since
        with np.errstate(all="ignore"):  # flights that diverged keep being updated, unused
            for k in range(self.n_updates):
                ids = np.flatnonzero(active)
                if len(ids) == 0:
                    break
                if k % 64 == 0:
                    raise_lost_signal(since)  # a Ctrl-C a handler raised where Python dropped it
                t = float(clock[ids[0]])
                # The previous period's end is this one's start: same time, same reference.
                ref = ref_end if ref_end is not None and ref_end_t == t else self._reference(t)
                pos = tuple(qpos[:, q0 + i].copy() for i in range(3))
                quat = tuple(qpos[:, q0 + 3 + i].copy() for i in range(4))
                vel = tuple(qvel[:, v0 + i].copy() for i in range(3))
                nu = tuple(qvel[:, v0 + 3 + i].copy() for i in range(3))
                cols = [tuple(np.asarray(a)[:, i] for i in range(3)) for a in (ref.pos_m, ref.vel_m_s, ref.acc_m_s2)]
                if io is not None:  # events and wind of this period (set_const keeps the state read above)
                    io.before_period(t, active)
                self.loop.update(k, t, pos, vel, quat, nu, *cols, np.asarray(ref.yaw_rad), write_thrust, active)
                ids = np.flatnonzero(active)
                if len(ids) == 0:
                    break
                updates[ids] += 1
                w0 = time.perf_counter()
                b.step(ids, nstep=steps)
                compiled_many.ENGINE_WALL_S[0] += time.perf_counter() - w0
                # The single flight's divergence test, vectorized, at the end of the period.
                t_end = float(clock[ids[0]])
                ref_end, ref_end_t = self._reference(t_end), t_end
                root_q, root_v = qpos[:, q0:q0 + 7], qvel[:, v0:v0 + 6]
                bad, bad_ctrl = b.warning[:, bad_qacc, 0] > 0, b.warning[:, bad_ctrl_w, 0] > 0
                suspect, err, rate, finite = suspects(sim, ref_end.pos_m, root_q, root_v, bad, bad_ctrl)
                for i in np.flatnonzero(active & suspect):
                    reason = divergence_reason(sim, float(err[i]), float(rate[i]), root_q[i, 3:7], bool(finite[i]), bool(bad[i]),
                                               bool(bad_ctrl[i]))
                    if reason is not None:
                        reasons[i], at[i], active[i] = reason, t_end, False
                if progress is not None and k % 100 == 0:
                    progress(k)
        return self._results(reasons, at, updates, time.perf_counter() - start)

    def _final_estimates(self, reasons: list[str | None], at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The control role's final (Ŵ1, Ŵ2) per flight (n, 3) each; a flight still counted as
        flown whose estimates are not finite (or whose estimator fails to answer) ends diverged
        here, at its end (a NaN is never a result)."""
        n = self.n
        clock = self.batch.bind("time")
        est = self.estimator
        try:
            w1, w2 = est.w1, est.inertia_kg_m2
            for key in ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm"):  # what the summaries will read
                getattr(est, key)()
        except EstimatorFault as exc:
            for i in range(n):
                if reasons[i] is None:
                    t = float(clock[i])
                    self.faults[i] = Fault(f"control-role estimator {exc} at the end of the flight, t = {t:.4f} s", t,
                                           self.estimator.name, exc.method)
                    reasons[i], at[i] = self.faults[i].reason, t
            return np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        w1_f = np.array(np.broadcast_arrays(*w1, np.zeros(n))[:3]).T
        w2_f = np.array(np.broadcast_arrays(*w2, np.zeros(n))[:3]).T
        for i in np.flatnonzero(nonfinite_rows((*w1, *w2), n)):
            if reasons[i] is None:
                t = float(clock[i])
                self.faults[i] = Fault(f"non-finite estimate: control-role {self.loop.control_label} gave w1 = "
                                       f"{fmt(w1, i)}, inertia_kg_m2 = {fmt(w2, i)} at the end of the flight, t = {t:.4f} s",
                                       t, self.estimator.name, "w1/inertia_kg_m2")
                reasons[i], at[i] = self.faults[i].reason, t
        return w1_f, w2_f

    def _results(self, reasons: list[str | None], at: np.ndarray, updates: np.ndarray, wall: float) -> list[FlightResult]:
        b, n, io = self.batch, self.n, self.io
        q0 = self.base_vehicle.qpos_adr
        steps = self.scenarios[0].steps_per_control
        clock, qpos = b.bind("time"), b.bind("qpos")
        results = []
        w1_f, w2_f = self._final_estimates(reasons, at)
        for i, s in enumerate(self.scenarios):
            if io is not None and io.applied[i]:  # the truth at the end, read back from the edited model
                self.vehicles[i].truth = io.plant.truth(i)
            t_i = float(clock[i])
            final_ref = self._unique[self._traj_index[i]](t_i)
            final_error = float(np.linalg.norm(final_ref.pos_m - qpos[i, q0:q0 + 3]))
            results.append(FlightResult(
                scenario=s, vehicle=self.vehicles[i], log=self.recorder.flight_log(i), sim_time_s=t_i, wall_time_s=wall,
                physics_steps=int(updates[i]) * steps, control_updates=int(updates[i]),
                w1_initial=self._w1_0[i], w2_initial_kg_m2=self._w2_0[i],
                w1_final=w1_f[i].copy(), w2_final_kg_m2=w2_f[i].copy(),
                diverged_reason=reasons[i], diverged_at_s=None if math.isnan(at[i]) else float(at[i]),
                stats=self.recorder.stats(i, final_error),
                estimators=estimator_answers(self.estimator, self.shadows, i, self.faults[i], self.loop.gate),
                events=[] if io is None else io.applied[i],
            ))
        return results
