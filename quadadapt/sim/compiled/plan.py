"""What the compiled driver (:mod:`.driver`) reads, built once per flight from the flight's own
stage objects: their state and parameter arrays are passed as they are (the kernels update
them in place), so after a block the Python objects hold the compiled path's state and the
same :class:`~quadadapt.sim.flight.FlightResult` code reads them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadadapt.control.law import STEP_WIDTH
from quadadapt.estimators.base import SIG_WIDTH, KernelEstimator
from quadadapt.estimators.gate import G_WIDTH, GP_WIDTH
from quadadapt.estimators.guard import unguarded
from quadadapt.disturbances.wind import WindBatch
from quadadapt.estimators.paper import PaperLaw
from quadadapt.plant.vehicle import BODY
from quadadapt.sensors.base import PlantTruth
from quadadapt.sensors.stage import RealisticSensors
from quadadapt.sim.compiled import driver as D


def kernel_estimator(est: Any) -> bool:
    """A built-in stage-form estimator whose arithmetic is all in its kernels: exactly one of
    the built-in classes (a subclass may override what the kernels do), not patched."""
    from quadadapt.estimators.paper import PaperLaw
    from quadadapt.estimators.zoo import ZOO
    e = unguarded(est)
    builtin = type(e) is PaperLaw or type(e) in ZOO.values()
    return builtin and isinstance(e, KernelEstimator) and e.KIND != 0 and not {"update", "reset"} & set(vars(e))


def typed_list(arrays: list[np.ndarray]):
    """A numba typed List of float64 2-D arrays (a plain list when kernels run interpreted)."""
    from quadadapt.jit import ENABLED
    if not ENABLED:
        return list(arrays)
    from numba.typed import List
    out = List()
    for a in arrays:
        # A parameter row broadcast for one flight is read-only; the kernels never write it.
        out.append(a if a.flags.writeable else a.copy())
    return out


@dataclass
class Plan:
    """Every argument of :func:`.driver.period` / :func:`.driver.fly_periods` but the block's."""

    idx: np.ndarray
    lim: np.ndarray
    law_state: np.ndarray
    law_params: np.ndarray
    step: np.ndarray
    sens_args: tuple
    truth: np.ndarray
    meas: np.ndarray
    wind_args: tuple
    wind: np.ndarray
    delay_buf: np.ndarray
    delay_head: np.ndarray
    kinds: np.ndarray
    est_states: Any
    est_params: Any
    answers: Any
    sig: np.ndarray
    active: np.ndarray
    failed_at: np.ndarray
    failed_values: np.ndarray
    values: np.ndarray
    true_values: np.ndarray
    lyap_params: np.ndarray
    scratch: tuple
    stats: np.ndarray
    fault: np.ndarray
    col_src: np.ndarray
    streams: list
    gate_state: np.ndarray
    gate_params: np.ndarray

    def period_args(self) -> tuple:
        return (self.idx, self.lim, self.law_state, self.law_params, self.step, self.sens_args, self.truth, self.meas,
                self.wind_args, self.wind, self.delay_buf, self.delay_head, self.kinds, self.est_states,
                self.est_params, self.answers, self.sig, self.active, self.failed_at, self.failed_values, self.values,
                self.true_values, self.lyap_params, self.scratch, self.stats, self.fault, self.gate_state,
                self.gate_params)


def scratch_arrays(n: int, true_w1: np.ndarray, true_diag: np.ndarray) -> tuple:
    """The period update's preallocated rows: the estimates it uses (2 × (n, 3)), the commands
    and the delayed commands (2 × (n, 4)), e (n, 3), the truth the Lyapunov function is taken
    against (2 × (n, 3)), V (n,)."""
    tw1 = np.ascontiguousarray(np.broadcast_to(true_w1, (n, 3)), dtype=float)
    tdiag = np.ascontiguousarray(np.broadcast_to(true_diag, (n, 3)), dtype=float)
    return (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 3)),
            tw1.copy(), tdiag.copy(), np.zeros(n))


def value_columns(columns: dict[str, int], shadow_names: list[str]) -> np.ndarray:
    """The value-row offset of each log column (the recorder's columns, in order)."""
    from quadadapt.sim.recorder import shadow_column
    where = dict(zip(D.VALUE_NAMES, D.VALUE_OFFSETS))
    for j, name in enumerate(shadow_names):
        where[shadow_column(name)] = D.V_SHADOWS + 3 * j
    src = []
    for name, width in columns.items():
        if name not in where:
            raise KeyError(name)
        src.extend(range(where[name], where[name] + width))
    return np.array(src, dtype=np.int64)


def _identity_sensors(n: int) -> RealisticSensors:
    """A sensor stage that passes the truth: its arrays type the driver's call when a flight has
    no sensors (the driver does not call it then)."""
    s = RealisticSensors(gyro=None, accel=None, attitude="truth", mocap=None)
    z = np.zeros((n, 3))
    s.reset_flights([np.random.default_rng(0) for _ in range(n)],
                    PlantTruth(z, z, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), z, z), 0.001, 0.0)
    return s


def _calm_wind(n: int, dt_s: float) -> WindBatch:
    w = WindBatch([None] * n)
    w.reset_flights([np.random.default_rng(0) for _ in range(n)], dt_s)
    return w


