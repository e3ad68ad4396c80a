"""The compiled period update: every stage's kernel in the order of :mod:`quadadapt.sim.loop`,
for N flights, and the single flight's block loop that steps MuJoCo between periods without
returning to Python.

Per control period (the order of the Python loop, so both give the same numbers):

1. wind at t (held over the period) → ``xfrc_applied`` = kt·w at the body;
2. truth (qpos, qvel, the accelerometer site's reading) → the sensor stage → the measurement;
3. the control-role estimates (checked finite) → the control law and mixer policy → the rotor
   commands (checked finite) → the actuation delay → ``ctrl``;
4. the estimators' signals → every estimator (control role first, then the shadows), a shadow
   whose estimate turns non-finite is marked failed at that update;
5. the recorder's running sums and, every ``decimation``-th update, one log row.

Everything a flight needs is in arrays built once by :mod:`.single` and :mod:`.many`; the
layout constants below name their columns. The period kernel works on (N, ·) rows; a single
flight is N = 1 and :func:`fly_periods` steps its ``MjData`` through :mod:`.engine`.
"""

from __future__ import annotations

import math

import numpy as np

from quadadapt.control.law import (STEP_ALPHA_E, STEP_E, STEP_ETA_D, STEP_ETA_D_FILTERED, STEP_EULER, STEP_NU_D,
                                   STEP_NU_D_DOT, STEP_S, STEP_SATURATED, STEP_TAU, STEP_TAU_REALISED, STEP_THRUST,
                                   STEP_U, STEP_WRENCH, law_update)
from quadadapt.disturbances.wind import wind_kernel
from quadadapt.estimators import composite, concurrent, drem, iv, paper, rls
from quadadapt.estimators.gate import gate_update
from quadadapt.estimators.stage import zoo_answer
from quadadapt.estimators.base import (ANS_ADAPTING, ANS_INERTIA, ANS_W1, KIND_COMPOSITE, KIND_CONCURRENT, KIND_DREM,
                                       KIND_IV, KIND_PAPER, KIND_RLS, SIG_ALPHA_E, SIG_E, SIG_NU, SIG_NU_D,
                                       SIG_NU_D_DOT, SIG_S, SIG_SAT, SIG_T, SIG_TAU, SIG_THRUST)
from quadadapt.jit import kernel, unowned
from quadadapt.sensors.stage import ARG_G_BIAS, ARG_ST, ST_ATT_ERR, measure_kernel
from quadadapt.sim.compiled.engine import step_engine
from quadadapt.sim.plant_io import delay_push

# ---------------------------------------------------------------------------- layouts
# Integer layout (idx): where things are in MjData, and the flight's switches.
I_Q0, I_V0, I_ROTOR, I_ACT, I_BODY, I_ACC, I_HAS_ACT, I_DECIMATION, I_SENSORS, I_WIND, I_DELAY, I_LYAPUNOV, I_GATE = (
    0, 1, 2, 6, 10, 11, 12, 13, 14, 15, 16, 17, 18)
I_WIDTH = 19
# Floats (lim): the conservative divergence pre-check, the drag constant, the control period.
L_MAX_ERR, L_MAX_RATE, L_COS_TILT, L_DRAG_KT, L_DT = 0, 1, 2, 3, 4
L_WIDTH = 5
# Truth rows (the sensor stage's input): pos, vel, quat, nu, specific force at the IMU site.
T_POS, T_VEL, T_QUAT, T_NU, T_ACC, T_WIDTH = 0, 3, 6, 10, 13, 16
M_POS, M_VEL, M_QUAT, M_NU, M_WIDTH = 0, 3, 6, 10, 13
# Recorder stats per flight: Σ|pos error|², Σ|rate error|², saturated count, max rotor thrust, updates.
S_POS2, S_RATE2, S_SAT, S_MAXT, S_UPDATES, S_WIDTH = 0, 1, 2, 3, 4, 5
# Value sources (vidx): the offset of each named value in a flight's value row (-1: not kept).
VALUE_NAMES = ("t_s", "pos_m", "vel_m_s", "quat_wxyz", "euler_rad", "nu_rad_s", "pos_d_m", "vel_d_m_s", "acc_d_m_s2",
               "eta_d_rad", "eta_d_filtered_rad", "nu_d_rad_s", "nu_d_dot_rad_s2", "e_rad_s", "u_n", "tau_cmd_nm",
               "wrench_achieved", "thrust_cmd_n", "rotor_thrust_n", "w1_hat", "w2_hat_kg_m2", "saturated", "adapting",
               "lyapunov_v", "true_mass_kg", "true_inertia_kg_m2", "true_com_m", "pos_meas_m", "vel_meas_m_s",
               "quat_meas_wxyz", "nu_meas_rad_s", "attitude_error_rad", "gyro_bias_rad_s", "wind_m_s",
               "thrust_applied_n")
