"""Oracle tests of the estimator zoo (pure numpy): synthetic rigid-body flights with known inertia.

Data: tests/estimator_oracles.py integrates Euler's equations with RK4 and hands the estimators
RateSignals as the flight would (rates at the start of each period, torque held over it).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from estimator_oracles import (
    NOMINAL,
    TRUE_DIAG,
    fly_closed_loop,
    interpreted_json,
    reset_batch,
    reset_single,
    run_batch,
    run_single,
    simulate,
    tensor,
)
from quadadapt.estimators.base import Estimator, w1_from_inertia
from quadadapt.estimators.composite import CompositeEstimator
from quadadapt.estimators.concurrent import ConcurrentLearningEstimator
from quadadapt.estimators.drem import DREMEstimator
from quadadapt.estimators.iv import IVEstimator
from quadadapt.estimators.regression import TorqueRegression
from quadadapt.estimators.rls import RLSEstimator
from quadadapt.estimators.robust import (
    dead_zone,
    dead_zone_gate,
    e_modification,
    is_consistent_inertia,
    project_inertia,
    sigma_modification,
)
from quadadapt.estimators.zoo import ZOO, make_estimator
from quadadapt.plant.vehicle import VehicleParams

PRODUCTS = (4e-4, -3e-4, 2e-4)  # ≈ 5 % of Ix, the perturbation
BIAS_NM = (0.004, -0.003, 0.002)


def rel_err(est_diag, true=TRUE_DIAG) -> np.ndarray:
    return np.abs(np.asarray(est_diag) / true - 1.0)


@functools.lru_cache(maxsize=None)
def clean_data():
    """Two noise-free exciting flights, 20 s at 200 Hz."""
    return simulate(tensor(), dt_s=0.005, duration_s=20.0, n_flights=2, seed=1)


# ---------------------------------------------------------------------------------------------
# RLS is batch least squares
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("form", ["window", "filter", "triangle"])
def test_rls_without_forgetting_equals_batch_least_squares(form):
    data = simulate(tensor(products=PRODUCTS), dt_s=0.005, duration_s=6.0, seed=2, bias_nm=BIAS_NM,
                    torque_report_noise_nm=1e-3)
    est = RLSEstimator(form=form, products=True, bias=True)
    final = run_batch(est, data)
    # The same regression points, built independently of the estimator.
    reg = TorqueRegression(form=form, products=True, bias=True)
    reg.reset(1)
    phis, ys = [], []
    for k in range(data.n_periods):
        sig = data.signals(k)
        pt = reg.update(np.column_stack(sig.nu_rad_s), np.column_stack(sig.tau_cmd_nm), data.dt_s)
        if pt is not None:
            phis.append(pt.phi[0])
            ys.append(pt.y[0])
    phi = np.concatenate(phis)  # (rows, p)
    y = np.concatenate(ys)
    sigma = est._scale[0]
    theta0 = est._theta0[0]
    a = phi * sigma / est.row_std_nm
    b = y / est.row_std_nm
    # argmin |θ̃ − θ̃0|² + |b − a·θ̃|² (P0 = I prior), in closed form.
    theta_s = np.linalg.solve(np.eye(a.shape[1]) + a.T @ a, theta0 / sigma + a.T @ b)
    theta_batch = theta_s * sigma
    assert np.max(np.abs(est.theta_rows[0] / theta_batch - 1.0)) < 1e-9
    assert np.max(np.abs(final[0] / theta_batch[:3] - 1.0)) < 1e-9
    # And with this much data the prior is negligible: plain LS agrees closely.
    plain, *_ = np.linalg.lstsq(phi, y, rcond=None)
    assert np.max(np.abs(theta_batch[:3] / plain[:3] - 1.0)) < 1e-4


# ---------------------------------------------------------------------------------------------
# Convergence on exciting noise-free data
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, tol",
    [
        (lambda: RLSEstimator(), 1e-4),
        (lambda: RLSEstimator(form="filter"), 1e-4),
        (lambda: IVEstimator(), 1e-4),
        (lambda: ConcurrentLearningEstimator(), 1e-4),
        (lambda: DREMEstimator(), 1e-4),
    ],
    ids=["rls", "rls-filter", "iv", "concurrent", "drem"],
)
def test_regression_estimators_converge_on_clean_data(make, tol):
    final = run_batch(make(), clean_data())
    assert np.all(rel_err(final) < tol), final / TRUE_DIAG - 1


def test_composite_converges_in_closed_loop_and_beats_the_tracking_law_alone():
    # The composite in the control role of an ideal rate loop (τ = −Ŵ2·s), 12 s at 250 Hz.
    composite = fly_closed_loop(CompositeEstimator(gamma1=1.0, gamma2=1e-3), tensor(), dt_s=0.004, duration_s=12.0)
    tracking = fly_closed_loop(
        CompositeEstimator(gamma1=1.0, gamma2=1e-3, pe_rate_1_s=0.0, pe_rate_w1_1_s=0.0),
        tensor(), dt_s=0.004, duration_s=12.0,
    )
    err_c, err_t = rel_err(composite[-1]), rel_err(tracking[-1])
    # The tracking part carries an O(dt) discretisation bias (held torque, moving ν̇2d); the
    # prediction-error term pulls the estimate to the truth against it.
    assert np.all(err_c < 5e-3), err_c
    assert np.max(err_c) < np.max(err_t)
    pe_only = fly_closed_loop(CompositeEstimator(gamma1=0.0, gamma2=0.0), tensor(), dt_s=0.004, duration_s=12.0)
    assert np.all(rel_err(pe_only[-1]) < 1e-4)


@pytest.mark.parametrize("name", ["rls", "iv", "concurrent", "drem"])
def test_regression_estimators_converge_in_the_control_role(name):
    # Their estimates feed τ = −Ŵ2·s from the start (13–8 % off), 4 s at 250 Hz.
    hist = fly_closed_loop(ZOO[name](), tensor(), dt_s=0.004, duration_s=4.0)
    assert np.all(rel_err(hist[-1]) < 2e-5), hist[-1] / TRUE_DIAG - 1


# ---------------------------------------------------------------------------------------------
# Options: torque bias, full tensor, rotor lag
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def bias_data():
    return simulate(tensor(), dt_s=0.005, duration_s=20.0, seed=3, bias_nm=BIAS_NM)


@pytest.mark.parametrize("cls", [RLSEstimator, ConcurrentLearningEstimator, DREMEstimator])
def test_bias_term_recovers_a_constant_torque_bias(cls):
    est = cls(bias=True)
    final = run_batch(est, bias_data())
    assert np.all(rel_err(final) < 1e-3), final / TRUE_DIAG - 1
    assert np.max(np.abs(np.array(est.torque_bias_nm()).ravel() - BIAS_NM)) < 1e-5


def test_without_the_bias_term_a_bias_corrupts_the_estimate():
    final = run_batch(RLSEstimator(), bias_data())
    assert np.max(rel_err(final)) > 0.01


def test_full_tensor_recovers_the_products_of_inertia():
    data = simulate(tensor(products=PRODUCTS), dt_s=0.005, duration_s=12.0, seed=4)
    est = RLSEstimator(products=True)
    final = run_batch(est, data)
    assert np.all(rel_err(final) < 1e-4)
    assert np.max(np.abs(np.array(est.products_kg_m2()).ravel() - PRODUCTS)) < 1e-6  # 1e-4 of Ix
    drem = DREMEstimator(products=True)
    run_batch(drem, data)
    assert np.max(np.abs(np.array(drem.products_kg_m2()).ravel() - PRODUCTS)) < 1e-6
    # The diagonal-only model is biased by the products it ignores.
    assert np.max(rel_err(run_batch(RLSEstimator(), data))) > 1e-3


def test_lag_model_removes_the_bias_of_lagged_rotors():
    # Random torque steps (a broad spectrum, like a feedback loop's torque) so the lag matters;
    # with smooth open-loop sines alone its error is nearly orthogonal to ν̇ and biases little.
    data = simulate(tensor(), dt_s=0.005, duration_s=12.0, seed=5, tau_motor_s=0.03, steps_nm=0.01)
    biased = run_batch(RLSEstimator(), data)
    modelled = run_batch(RLSEstimator(tau_motor_s=0.03), data)
    print("\nlag 30 ms: error % without the lag model", np.round(100 * (biased / TRUE_DIAG - 1), 4),
          "with it", np.round(100 * (modelled / TRUE_DIAG - 1), 5))
    assert np.all(rel_err(biased) > 0.02)
    assert np.all(rel_err(modelled) < 1e-4), modelled / TRUE_DIAG - 1
    assert np.all(rel_err(run_batch(DREMEstimator(tau_motor_s=0.03), data)) < 1e-4)


# ---------------------------------------------------------------------------------------------
# Gyro noise: plain LS stalls at a biased value, IV does not
# ---------------------------------------------------------------------------------------------
def test_instrumental_variables_stay_unbiased_under_gyro_noise():
    data = simulate(tensor(), dt_s=0.01, duration_s=160.0, n_flights=4, seed=6, gyro_noise_rad_s=0.02, substeps=2)
    every = 2000  # 20 s
    _, hist_ls = run_batch(RLSEstimator(window_s=0.05), data, record_every=every)
    _, hist_iv = run_batch(IVEstimator(window_s=0.05), data, record_every=every)
    # Mean over flights and axes of |error| at 20, 40, 80, 160 s.
    idx = [0, 1, 3, 7]
    e_ls = np.abs(hist_ls[idx] / TRUE_DIAG - 1).mean(axis=(1, 2))
    e_iv = np.abs(hist_iv[idx] / TRUE_DIAG - 1).mean(axis=(1, 2))
    print("\nmean |error| at 20/40/80/160 s: LS", np.round(100 * e_ls, 3), "% IV", np.round(100 * e_iv, 3), "%")
    # LS: a bias that does not shrink with data (stalls within ±20 % of its 25 s value).
    assert e_ls[-1] > 0.02 and abs(e_ls[-1] / e_ls[0] - 1) < 0.2
    # IV: falls with data length (variance-limited, about 1/√T: ×8 data → ≈ ÷2.8), ending far
    # below the LS bias.
    assert np.all(np.diff(e_iv) < 0) and e_iv[-1] < 0.5 * e_iv[0]
    assert e_iv[-1] < 0.1 * e_ls[-1]


# ---------------------------------------------------------------------------------------------
# 95 % intervals cover the truth about 95 % of the time
# ---------------------------------------------------------------------------------------------
def test_rls_interval_covers_the_truth_95_percent_of_the_time():
    # 200 seeded flights in one batch; the torque the estimator is told carries white noise
    # (e.g. torque from measured rotor speeds), the plant gets the clean one.
    n = 200
    data = simulate(tensor(), dt_s=0.01, duration_s=10.0, n_flights=n, seed=7, torque_report_noise_nm=3e-3, substeps=2)
    est = RLSEstimator(window_s=0.05)
    final = run_batch(est, data)
    half = np.column_stack(est.ci95_kg_m2())
    inside = np.abs(final - TRUE_DIAG) <= half
    per_axis = inside.mean(axis=0)
    print("\nRLS 95 % interval coverage per axis:", per_axis, "pooled", inside.mean(),
          "median half-width %", np.round(100 * np.median(half / TRUE_DIAG, axis=0), 3))
    # Tolerance: per axis 0.89–0.99 (±2.8 binomial sd at n = 200), pooled 0.92–0.98.
    assert np.all((per_axis >= 0.89) & (per_axis <= 0.99))
    assert 0.92 <= inside.mean() <= 0.98


def test_iv_interval_covers_the_truth_under_process_torque_noise():
    # White torque disturbances act on the plant (unknown to the estimator): an errors-in-variables
    # setting in which the IV's sandwich interval is the honest one.
    n = 200
    data = simulate(tensor(), dt_s=0.01, duration_s=10.0, n_flights=n, seed=8, process_noise_nm=3e-3, substeps=2)
    est = IVEstimator(window_s=0.05)
    final = run_batch(est, data)
    half = np.column_stack(est.ci95_kg_m2())
    inside = np.abs(final - TRUE_DIAG) <= half
    per_axis = inside.mean(axis=0)
    print("\nIV 95 % interval coverage per axis:", per_axis, "pooled", inside.mean())
    assert np.all((per_axis >= 0.89) & (per_axis <= 0.99))
    assert 0.92 <= inside.mean() <= 0.98


def test_iv_interval_covers_the_truth_under_gyro_noise_where_the_ls_interval_does_not():
    # Gyro white noise: LS is biased and its interval, centred on the biased value, misses; the IV
    # interval (sandwich with the lag-1 term of the MA(1) residuals) covers.
    n = 200
    data = simulate(tensor(), dt_s=0.01, duration_s=30.0, n_flights=n, seed=11, gyro_noise_rad_s=0.005, substeps=2)
    coverage = {}
    for est in (IVEstimator(window_s=0.05), RLSEstimator(window_s=0.05)):
        final = run_batch(est, data)
        half = np.column_stack(est.ci95_kg_m2())
        coverage[est.name] = (np.abs(final - TRUE_DIAG) <= half).mean(axis=0)
    print("\ngyro noise 0.005 rad/s, 30 s: coverage per axis IV", coverage["iv"], "LS", coverage["rls"])
    assert np.all((coverage["iv"] >= 0.89) & (coverage["iv"] <= 0.99))
    assert 0.92 <= coverage["iv"].mean() <= 0.98
    assert np.all(coverage["rls"] < 0.5)


# ---------------------------------------------------------------------------------------------
# The batch axis equals N single flights
# ---------------------------------------------------------------------------------------------
BATCH_CASES = {
    "rls": lambda: RLSEstimator(products=True, bias=True, tau_motor_s=0.02),
    "rls-limits": lambda: RLSEstimator(forgetting_time_s=1.0, cov_trace_max=2.0, cov_eig_max=0.5, reset_min_eig=1e-6),
    "iv": lambda: IVEstimator(bias=True),
    "rls-com-hac": lambda: RLSEstimator(com=True, bias=True, ci_hac=True, tau_motor_s=0.02),
    "iv-com-hac": lambda: IVEstimator(com=True, products=True, ci_hac=True),
    "composite": lambda: CompositeEstimator(bias=True),
    "concurrent": lambda: ConcurrentLearningEstimator(stack_size=5, record_interval_s=0.02),
    "drem": lambda: DREMEstimator(products=True),
}


@pytest.mark.parametrize("name", sorted(BATCH_CASES))
def test_batch_axis_equals_single_flights(name):
    data = simulate(tensor(products=PRODUCTS), dt_s=0.005, duration_s=2.0, n_flights=3, seed=9,
                    gyro_noise_rad_s=0.01, bias_nm=BIAS_NM)
    batch = BATCH_CASES[name]()
    final = run_batch(batch, data)
    answers = {m: getattr(batch, m)() for m in ("ci95_kg_m2", "products_kg_m2", "torque_bias_nm")}
    w1_batch = np.column_stack(batch.w1)
    for i in range(data.n_flights):
        single = BATCH_CASES[name]()
        one = run_single(single, data, i)
        assert all(isinstance(v, float) for v in single.inertia_kg_m2)
        assert all(isinstance(v, float) for v in single.w1)
        assert np.max(np.abs(one - final[i])) < 1e-12
        assert np.max(np.abs(np.array(single.w1) - w1_batch[i])) < 1e-12
        for m, value in answers.items():
            other = getattr(single, m)()
            assert (value is None) == (other is None)
            if value is not None:
                assert np.max(np.abs(np.array(other) - np.column_stack(value)[i])) < 1e-12


# ---------------------------------------------------------------------------------------------
# RLS options behave as documented
# ---------------------------------------------------------------------------------------------
def test_rls_covariance_limits_and_resetting():
    data = clean_data()
    bounded = RLSEstimator(forgetting_time_s=0.5, cov_trace_max=1.0)
    run_batch(bounded, data)
    assert np.all(np.trace(bounded._p, axis1=1, axis2=2) <= 1.0 + 1e-12)
    capped = RLSEstimator(forgetting_time_s=0.5, cov_eig_max=0.2)
    run_batch(capped, data)
    assert np.all(np.linalg.eigvalsh(capped._p) <= 0.2 + 1e-12)
    resetting = RLSEstimator(reset_min_eig=1e-3)
    final = run_batch(resetting, data)
    assert resetting.n_resets > 0
    assert np.all(rel_err(final) < 1e-3)
    forgetting = RLSEstimator(forgetting_time_s=2.0)
    assert np.all(rel_err(run_batch(forgetting, data)) < 1e-4)


# ---------------------------------------------------------------------------------------------
# The stage form: the kernels give the numpy implementation's numbers, compiled and interpreted
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def stage_data():
    """1.5 s, two flights, gyro noise, bias, products, lagged rotors and torque steps."""
    return simulate(tensor(products=PRODUCTS), dt_s=0.005, duration_s=1.5, n_flights=2, seed=12, gyro_noise_rad_s=0.01,
                    bias_nm=BIAS_NM, tau_motor_s=0.02, steps_nm=0.005)


# Flight 1's θ (SI), ci95 (kg·m²) and the covariance resets of both flights, as the numpy
# implementation (before the stage form) computed them on stage_data(); the lagged ones with
# lag_settle_taus=0 (that implementation used every period from the first).
NUMPY_NUMBERS = {
    "rls-window": (lambda: RLSEstimator(products=True, bias=True, tau_motor_s=0.02, lag_settle_taus=0),
        [0.007466462117127221, 0.007341384805887179, 0.011323146610755322, 4.520832598401375e-05, -5.633532514873097e-06, 0.0002938625347051315, 0.004239919080953872, -0.002480336637054227, 0.0018523347149111517],
        [0.0006868199653225297, 0.0006372770080791832, 0.0022981285823276444], 0),
    "rls-filter": (lambda: RLSEstimator(form="filter", products=True, bias=True, tau_motor_s=0.02, filter_rate_1_s=35.0,
                                        lag_settle_taus=0),
        [0.007194294395233888, 0.006810173274726497, 0.01071642027927429, -6.701932480647461e-05, -0.0002725830721311414, 0.0006186068027466895, 0.004169307089036305, -0.002282049590206933, 0.0015394256942679963],
        [0.0002663137598957964, 0.000234291733541893, 0.0006412794910860216], 0),
    "rls-limits": (lambda: RLSEstimator(forgetting_time_s=1.0, cov_trace_max=2.0, cov_eig_max=0.5, reset_min_eig=1e-6),
        [0.007749194651237168, 0.007260878962770685, 0.009265786006269434],
        [0.001838355904179182, 0.0014959106947413834, 0.0029880035640992993], 0),
    "rls-reset": (lambda: RLSEstimator(reset_min_eig=1e-3, window_s=0.02),
        [0.008344543909793443, 0.0059935771631771505, 0.0002646217717160195],
        [0.004864160865238809, 0.0038236471188823765, 0.008963450911025024], 7),
    "iv": (lambda: IVEstimator(products=True, bias=True, tau_motor_s=0.02, window_s=0.03, lag_settle_taus=0),
        [0.008397656921620962, 0.007277214937874144, 0.011908331628531773, 0.00027797880797832315, -0.0006887971669495406, 0.0010977591872547079, 0.003993616530015589, -0.00226221953262812, 0.0017015655632749676],
        [0.0007258509462566632, 0.0007660446741846611, 0.0029360024397130707], 0),
    "iv-limits": (lambda: IVEstimator(instrument_delay_windows=3, window_s=0.02, forgetting_time_s=1.0, cov_trace_max=2.0,
                                      cov_eig_max=0.2, reset_min_eig=1e-6),
        [0.015482177018261132, 0.010466083673643415, 0.026835146777847013],
        [0.037300625733027, 0.009575329047151667, 0.07798558820119378], 25),
}


@pytest.mark.parametrize("name", sorted(NUMPY_NUMBERS))
def test_rls_and_iv_kernels_give_the_numpy_implementations_numbers(name):
    make, theta, ci95, resets = NUMPY_NUMBERS[name]
    est = make()
    run_batch(est, stage_data())
    # Sums run in numpy's einsum order; exp is libm's where numpy had its own (1 ulp).
    assert np.max(np.abs(est.theta_rows[1] / theta - 1.0)) < 1e-12
    assert np.max(np.abs(np.column_stack(est.ci95_kg_m2())[1] / ci95 - 1.0)) < 1e-12
    assert est.n_resets == resets


_INTERPRETED = """
import json, sys
import numpy as np
sys.path.insert(0, "tests")
import test_estimators_zoo as t
from quadadapt import jit
assert not jit.ENABLED
out = {}
for name in ("rls-limits", "iv-limits"):
    est = t.NUMPY_NUMBERS[name][0]()
    t.run_batch(est, t.stage_data())
    out[name] = [est.theta_rows.tolist(), np.column_stack(est.ci95_kg_m2()).tolist(), est._p.tolist()]