def estimator_rows(est: Any) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """(KIND, state, params, answers) of a stage-form estimator (behind its guard or not)."""
    e = unguarded(est)
    params = e.param_rows if isinstance(e, PaperLaw) else e.params
    return e.KIND, e.state, params, e._ans

def build_plan(n: int, vehicle: Any, io: Any, rec: Any, scenario: Any, law: Any, control_est: Any,
               shadows: list, gate: Any = None) -> Plan:
    """The driver's arrays for n flights (one Flight, or a BatchFlight's N) from their stage
    objects: the law's, the estimators', the sensors', the wind's and the delay's own arrays
    (the kernels update them in place), and the period update's layout, limits and scratch."""
    model = vehicle.model
    idx = np.zeros(D.I_WIDTH, dtype=np.int64)
    idx[D.I_Q0], idx[D.I_V0] = vehicle.qpos_adr, vehicle.qvel_adr
    idx[D.I_ROTOR:D.I_ROTOR + 4] = [int(i) for i in vehicle.rotor_ids]
    if vehicle.rotor_act_adr is not None:
        idx[D.I_ACT:D.I_ACT + 4] = [int(i) for i in vehicle.rotor_act_adr]
        idx[D.I_HAS_ACT] = 1
    idx[D.I_BODY] = model.body(BODY).id
    idx[D.I_ACC] = int(model.sensor("imu_accel").adr[0])
    idx[D.I_DECIMATION] = scenario.controls_per_log
    sensors = None if io is None else io.sensors
    winds = None if io is None else io.winds
    idx[D.I_SENSORS], idx[D.I_WIND] = int(sensors is not None), int(winds is not None)
    delay = io.actuation if io is not None else None
    idx[D.I_DELAY] = 0 if delay is None else delay.k
    control = unguarded(control_est)
    idx[D.I_LYAPUNOV] = int(isinstance(control, PaperLaw) and "lyapunov_v" in rec.columns)
    idx[D.I_GATE] = int(gate is not None)
    sim = scenario.simulation
    lim = np.zeros(D.L_WIDTH)
    # Conservative thresholds: a flight near a limit is judged by the exact Python test.
    lim[D.L_MAX_ERR] = sim.max_position_error_m * (1.0 - 1e-12)
    lim[D.L_MAX_RATE] = sim.max_body_rate_rad_s * (1.0 - 1e-12)
    lim[D.L_COS_TILT] = math.cos(math.radians(sim.max_tilt_deg)) + 1e-9
    lim[D.L_DRAG_KT] = 0.0 if io is None else io.kt
    lim[D.L_DT] = scenario.control_dt_s
    ests = [control_est, *shadows]
    for est in ests:
        e = unguarded(est)
        if isinstance(e, PaperLaw) and e.n_flights < n:  # one shared row until the first update (as in Python)
            e._fit(np.zeros(n))
    rows = [estimator_rows(e) for e in ests]
    m = len(rows)
    stage = sensors if sensors is not None else _identity_sensors(n)
    wind_stage = winds if winds is not None else _calm_wind(n, scenario.control_dt_s)
    streams = [*(stage.streams() if sensors is not None else []), *(wind_stage.streams() if winds is not None else [])]
    true_values = np.zeros((n, 7))
    if io is not None:
        true_values[:] = np.concatenate([io.true_mass[:, None], io.true_diag, io.true_com], axis=1)
    lyap = control.param_rows if isinstance(control, PaperLaw) else np.zeros((n, 17))
    stats = np.zeros((n, D.S_WIDTH))
    stats[:, D.S_MAXT] = -math.inf
    return Plan(
        idx=idx, lim=lim, law_state=law.state, law_params=law.params, step=np.zeros((n, STEP_WIDTH)),
        sens_args=tuple(stage.kernel_args()), truth=np.zeros((n, D.T_WIDTH)), meas=np.zeros((n, D.M_WIDTH)),
        wind_args=tuple(wind_stage.kernel_args()), wind=np.zeros((n, 3)),
        delay_buf=delay.buf if delay is not None else np.zeros((n, 1, 4)),
        delay_head=delay.head if delay is not None else np.zeros(1, dtype=np.int64),
        kinds=np.array([r[0] for r in rows], dtype=np.int64), est_states=typed_list([r[1] for r in rows]),
        est_params=typed_list([r[2] for r in rows]), answers=typed_list([r[3] for r in rows]),
        sig=np.zeros((n, SIG_WIDTH)), active=np.ones(n, dtype=bool), failed_at=np.full((m, n), np.nan),
        failed_values=np.full((m, n, 3), np.nan), values=np.full((n, D.V_SHADOWS + 3 * (m - 1)), np.nan),
        true_values=true_values, lyap_params=lyap, scratch=scratch_arrays(n, rec.true_w1, rec.true_diag),
        stats=stats, fault=np.zeros(n, dtype=np.int64),
        col_src=value_columns(rec.columns, [e.name for e in shadows]), streams=streams,
        gate_state=gate.state if gate is not None else np.zeros((n, G_WIDTH)),
        gate_params=gate.params if gate is not None else np.zeros((n, GP_WIDTH)))
