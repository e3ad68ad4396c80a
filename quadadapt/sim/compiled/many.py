"""A batch of flights on the compiled path: ``mujoco.batch`` steps the flights still flying one
control period at a time, and between the steps one call of the compiled period update
(:func:`.driver.period`) runs every stage for all N flights (rows); Python keeps what it does
for the Python batch (events, the noise streams' refills, the reference, the divergence test),
so both give the same numbers.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import mujoco
import numpy as np

from quadadapt.estimators.guard import fmt, raise_lost_signal
from quadadapt.sim.compiled import driver as D
from quadadapt.sim.compiled.plan import Plan
from quadadapt.sim.compiled.plan import build_plan as build
from quadadapt.sim.loop import Fault
from quadadapt.sim.monitor import divergence_reason, suspects


ENGINE_WALL_S = [0.0]
"""Wall seconds this process has spent inside ``mujoco.batch.step`` flying batches (both paths):
``quadadapt bench`` reads it around a campaign, for the share of its wall time that is the
engine stepping the flights as they fly."""


def build_plan(bf: Any) -> Plan:
    """The driver's arrays for the :class:`~quadadapt.sim.batch.BatchFlight` ``bf``."""
    return build(bf.n, bf.base_vehicle, bf.io, bf.recorder, bf.scenarios[0], bf.law, bf.estimator, bf.shadows, bf.loop.gate)