VALUE_WIDTHS = (1, 3, 3, 4, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 1, 3, 4, 4, 4, 3, 3, 1, 1, 1, 1, 3, 3, 3, 3, 4, 3, 1, 3, 3, 4)
VALUE_OFFSETS = tuple(int(x) for x in np.concatenate([[0], np.cumsum(VALUE_WIDTHS)[:-1]]))
V_SHADOWS = int(sum(VALUE_WIDTHS))  # then 3 columns per shadow estimator, in order
(V_T, V_POS, V_VEL, V_QUAT, V_EULER, V_NU, V_POS_D, V_VEL_D, V_ACC_D, V_ETA_D, V_ETA_F, V_NU_D, V_NU_D_DOT, V_E, V_U,
 V_TAU, V_WRENCH, V_THRUST, V_ROTOR, V_W1, V_W2, V_SAT, V_ADAPTING, V_LYAP, V_TRUE_MASS, V_TRUE_I, V_TRUE_COM, V_POS_M,
 V_VEL_M, V_QUAT_M, V_NU_M, V_ATT_ERR, V_GYRO_BIAS, V_WIND, V_APPLIED) = VALUE_OFFSETS

# Status of a block (fly_periods) or a period (period).
OK, SUSPECT, BAD_ESTIMATE, BAD_COMMAND, CLOCK = 0, 1, 2, 3, 4
# MjData.warning rows the pre-check reads (mujoco.mjtWarning).
W_BADQACC, W_BADCTRL = 5, 6


# ---------------------------------------------------------------------------- estimators
@kernel
def estimator_update(kind, state, params, sig, dt_s, active):
    """One update of the estimator of type ``kind`` (estimators/base.py KIND_*)."""
    if kind == KIND_PAPER:
        paper.paper_update(state, params, sig, dt_s, active)
    elif kind == KIND_RLS:
        rls.rls_update(state, params, sig, dt_s, active)
    elif kind == KIND_IV:
        iv.iv_update(state, params, sig, dt_s, active)
    elif kind == KIND_DREM:
        drem.drem_update(state, params, sig, dt_s, active)
    elif kind == KIND_CONCURRENT:
        concurrent.concurrent_update(state, params, sig, dt_s, active)
    elif kind == KIND_COMPOSITE:
        composite.composite_update(state, params, sig, dt_s, active)


@kernel
def estimator_answer(kind, state, params, out):
    """The answers of the estimator of type ``kind`` into ``out`` (N, ANS_WIDTH)."""
    if kind == KIND_PAPER:
        paper.paper_answer(state, params, out)
    elif kind == KIND_RLS:
        rls.rls_answer(state, params, out)
    elif kind == KIND_IV:
        iv.iv_answer(state, params, out)
    elif kind == KIND_DREM or kind == KIND_CONCURRENT:
        zoo_answer(state, params, out)
    elif kind == KIND_COMPOSITE:
        composite.composite_answer(state, params, out)


