"""One flight on the compiled path: the period update (:func:`.driver.period`) and MuJoCo's
steps run inside one compiled loop over a block of control periods (:func:`.driver.fly_periods`);
Python runs between blocks only: the events that fall due, the refill of the noise streams, the
reference for the next block, the exact divergence test when the compiled pre-check suspects
one, progress. The stage objects of the :class:`~quadadapt.sim.flight.Flight` hold the state
throughout (their arrays are the kernels' arguments), so the flight's result is built by the
same code on either path.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from quadadapt.estimators.guard import fmt, raise_lost_signal
from quadadapt.sensors.stage import RealisticSensors
from quadadapt.sim.compiled import driver as D
from quadadapt.sim.compiled.engine import mj_step_address, no_control_callback
from quadadapt.sim.compiled.plan import Plan
from quadadapt.sim.compiled.plan import build_plan as build
from quadadapt.sim.loop import Fault


def build_plan(flight: Any) -> Plan:
    """The driver's arrays for ``flight`` (a :class:`~quadadapt.sim.flight.Flight` whose
    configuration :func:`unsupported` accepts): :func:`.plan.build_plan` for one flight."""
    return build(1, flight.vehicle, flight.io, flight.recorder, flight.scenario, flight.law, flight.estimator,
                 flight.shadows, flight.loop.gate)


def _period_starts(t0: float, periods: int, steps: int, h: float) -> np.ndarray:
    """The clock at each period's start (and at the end), as MuJoCo advances it: time += h per step."""
    out = np.empty(periods + 1)
    D.period_starts(float(t0), int(periods), int(steps), float(h), out)
    return out


def fly_single(flight: Any, progress: Callable[[float], None] | None = None) -> tuple[str | None, float | None]:
    """Fly ``flight`` on the compiled path; returns (divergence reason, time) like its Python
    loop, with its stage objects holding the final state."""
    plan = build_plan(flight)
    model, data, io, rec, sc = flight.model, flight.data, flight.io, flight.recorder, flight.scenario
    steps, h = flight.steps_per_control, float(model.opt.timestep)
    n_updates, block = flight.n_updates, flight._progress_every
    fa, maddr, daddr = mj_step_address(), model._address, data._address
    qpos, qvel, act, ctrl = data.qpos, data.qvel, data.act, data.ctrl
    xfrc, sensordata, warn = data.xfrc_applied, data.sensordata, data.warning.number
    decimation = sc.controls_per_log
    cap = block // decimation + 2
    log = np.zeros((cap, len(plan.col_src)))
    log_rows = np.zeros(1, dtype=np.int64)
    layout = dict(rec.columns)
    k = flight._update_index
    reason = at = None
    since = flight._signals_since
    with no_control_callback():
        while k < n_updates:
            raise_lost_signal(since)  # a Ctrl-C a handler raised where Python dropped it
            if io is not None:
                io.apply_events(data.time)
                plan.true_values[0] = [io.true_mass[0], *io.true_diag[0], *io.true_com[0]]
            for s in plan.streams:
                s.ensure()
            periods = min(block, n_updates - k, *(s.buffer.shape[1] - int(s.cursor[0]) for s in plan.streams))
            if io is not None:
                nxt = io.next_event_period(k)
                if nxt is not None:
                    periods = min(periods, nxt - k)
            times = _period_starts(data.time, periods, steps, h)
            refs = flight.trajectory.sample_rows(times)[:, 1:]
            refs = np.ascontiguousarray(refs)
            log_rows[0] = 0
            done, status = D.fly_periods(k, periods, steps, h, times, refs, fa, maddr, daddr, qpos, qvel, act, ctrl,
                                         xfrc, sensordata, warn, *plan.period_args(), log, log_rows, plan.col_src)
            rec.append_rows(0, log[:log_rows[0]], layout)
            k += done
            flight._update_index = k
            if status == D.SUSPECT:
                reason = flight._divergence()
                if reason is not None:
                    at = data.time
                    break
            elif status == D.BAD_ESTIMATE:
                _write_back(flight, plan)
                raise _estimate_fault(flight, plan, times[done])
            elif status == D.BAD_COMMAND:
                _write_back(flight, plan)
                t = times[done]
                thrust = tuple(float(x) for x in plan.step[0, :4])
                raise Fault(f"non-finite rotor command {fmt(thrust)} N at t = {t:.4f} s", t)
            elif status == D.CLOCK:
                raise RuntimeError("the simulation clock is not where the reference was sampled")
            if progress is not None:
                progress(data.time)
    _write_back(flight, plan)
    return reason, at