print(json.dumps(out))
"""


def test_rls_and_iv_kernels_interpreted_give_the_compiled_numbers():
    """NUMBA_DISABLE_JIT=1 runs the same kernels as plain Python (the reference path)."""
    interpreted = interpreted_json(_INTERPRETED)
    for name, (theta, ci, p_mat) in interpreted.items():
        est = NUMPY_NUMBERS[name][0]()
        run_batch(est, stage_data())
        for mine, theirs in ((est.theta_rows, theta), (np.column_stack(est.ci95_kg_m2()), ci), (est._p, p_mat)):
            theirs = np.asarray(theirs)
            assert np.max(np.abs(mine - theirs) / np.maximum(np.abs(theirs), 1e-300)) < 1e-12


def test_regression_kernel_on_constant_rates_gives_the_closed_form():
    """Constant ν and τ: Δν = 0, the trapezoid products are exact, ∫τ/T = τ (settled lag too);
    a point every round(window/dt) periods, with the head (same constant Φ) from 2 periods on."""
    from quadadapt.estimators.base import SIG_NU, SIG_TAU, SIG_WIDTH
    from quadadapt.estimators.regression import (NO_POINT, N_PRIMITIVES, PMAX, POINT, POINT_HEAD, REG_P,
                                                 REG_WIDTH, RS_SPAN, regression_params, regression_update)

    nu, tau, dt = np.array([0.3, -0.2, 0.5]), np.array([0.01, -0.02, 0.005]), 0.004
    p, q, r = nu
    phi_true = np.array([[0.0, -q * r, q * r], [p * r, 0.0, -p * r], [-p * q, p * q, 0.0]])  # ν̇ = 0
    for form, window_s, every in (("window", 0.02, 5), ("window", 0.004, 1), ("filter", 0.05, 1), ("triangle", 0.02, 5)):
        params = np.tile(regression_params(form, 1e6, window_s, 0.03, False, True, lag_settle_taus=0), (2, 1))
        assert params.shape == (2, REG_P)
        state = np.zeros((2, REG_WIDTH))
        sig = np.zeros((2, SIG_WIDTH))
        sig[:, SIG_NU:SIG_NU + 3], sig[:, SIG_TAU:SIG_TAU + 3] = nu, tau
        phi, y = np.zeros((2, 3, PMAX)), np.zeros((2, 3))
        prim, head = np.zeros((2, N_PRIMITIVES)), np.zeros((2, 3, PMAX))
        ready = np.full(2, -1, dtype=np.int64)
        active = np.array([True, False])
        answers = []
        for k in range(16):
            regression_update(state, params, sig, dt, active, phi, y, prim, head, ready)
            answers.append(int(ready[0]))
            assert ready[1] == NO_POINT
            if ready[0] != NO_POINT and form == "filter" and k > 12:  # λ = 1e6/s: settled
                break
        assert answers[0] == NO_POINT and np.all(state[1] == 0.0)  # the inactive flight never moves
        if form == "window":
            kind = POINT_HEAD if every >= 2 else POINT
            assert answers[1:] == [kind if k % every == 0 else NO_POINT for k in range(1, 16)]
            assert state[0, RS_SPAN] == pytest.approx(every * dt, rel=1e-15)
        if form == "triangle":  # the first point needs two windows
            assert answers[1:] == [POINT if k % every == 0 and k >= 2 * every else NO_POINT for k in range(1, 16)]
            assert state[0, RS_SPAN] == pytest.approx(every * dt, rel=1e-14)
        expected = np.zeros((3, PMAX))
        expected[:, :3] = phi_true
        expected[:, 3:6] = -np.eye(3)  # the bias columns: −∫1 dt / T
        assert np.max(np.abs(phi[0] - expected)) < 1e-14
        assert np.max(np.abs(y[0] - tau)) < 1e-15
        assert np.max(np.abs(prim[0, 3:9] - [p * p, q * q, r * r, q * r, p * r, p * q])) < 1e-15
        if form == "window" and every >= 2:
            assert np.max(np.abs(head[0] - expected)) < 1e-14


@pytest.mark.parametrize("form", ["window", "filter", "triangle"])
def test_the_lag_model_settles_before_the_first_point(form):
    """With the lag model no point uses a period within lag_settle_taus rotor time constants of
    the first sample (the model's state there is a guess): the first point comes one point's
    length of periods after the settling."""
    from quadadapt.estimators.base import SIG_NU, SIG_TAU, SIG_THRUST, SIG_WIDTH
    from quadadapt.estimators.regression import (NO_POINT, N_PRIMITIVES, PMAX, REG_WIDTH, regression_params,
                                                 regression_update)

    dt, tau_m, settle = 0.004, 0.03, 10.0
    params = np.tile(regression_params(form, 20.0, 0.02, tau_m, False, False, lag_settle_taus=settle), (1, 1))
    state = np.zeros((1, REG_WIDTH))
    rng = np.random.default_rng(3)
    phi, y = np.zeros((1, 3, PMAX)), np.zeros((1, 3))
    prim, head = np.zeros((1, N_PRIMITIVES)), np.zeros((1, 3, PMAX))
    ready = np.zeros(1, dtype=np.int64)
    first = None
    for k in range(200):
        sig = np.zeros((1, SIG_WIDTH))
        sig[0, SIG_NU:SIG_NU + 3] = rng.normal(0, 0.3, 3)
        sig[0, SIG_TAU:SIG_TAU + 3] = rng.normal(0, 0.01, 3)
        sig[0, SIG_THRUST] = 5.0
        regression_update(state, params, sig, dt, np.ones(1, dtype=bool), phi, y, prim, head, ready)
        if ready[0] != NO_POINT:
            first = k
            break
    settle_periods = int(np.ceil(settle * tau_m / dt - 1e-9))  # periods k = 1..settle_periods settle
    points_after = {"window": 5, "filter": 1, "triangle": 10}[form]
    assert first == settle_periods + points_after


def test_eigh_rows_gives_nan_for_a_non_finite_matrix_and_eigh_for_the_others():
    from quadadapt.estimators.regression import eigh_rows, eigvalsh_rows

    rng = np.random.default_rng(13)
    a = rng.standard_normal((4, 5, 5))
    sym = a + np.swapaxes(a, 1, 2)
    sym[2, 0, 3] = np.inf
    lam, q = eigh_rows(sym)
    assert np.all(np.isnan(lam[2])) and np.all(np.isnan(q[2]))
    ok = [0, 1, 3]
    assert np.max(np.abs(lam[ok] - np.linalg.eigvalsh(sym[ok]))) < 1e-12
    rebuilt = np.einsum("nij,nj,nkj->nik", q[ok], lam[ok], q[ok])
    assert np.max(np.abs(rebuilt - sym[ok])) < 1e-12
    values = eigvalsh_rows(sym)
    assert np.all(np.isnan(values[2])) and np.max(np.abs(values[ok] - lam[ok])) < 1e-12
    stacked = eigvalsh_rows(np.stack([sym, sym]))  # any leading shape
    assert stacked.shape == (2, 4, 5) and np.array_equal(stacked[1], values, equal_nan=True)


def test_iv_refuses_windows_of_one_period_in_one_line():
    est = IVEstimator(window_s=0.005)
    data = stage_data()
    reset_batch(est, data.n_flights)
    with pytest.raises(ValueError, match="^the IV estimator needs windows of at least two control periods$"):
        for k in range(3):
            est.update(data.signals(k), data.dt_s)


# ---------------------------------------------------------------------------------------------
# Robust modifications
# ---------------------------------------------------------------------------------------------
def test_projection_returns_consistent_inertia_and_is_the_nearest_point():
    rng = np.random.default_rng(10)
    x = rng.uniform(-0.005, 0.03, size=(400, 3))
    lo, hi = 1e-3, 0.02
    p = np.column_stack(project_inertia(x[:, 0], x[:, 1], x[:, 2], lower_kg_m2=lo, upper_kg_m2=hi))
    assert np.all(is_consistent_inertia(p[:, 0], p[:, 1], p[:, 2]))
    assert np.all((p >= lo - 1e-15) & (p <= hi + 1e-15))
    # Idempotent, and points already inside are untouched.
    again = np.column_stack(project_inertia(p[:, 0], p[:, 1], p[:, 2], lower_kg_m2=lo, upper_kg_m2=hi))
    assert np.max(np.abs(again - p)) < 1e-15
    # Nearest point of a convex set: (x − P(x))·(z − P(x)) ≤ 0 for every feasible z.
    z = rng.uniform(lo, hi, size=(4000, 3))
    z = z[is_consistent_inertia(z[:, 0], z[:, 1], z[:, 2])]
    vi = np.einsum("ij,ikj->ik", x - p, z[None, :, :] - p[:, None, :])
    assert np.max(vi) < 1e-14
    # Floats give the same answer as arrays.
    for i in range(0, 400, 40):
        one = project_inertia(*(float(v) for v in x[i]), lower_kg_m2=lo, upper_kg_m2=hi)
        assert all(isinstance(v, float) for v in one)
        assert np.max(np.abs(np.array(one) - p[i])) < 1e-15
    # Table 1's nearly flat disk breaking the triangle inequality is moved onto it.
    flat = project_inertia(0.0069, 0.0069, 0.0150)
    assert flat[0] + flat[1] >= flat[2] - 1e-15
    assert is_consistent_inertia(*flat)


def test_projection_per_axis_bounds_and_margin():
    p = project_inertia(np.array([0.001, 0.02]), np.array([0.007, 0.007]), np.array([0.013, 0.013]),
                        lower_kg_m2=(0.005, 0.005, 0.01), upper_kg_m2=(0.01, 0.01, 0.02), triangle_margin_kg_m2=1e-4)
    p = np.column_stack(p)
    assert np.all(p >= np.array([0.005, 0.005, 0.01]) - 1e-15) and np.all(p <= np.array([0.01, 0.01, 0.02]) + 1e-15)
    assert np.all(p[:, 0] + p[:, 1] >= p[:, 2] + 1e-4 - 1e-15)
    with pytest.raises(ValueError):
        project_inertia(0.01, 0.01, 0.01, lower_kg_m2=0.0)


def test_sigma_e_modification_and_dead_zone():
    theta, nominal = np.array([0.01, 0.02]), np.array([0.01, 0.01])
    assert np.allclose(sigma_modification(np.array([1.0, 1.0]), theta, nominal, 2.0), [1.0, 0.98])
    assert sigma_modification(1.0, 0.02, 0.01, 2.0) == pytest.approx(0.98)
    assert np.allclose(e_modification(np.zeros(2), theta, nominal, np.array([0.0, -3.0]), 0.5), [0.0, -0.015])
    assert dead_zone(0.05, 0.1) == 0.0 and dead_zone(-0.3, 0.1) == pytest.approx(-0.2)
    assert isinstance(dead_zone(0.5, 0.1), float)
    assert np.allclose(dead_zone(np.array([0.05, 0.3, -0.3]), 0.1), [0.0, 0.2, -0.2])
    assert np.allclose(dead_zone_gate(np.array([0.05, 0.3]), 0.1), [0.0, 1.0])
    assert dead_zone_gate(0.3, 0.1) == 1.0


# ---------------------------------------------------------------------------------------------
# The registry
# ---------------------------------------------------------------------------------------------
def _euler_rate_derivative(inertia_diag, omega, torque) -> np.ndarray:
    """ω̇ of a rigid body with principal inertia ``inertia_diag`` (body axes) from Euler's
    equations in vector form, I·ω̇ = τ − ω × (I·ω): no W1 in sight."""
    inertia = np.diag(np.asarray(inertia_diag, dtype=float))
    return np.linalg.solve(inertia, torque - np.cross(omega, inertia @ omega))


def _assert_w1_is_the_gyroscopic_term(w1, inertia_diag, seed: int = 0) -> None:
    """The paper's rate model with this W1, ω̇ = W1 ∘ (q·r, p·r, p·q) + τ/I (paper (3)), gives
    the accelerations of Euler's equations for random rates and torques."""
    rng = np.random.default_rng(seed)
    w1, inertia_diag = np.asarray(w1, dtype=float), np.asarray(inertia_diag, dtype=float)
    for _ in range(20):
        omega, torque = rng.normal(0.0, 3.0, 3), rng.normal(0.0, 0.05, 3)
        p, q, r = omega
        model = w1 * np.array([q * r, p * r, p * q]) + torque / inertia_diag
        np.testing.assert_allclose(model, _euler_rate_derivative(inertia_diag, omega, torque), rtol=1e-10, atol=1e-12)


def test_w1_from_inertia_is_the_gyroscopic_term_of_euler_equations():
    for inertia in (TRUE_DIAG, NOMINAL, (0.01, 0.02, 0.025), (0.003, 0.003, 0.006)):
        _assert_w1_is_the_gyroscopic_term(w1_from_inertia(*inertia), inertia)
    # Closed form: an axisymmetric body (Ix = Iy) has no coupling into the spin axis, and the
    # other two are equal and opposite.
    w1 = w1_from_inertia(0.004, 0.004, 0.007)
    assert w1[2] == 0.0 and w1[0] == -w1[1] == pytest.approx((0.004 - 0.007) / 0.004, rel=1e-15)


def test_registry_builds_every_estimator_with_defaults():
    assert set(ZOO) == {"rls", "iv", "composite", "concurrent", "drem"}
    data = clean_data()
    for name, cls in ZOO.items():
        est = make_estimator(name)
        assert isinstance(est, Estimator) and est.name == name and isinstance(est, cls)
        reset_single(est)
        for k in range(30):
            est.update(data.signals(k, 0), data.dt_s)
        assert all(isinstance(v, float) and v > 0 for v in est.inertia_kg_m2)
        if name != "composite":  # the composite law adapts W1 as a state of its own, not from Î
            _assert_w1_is_the_gyroscopic_term(est.w1, est.inertia_kg_m2)
        diagnostics = est.diagnostics()
        assert diagnostics and all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in diagnostics.values())
        assert diagnostics.get("regression_points", 1) > 0
        reset_batch(est, 2)
        est.update(data.signals(0), data.dt_s)
        assert all(np.shape(v) == (2,) for v in est.inertia_kg_m2)
    with pytest.raises(ValueError):
        make_estimator("kalman")
    # The starting guess of these tests is the project's nominal vehicle (not a copy of a literal).
    np.testing.assert_array_equal(NOMINAL, VehicleParams().inertia_kg_m2)