# ---------------------------------------------------------------------------- one period
@kernel
def period(k, record, t, qpos, qvel, act, ctrl, xfrc, sensordata, idx, lim, ref, law_state, law_params, step,
           sens_args, truth, meas, wind_args, wind, delay_buf, delay_head, kinds, est_states, est_params, answers, sig,
           active, failed_at, failed_values, values, true_values, lyap_params, scratch, stats, fault, gate_state,
           gate_params):
    """Update ``k`` at times ``t`` (N,) for the flights ``active``: stages 1-5 of the module
    docstring; ``record``: whether this update's log row is taken (the value row's sources of
    stage 5 and the Lyapunov function are filled only then, the running sums always). A flight
    whose control-role estimate is not finite (BAD_ESTIMATE), or whose rotor command is not
    finite (BAD_COMMAND), ends at this update: ``active[i]`` is cleared and
    ``fault[i]`` says why, before anything of it reaches the rotors, the estimators or the log.
    Returns OK, or the first kind of fault this update met. ``values`` receives each flight's
    value row (the log row's sources)."""
    # Borrowed views (jit.unowned): the stages' calls below then count no references (a batch calls
    # this from Python each period; one flight's block loop passes borrowed views already).
    t, qpos, qvel, act, ctrl, xfrc, sensordata = unowned(t), unowned(qpos), unowned(qvel), unowned(act), unowned(ctrl), unowned(xfrc), unowned(sensordata)
    idx, lim, ref, law_state, law_params, step = unowned(idx), unowned(lim), unowned(ref), unowned(law_state), unowned(law_params), unowned(step)
    sens_args, truth, meas, wind_args, wind = unowned(sens_args), unowned(truth), unowned(meas), unowned(wind_args), unowned(wind)
    delay_buf, delay_head, kinds, sig, active = unowned(delay_buf), unowned(delay_head), unowned(kinds), unowned(sig), unowned(active)
    failed_at, failed_values, values, true_values = unowned(failed_at), unowned(failed_values), unowned(values), unowned(true_values)
    lyap_params, scratch, stats, fault = unowned(lyap_params), unowned(scratch), unowned(stats), unowned(fault)
    gate_state, gate_params = unowned(gate_state), unowned(gate_params)
    n = qpos.shape[0]
    q0, v0 = idx[I_Q0], idx[I_V0]
    # 1. wind, held over the period.
    if idx[I_WIND] != 0:
        wind_kernel(t[0], *wind_args, wind)
        body, kt = idx[I_BODY], lim[L_DRAG_KT]
        for i in range(n):
            if active[i]:
                for a in range(3):
                    xfrc[i, body, a] = kt * wind[i, a]
    # 2. truth → measurement.
    acc = idx[I_ACC]
    for i in range(n):
        for a in range(3):
            truth[i, T_POS + a] = qpos[i, q0 + a]
            truth[i, T_VEL + a] = qvel[i, v0 + a]
            truth[i, T_NU + a] = qvel[i, v0 + 3 + a]
            truth[i, T_ACC + a] = sensordata[i, acc + a]
        for a in range(4):
            truth[i, T_QUAT + a] = qpos[i, q0 + 3 + a]
    if idx[I_SENSORS] != 0:
        measure_kernel(t[0], *sens_args, truth, meas)
    else:
        for i in range(n):
            for c in range(M_WIDTH):
                meas[i, c] = truth[i, c]
    # 3. the control-role estimates, the law, the commands.
    control = unowned(answers[0])
    faulted = OK
    for i in range(n):  # a flight whose control-role estimate is not finite ends here, before its commands
        if active[i]:
            for a in range(3):
                if not (math.isfinite(control[i, ANS_W1 + a]) and math.isfinite(control[i, ANS_INERTIA + a])):
                    if active[i]:
                        active[i] = False
                        fault[i] = BAD_ESTIMATE
                        faulted = BAD_ESTIMATE
    # Copies: the control-role estimator's update below overwrites its answers.
    w1, w2, cmd, applied, e3, true_w1, true_diag, lyap = scratch  # preallocated: no allocation per period
    for i in range(n):
        for a in range(3):
            w1[i, a] = control[i, ANS_W1 + a]
            w2[i, a] = control[i, ANS_INERTIA + a]
    if idx[I_GATE] != 0:  # certainty equivalence's trust gate (estimators/gate.py)
        gate_update(gate_state, gate_params, t, control, w1, w2, active)
    law_update(law_state, law_params, meas, ref, w1, w2, step)
    for i in range(n):  # ... and one whose rotor command is not finite, before it reaches the rotors
        if active[i]:
            for r in range(4):
                if not math.isfinite(step[i, STEP_THRUST + r]):
                    if active[i]:
                        active[i] = False
                        fault[i] = BAD_COMMAND
                        if faulted == OK:
                            faulted = BAD_COMMAND
    if idx[I_DELAY] > 0:  # the commands of k periods ago reach the rotors (sim/plant_io.py)
        for i in range(n):
            for r in range(4):
                cmd[i, r] = step[i, STEP_THRUST + r]
        delay_push(delay_buf, delay_head, cmd, applied)
    else:
        for i in range(n):
            for r in range(4):
                applied[i, r] = step[i, STEP_THRUST + r]
    for i in range(n):
        if active[i]:
            for r in range(4):
                ctrl[i, idx[I_ROTOR + r]] = applied[i, r]
                values[i, V_APPLIED + r] = applied[i, r]
    # 4. the estimators' signals, every estimator.
    for i in range(n):
        sig[i, SIG_T] = t[i]
        for a in range(3):
            sig[i, SIG_NU + a] = meas[i, M_NU + a]
            sig[i, SIG_NU_D + a] = step[i, STEP_NU_D + a]
            sig[i, SIG_NU_D_DOT + a] = step[i, STEP_NU_D_DOT + a]
            sig[i, SIG_E + a] = step[i, STEP_E + a]
            sig[i, SIG_ALPHA_E + a] = step[i, STEP_ALPHA_E + a]
            sig[i, SIG_S + a] = step[i, STEP_S + a]
            sig[i, SIG_TAU + a] = step[i, STEP_TAU_REALISED + a]
        sig[i, SIG_SAT] = step[i, STEP_SATURATED]
        sig[i, SIG_THRUST] = step[i, STEP_WRENCH]  # the collective thrust the commands realise (sim/loop.py)
    # The recorder's sources that the estimators' update must not overwrite: taken now.
    for i in range(n):
        values[i, V_T] = t[i]
        for a in range(3):
            values[i, V_W1 + a] = w1[i, a]
            values[i, V_W2 + a] = w2[i, a]
    dt_s = lim[L_DT]
    for j in range(kinds.shape[0]):
        if j > 0:  # a shadow failed in every flight still flying is not called again (estimators/guard.py)
            alive = False
            for i in range(n):
                if active[i] and math.isnan(failed_at[j, i]):
                    alive = True
            if not alive:
                continue
        # One typed-list lookup per estimator and period (each costs a call and two reference counts).
        st, pa, an = unowned(est_states[j]), unowned(est_params[j]), unowned(answers[j])
        estimator_update(kinds[j], st, pa, sig, dt_s, active)
        estimator_answer(kinds[j], st, pa, an)
        if j == 0:  # what the recorder logs as adapting: the control role's flag after its update
            for i in range(n):
                values[i, V_ADAPTING] = 0.0 if an[i, ANS_ADAPTING] == 0.0 else 1.0  # as KernelEstimator.adapting
            continue
        for i in range(n):  # a shadow fails in a flight from the update whose estimate is not finite
            if active[i] and math.isnan(failed_at[j, i]):
                bad = False
                for a in range(3):
                    if not math.isfinite(an[i, ANS_INERTIA + a]):
                        bad = True
                if bad:
                    failed_at[j, i] = t[i]
                    for a in range(3):
                        failed_values[j, i, a] = an[i, ANS_INERTIA + a]
    # 5. the recorder's sources and sums.
    has_act = idx[I_HAS_ACT]
    for i in range(n):
        if not active[i]:
            continue
        top = 0.0
        for r in range(4):
            now = act[i, idx[I_ACT + r]] if has_act != 0 else ctrl[i, idx[I_ROTOR + r]]
            if record:
                values[i, V_ROTOR + r] = now
            if r == 0 or now > top:  # Python's max(): the first, replaced only by a larger one
                top = now
        ex = ref[i, 0] - truth[i, T_POS]
        ey = ref[i, 1] - truth[i, T_POS + 1]
        ez = ref[i, 2] - truth[i, T_POS + 2]
        e0, e1, e2 = step[i, STEP_E], step[i, STEP_E + 1], step[i, STEP_E + 2]
        stats[i, S_POS2] += ex * ex + ey * ey + ez * ez
        stats[i, S_RATE2] += e0 * e0 + e1 * e1 + e2 * e2
        stats[i, S_SAT] += step[i, STEP_SATURATED]
        if top > stats[i, S_MAXT]:
            stats[i, S_MAXT] = top
        stats[i, S_UPDATES] += 1.0
        if not record:
            continue
        for a in range(3):
            values[i, V_POS + a] = truth[i, T_POS + a]
            values[i, V_VEL + a] = truth[i, T_VEL + a]
            values[i, V_NU + a] = truth[i, T_NU + a]
            values[i, V_EULER + a] = step[i, STEP_EULER + a]
            values[i, V_POS_D + a] = ref[i, a]
            values[i, V_VEL_D + a] = ref[i, 3 + a]
            values[i, V_ACC_D + a] = ref[i, 6 + a]
            values[i, V_ETA_D + a] = step[i, STEP_ETA_D + a]
            values[i, V_ETA_F + a] = step[i, STEP_ETA_D_FILTERED + a]
            values[i, V_NU_D + a] = step[i, STEP_NU_D + a]
            values[i, V_NU_D_DOT + a] = step[i, STEP_NU_D_DOT + a]
            values[i, V_E + a] = step[i, STEP_E + a]
            values[i, V_TAU + a] = step[i, STEP_TAU + a]
            values[i, V_POS_M + a] = meas[i, M_POS + a]
            values[i, V_VEL_M + a] = meas[i, M_VEL + a]
            values[i, V_NU_M + a] = meas[i, M_NU + a]
            values[i, V_WIND + a] = wind[i, a]
        for a in range(4):
            values[i, V_QUAT + a] = truth[i, T_QUAT + a]
            values[i, V_QUAT_M + a] = meas[i, M_QUAT + a]
        for c in range(7):
            values[i, V_TRUE_MASS + c] = true_values[i, c]
        if idx[I_SENSORS] != 0:
            values[i, V_ATT_ERR] = sens_args[ARG_ST][i, ST_ATT_ERR]
            for a in range(3):
                values[i, V_GYRO_BIAS + a] = sens_args[ARG_G_BIAS][i, a]
        values[i, V_U] = step[i, STEP_U]
        values[i, V_SAT] = step[i, STEP_SATURATED]
        for r in range(4):
            values[i, V_THRUST + r] = step[i, STEP_THRUST + r]
            values[i, V_WRENCH + r] = step[i, STEP_WRENCH + r]
    if not record:
        return faulted
    for j in range(1, kinds.shape[0]):  # the shadows' estimates (NaN once failed)
        an = unowned(answers[j])
        for i in range(n):
            if active[i]:
                failed = not math.isnan(failed_at[j, i])
                for b in range(3):
                    values[i, V_SHADOWS + 3 * (j - 1) + b] = math.nan if failed else an[i, ANS_INERTIA + b]
    if idx[I_LYAPUNOV] != 0:  # the paper's law in the control role logs its Lyapunov function (28)
        for i in range(n):
            for a in range(3):
                e3[i, a] = step[i, STEP_E + a]
        paper.paper_lyapunov(lyap_params, e3, w1, w2, true_w1, true_diag, lyap)
        for i in range(n):
            if active[i]:
                values[i, V_LYAP] = lyap[i]
    return faulted