def _estimate_fault(flight: Any, plan: Plan, t: float) -> Fault:
    """The loop's fault for a non-finite control-role estimate (sim/loop.py ControlLoop._estimates)."""
    ans = plan.answers[0]
    w1, w2 = tuple(float(x) for x in ans[0, 0:3]), tuple(float(x) for x in ans[0, 3:6])
    label = flight.loop.control_label
    reason = (f"non-finite estimate: control-role {label} gave w1 = {fmt(w1)}, "
              f"inertia_kg_m2 = {fmt(w2)} at t = {t:.4f} s")
    return Fault(reason, t, flight.estimator.name, "w1/inertia_kg_m2")


def _write_back(flight: Any, plan: Plan) -> None:
    """What the Python objects keep outside the kernels' arrays: the recorder's sums, the
    shadows' failures (estimators/guard.py's form), the wind and the applied thrust."""
    rec, s = flight.recorder, plan.stats[0]
    rec.pos_err2, rec.rate_err2 = float(s[D.S_POS2]), float(s[D.S_RATE2])
    rec.saturated, rec.updates = int(s[D.S_SAT]), int(s[D.S_UPDATES])
    rec.max_thrust = float(s[D.S_MAXT])
    for j, est in enumerate(flight.shadows, start=1):
        at = plan.failed_at[j, 0]
        if not math.isnan(at) and est.failures[0] is None:
            value = tuple(float(x) for x in plan.failed_values[j, 0])
            method = "inertia_kg_m2"
            est.failures[0] = {"method": method, "at_s": float(at),
                               "reason": f"{est.label}: {method} returned a non-finite estimate {fmt(value)}"}
            est.dead = True
    io = flight.io
    if io is not None:
        io.wind_m_s = plan.wind.copy()
        io.thrust_applied = tuple(float(x) for x in plan.values[0, D.V_APPLIED:D.V_APPLIED + 4])


def unsupported(flight: Any) -> str | None:
    """Why the compiled path cannot fly ``flight`` (a Flight or a BatchFlight) as configured
    (None: it can): every stage must be a built-in stage-form one, unmodified (a user's
    estimator, law or loop flies the Python path, interpreted, with a one-line note)."""
    from quadadapt.control.law import ControlLaw
    from quadadapt.disturbances.wind import WindBatch
    from quadadapt.sim.compiled.plan import kernel_estimator
    from quadadapt.sim.loop import ControlLoop
    from quadadapt.sim.plant_io import BatchPlant, PlantIO, SinglePlant
    from quadadapt.sim.recorder import Recorder, shadow_column
    law, loop, rec, io = flight.law, flight.loop, flight.recorder, flight.io
    if type(law) is not ControlLaw or "update" in vars(law):
        return "a control law other than the built-in one"
    if type(loop) is not ControlLoop or "update" in vars(loop):
        return "a modified control loop"
    for role, est in (("control", flight.estimator), *(("shadow", s) for s in flight.shadows)):
        if not kernel_estimator(est):
            return f"a {role}-role estimator that is not a built-in stage-form one ({est.name})"
    known = set(D.VALUE_NAMES) | {shadow_column(s.name) for s in flight.shadows}
    if type(rec) is not Recorder or any(name not in known for name in rec.columns):
        return "log columns the compiled path does not write"
    if io is not None:
        if type(io) is not PlantIO or type(io.plant) not in (SinglePlant, BatchPlant):
            return "a modified plant interface"
        if io.sensors is not None and (type(io.sensors) is not RealisticSensors or "measure" in vars(io.sensors)):
            return "a sensor stage other than the built-in one"
        if io.winds is not None and (type(io.winds) is not WindBatch or not io.winds.compilable):
            return "a wind model other than the built-in ones"
    trajectories = getattr(flight, "_unique", None) or [flight.trajectory]
    if not all(hasattr(t, "sample_rows") for t in trajectories):
        return "a trajectory without sample_rows"
    return None