def fly_batch(bf: Any, progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Fly ``bf`` on the compiled path; returns the per-flight outcome (reasons, times, update
    counts) with its objects holding the final state (as the Python batch leaves them)."""
    plan = build_plan(bf)
    b, n, io, rec = bf.batch, bf.n, bf.io, bf.recorder
    base = bf.scenarios[0]
    sim, steps = base.simulation, base.steps_per_control
    v = bf.base_vehicle
    q0, v0 = v.qpos_adr, v.qvel_adr
    qpos, qvel, ctrl, clock = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
    act, xfrc, sensordata = b.bind("act"), b.bind("xfrc_applied"), b.bind("sensordata")
    active = plan.active
    reasons: list[str | None] = [None] * n
    at = np.full(n, np.nan)
    updates = np.zeros(n, dtype=int)
    decimation = base.controls_per_log
    bad_qacc, bad_ctrl_w = mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL
    unique, traj_index = bf._unique, bf._traj_index
    h = float(b.get_model(0).opt.timestep)
    block = max(1, int(round(1.0 / base.control_dt_s)))
    refs = np.zeros((len(unique), block + 1, 10))
    ref_t = np.full(block + 1, np.nan)
    ref_row = np.zeros((n, 10))
    tvec = np.zeros(n)
    flagged = np.zeros(n, dtype=bool)
    warn_numbers = b.warning[:, :, 0]  # a view of the batch's live counters
    args = plan.period_args()[2:]  # the same arrays every period (refilled in place)
    ids = np.flatnonzero(active)  # the flights still flying: recomputed when one ends
    j, flight_refs = -1, refs[0][None]
    since = bf._signals_since
    with np.errstate(all="ignore"):
        for k in range(bf.n_updates):
            if len(ids) == 0:
                break
            if k % 64 == 0:
                raise_lost_signal(since)  # a Ctrl-C a handler raised where Python dropped it
            t = float(clock[ids[0]])
            if io is not None and io.apply_events(t, active):  # events of this period (the wind is the kernel's)
                plan.true_values[:] = np.concatenate([io.true_mass[:, None], io.true_diag, io.true_com], axis=1)
            for s in plan.streams:
                s.ensure()
            if j + 1 < block and ref_t[j + 1] == t:  # the next row of the block (nearly every period)
                j += 1
            else:
                j = int(np.searchsorted(ref_t, t)) if ref_t[0] <= t else -1
                if j < 0 or j >= block or ref_t[j] != t:  # the next block of periods' references (and its end)
                    D.period_starts(t, block, steps, h, ref_t)
                    for u, traj in enumerate(unique):
                        refs[u] = traj.sample_rows(ref_t)[:, 1:]
                    j = 0
                # Each flight's rows of the block (its trajectory's), taken once per block.
                flight_refs = refs[traj_index] if len(unique) > 1 else refs[0][None]
            ref_row[:] = flight_refs[:, j]
            tvec[:] = clock
            plan.fault[:] = 0
            record = k % decimation == 0
            status = D.period(k, record, tvec, qpos, qvel, act, ctrl, xfrc, sensordata, plan.idx, plan.lim, ref_row, *args)
            if status != D.OK:
                for i in np.flatnonzero(plan.fault):
                    bf.faults[i] = _fault(bf, plan, int(i), t)
                    reasons[i], at[i] = bf.faults[i].reason, t
                ids = np.flatnonzero(active)  # a fault ends its flight
            if record:
                rec.log_row(plan.values[:, plan.col_src], active)
            if len(ids) == 0:
                break
            if len(ids) == n:
                updates += 1
            else:
                updates[ids] += 1
            w0 = time.perf_counter()
            b.step(None if len(ids) == n else ids, nstep=steps)  # None: all, without validating ids
            ENGINE_WALL_S[0] += time.perf_counter() - w0
            t_end = float(clock[ids[0]])
            if ref_t[j + 1] == t_end:  # the block's next row (every period but after a clock surprise)
                ref_end = np.broadcast_to(flight_refs[:, j + 1, 0:3], (n, 3))
            else:
                ref_end = np.stack([unique[traj_index[i]](t_end).pos_m for i in range(n)])
            # The compiled pre-check (conservative), then the exact test on the flights it flags,
            # with the numbers the numpy pre-check gives (sim/monitor.py; per row, so the same).
            if D.suspects_batch(qpos, qvel, warn_numbers, plan.idx, plan.lim, ref_end, active, flagged):
                sel = np.flatnonzero(flagged)
                root_q, root_v = qpos[sel, q0:q0 + 7], qvel[sel, v0:v0 + 6]
                bad, bad_ctrl = b.warning[sel, bad_qacc, 0] > 0, b.warning[sel, bad_ctrl_w, 0] > 0
                _, err, rate, finite = suspects(sim, np.asarray(ref_end)[sel], root_q, root_v, bad, bad_ctrl)
                for m, i in enumerate(sel):
                    reason = divergence_reason(sim, float(err[m]), float(rate[m]), root_q[m, 3:7], bool(finite[m]),
                                               bool(bad[m]), bool(bad_ctrl[m]))
                    if reason is not None:
                        reasons[i], at[i], active[i] = reason, t_end, False
                ids = np.flatnonzero(active)
            if progress is not None and k % 100 == 0:
                progress(k)
    _write_back(bf, plan)
    return {"reasons": reasons, "at": at, "updates": updates}


def _fault(bf: Any, plan: Plan, i: int, t: float) -> Fault:
    """Flight i's fault at this update, worded as the Python loop words it (sim/loop.py)."""
    if plan.fault[i] == D.BAD_ESTIMATE:
        ans = plan.answers[0]
        w1 = tuple(ans[:, c] for c in range(0, 3))
        w2 = tuple(ans[:, c] for c in range(3, 6))
        return Fault(f"non-finite estimate: control-role {bf.loop.control_label} gave w1 = {fmt(w1, i)}, "
                     f"inertia_kg_m2 = {fmt(w2, i)} at t = {t:.4f} s", t, bf.estimator.name, "w1/inertia_kg_m2")
    thrust = tuple(plan.step[:, c] for c in range(4))
    return Fault(f"non-finite rotor command {fmt(thrust, i)} N at t = {t:.4f} s", t)


def _write_back(bf: Any, plan: Plan) -> None:
    rec, s = bf.recorder, plan.stats
    rec.pos_err2, rec.rate_err2 = s[:, D.S_POS2].copy(), s[:, D.S_RATE2].copy()
    rec.saturated, rec.updates = s[:, D.S_SAT].astype(int), s[:, D.S_UPDATES].astype(int)
    rec.max_thrust = s[:, D.S_MAXT].copy()
    for j, est in enumerate(bf.shadows, start=1):
        for i in range(bf.n):
            at = plan.failed_at[j, i]
            if not math.isnan(at) and est.failures[i] is None:
                value = tuple(plan.failed_values[j, :, c] for c in range(3))
                method = "inertia_kg_m2"
                est.failures[i] = {"method": method, "at_s": float(at),
                                   "reason": f"{est.label}: {method} returned a non-finite estimate {fmt(value, i)}"}
        est.dead = est.dead or all(f is not None for f in est.failures)
    io = bf.io
    if io is not None:
        io.wind_m_s = plan.wind.copy()