# ---------------------------------------------------------------------------- one flight
@kernel
def suspect(qpos, qvel, warn, idx, lim, ref_pos):
    """The conservative part of the divergence test at a period's end (sim/flight.py): True
    when the exact test (sim/monitor.py) must judge. ``warn``: MjData.warning.number."""
    if warn[W_BADQACC] > 0 or warn[W_BADCTRL] > 0:
        return True
    q0, v0 = idx[I_Q0], idx[I_V0]
    for a in range(7):
        if not math.isfinite(qpos[q0 + a]) or abs(qpos[q0 + a]) > 1e300:
            return True
    for a in range(6):
        if not math.isfinite(qvel[v0 + a]) or abs(qvel[v0 + a]) > 1e300:
            return True
    ex, ey, ez = ref_pos[0] - qpos[q0], ref_pos[1] - qpos[q0 + 1], ref_pos[2] - qpos[q0 + 2]
    if not (math.sqrt(ex * ex + ey * ey + ez * ez) <= lim[L_MAX_ERR]):
        return True
    p, q, r = qvel[v0 + 3], qvel[v0 + 4], qvel[v0 + 5]
    if not (math.sqrt(p * p + q * q + r * r) <= lim[L_MAX_RATE]):
        return True
    x, y = qpos[q0 + 4], qpos[q0 + 5]
    return not (1.0 - 2.0 * (x * x + y * y) >= lim[L_COS_TILT])


@kernel
def suspects_batch(qpos, qvel, warn, idx, lim, ref_pos, active, out):
    """:func:`suspect` for every active flight of a batch (row i of qpos, qvel, warn (the
    warning numbers), ref_pos (N, 3)) into ``out`` (N,) bool; returns how many are suspect. The
    batch's pre-check, in place of numpy's temporaries each period (sim/monitor.py judges them)."""
    # Borrowed views (jit.unowned): each flight's row views below then count no references.
    qpos, qvel, warn, idx, lim, ref_pos = unowned(qpos), unowned(qvel), unowned(warn), unowned(idx), unowned(lim), unowned(ref_pos)
    active, out = unowned(active), unowned(out)
    count = 0
    for i in range(qpos.shape[0]):
        flag = active[i] and suspect(qpos[i], qvel[i], warn[i], idx, lim, ref_pos[i])
        out[i] = flag
        if flag:
            count += 1
    return count


@kernel
def fly_periods(k0, nper, nstep, h, times, refs, fa, maddr, daddr, qpos, qvel, act, ctrl, xfrc, sensordata, warn, idx,
                lim, law_state, law_params, step, sens_args, truth, meas, wind_args, wind, delay_buf, delay_head, kinds,
                est_states, est_params, answers, sig, active, failed_at, failed_values, values, true_values,
                lyap_params, scratch, stats, fault, gate_state, gate_params, log, log_rows, col_src):
    """Fly one flight (N = 1 rows; ``qpos``… the MjData's own 1-D views) for up to ``nper``
    control periods from update ``k0``: each period's update, its log row every
    ``idx[I_DECIMATION]``-th update, ``nstep`` physics steps, the pre-check. ``times`` (nper + 1,)
    and ``refs`` (nper + 1, 10): the clock and the reference at each period's start, sampled by
    Python at the clock MuJoCo will show (time += h per step; checked here). Returns (periods
    flown, status): OK, SUSPECT (after the last period flown), BAD_ESTIMATE / BAD_COMMAND (at
    the period after those flown, before anything was written), CLOCK (the clock is not the
    sampled one)."""
    # Borrowed views for the block (jit.unowned): the period update's calls then count no references.
    times, refs, qpos, qvel, act, ctrl = unowned(times), unowned(refs), unowned(qpos), unowned(qvel), unowned(act), unowned(ctrl)
    xfrc, sensordata, warn, idx, lim = unowned(xfrc), unowned(sensordata), unowned(warn), unowned(idx), unowned(lim)
    law_state, law_params, step, sens_args = unowned(law_state), unowned(law_params), unowned(step), unowned(sens_args)
    truth, meas, wind_args, wind = unowned(truth), unowned(meas), unowned(wind_args), unowned(wind)
    delay_buf, delay_head, kinds, sig, active = unowned(delay_buf), unowned(delay_head), unowned(kinds), unowned(sig), unowned(active)
    failed_at, failed_values, values, true_values = unowned(failed_at), unowned(failed_values), unowned(values), unowned(true_values)
    lyap_params, scratch, stats, fault = unowned(lyap_params), unowned(scratch), unowned(stats), unowned(fault)
    gate_state, gate_params, log, log_rows, col_src = unowned(gate_state), unowned(gate_params), unowned(log), unowned(log_rows), unowned(col_src)
    t = np.empty(1)
    t[0] = times[0]
    tk = times[0]
    q2, v2 = qpos.reshape(1, qpos.shape[0]), qvel.reshape(1, qvel.shape[0])
    a2, c2 = act.reshape(1, act.shape[0]), ctrl.reshape(1, ctrl.shape[0])
    x3, s2 = xfrc.reshape(1, xfrc.shape[0], xfrc.shape[1]), sensordata.reshape(1, sensordata.shape[0])
    decimation = idx[I_DECIMATION]
    width = col_src.shape[0]
    for p in range(nper):
        if tk != times[p]:
            return p, CLOCK
        t[0] = tk
        k = k0 + p
        record = k % decimation == 0
        status = period(k, record, t, q2, v2, a2, c2, x3, s2, idx, lim, refs[p:p + 1], law_state, law_params, step,
                        sens_args, truth, meas, wind_args, wind, delay_buf, delay_head, kinds, est_states, est_params,
                        answers, sig, active, failed_at, failed_values, values, true_values, lyap_params, scratch, stats,
                        fault, gate_state, gate_params)
        if status != OK:
            return p, status
        if record:
            row = log_rows[0]
            for c in range(width):
                log[row, c] = values[0, col_src[c]]
            log_rows[0] = row + 1
        step_engine(fa, maddr, daddr, nstep)
        for _ in range(nstep):
            tk = tk + h
        if suspect(qpos, qvel, warn, idx, lim, refs[p + 1]):
            return p + 1, SUSPECT
    return nper, OK


@kernel
def period_starts(t0, periods, steps, h, out):
    """The clock at each period's start, ``out[0..periods]`` (the last: the end), as MuJoCo
    advances it: time += h per physics step."""
    t = t0
    for p in range(periods + 1):
        out[p] = t
        for _ in range(steps):
            t = t + h
