"""The CoM option of RLS/IV and the calibrated (HAC) interval, against oracles.

Oracle data: a known rigid body about its CoM, I·ν̇ + ν × (I·ν) = τ + (−r) × (0, 0, T), integrated
with RK4 in numpy (N flights side by side), the collective thrust T and the torque held over each
control period. The estimator is told the torque with an error of known law: white per period
(the window form's points are then independent) or AR(1) between windows (piecewise constant over
each window, correlation ρ from one window to the next). Everything random comes from seeded
Generators. The rates are exact, so least squares is unbiased and the textbook interval is exact
under white errors: its coverage over 200 seeded flights must lie in [0.93, 0.97].
"""

from __future__ import annotations

import numpy as np
import pytest

from estimator_oracles import interpreted_json, rk4_diag
from quadadapt.estimators.base import RateSignals, w1_from_inertia
from quadadapt.estimators.iv import IVEstimator
from quadadapt.estimators.rls import RLSEstimator

TRUE_DIAG = np.array([0.0080, 0.0075, 0.0140])  # kg·m²
START = np.array([0.0069, 0.0069, 0.0129])  # the starting guess
COM_M = np.array([0.010, -0.006])  # rx, ry: the CoM 1 cm forward, 6 mm to the right
DT_S = 0.005
WINDOW_PERIODS = 10  # the estimators' default window_s = 0.05 s at DT_S
_FREQ_HZ = np.array([[0.7, 1.9], [0.9, 2.3], [0.5, 1.3]])


def simulate(n: int, duration_s: float, seed: int, com_m=COM_M, noise_nm: float = 0.0, ar1: float | None = None,
             substeps: int = 4):
    """(nu (K, N, 3) rad/s, tau told (K, N, 3) N·m, thrust (K, N) N) of N open-loop flights.

    noise_nm: std of the told torque's error. ar1 None: white per period; a number ρ: one value
    per window of WINDOW_PERIODS periods, AR(1) from window to window with correlation ρ and the
    stationary std noise_nm."""
    rng = np.random.default_rng(seed)
    k_total = int(round(duration_s / DT_S))
    phase = rng.uniform(0, 2 * np.pi, size=(n, 3, 2))
    t_phase = rng.uniform(0, 2 * np.pi, size=(n, 2))
    nu = rng.normal(0.0, 0.3, size=(n, 3))
    w2pi = 2 * np.pi * _FREQ_HZ
    out_nu, out_tau, out_t = np.empty((k_total, n, 3)), np.empty((k_total, n, 3)), np.empty((k_total, n))
    err = np.zeros((n, 3))
    h = DT_S / substeps
    rx, ry = float(com_m[0]), float(com_m[1])
    for k in range(k_total):
        t = k * DT_S
        cmd = 0.01 * np.sin(w2pi[None] * t + phase).sum(axis=2) - 0.01 * nu
        thrust = 3.0 + 1.2 * np.sin(2 * np.pi * 0.8 * t + t_phase[:, 0]) + 0.6 * np.sin(2 * np.pi * 2.1 * t + t_phase[:, 1])
        if noise_nm:
            if ar1 is None:
                err = noise_nm * rng.standard_normal((n, 3))
            elif k % WINDOW_PERIODS == 0:
                fresh = noise_nm * rng.standard_normal((n, 3))
                err = fresh if k == 0 else ar1 * err + np.sqrt(1.0 - ar1 * ar1) * fresh
        out_nu[k], out_tau[k], out_t[k] = nu, cmd + err, thrust
        ext = cmd.copy()
        ext[:, 0] += -ry * thrust  # (−r) × (0, 0, T)
        ext[:, 1] += rx * thrust
        for _ in range(substeps):
            nu = rk4_diag(TRUE_DIAG, nu, ext, h)
    return out_nu, out_tau, out_t


def fly(est, data) -> None:
    """Feed N flights as (N,) components (the batch path: the same kernels as one flight)."""
    nu, tau, thrust = data
    n = nu.shape[1]
    start = tuple(np.full(n, v) for v in START)
    est.reset(w1_from_inertia(*start), start)
    zero = np.zeros(n)
    zeros = (zero, zero, zero)
    sat = np.zeros(n, dtype=bool)
    for k in range(nu.shape[0]):
        v = (nu[k, :, 0], nu[k, :, 1], nu[k, :, 2])
        est.update(RateSignals(k * DT_S, v, zeros, zeros, v, zeros, zeros,
                               (tau[k, :, 0], tau[k, :, 1], tau[k, :, 2]), sat, thrust[k]), DT_S)


def coverage(est, com: bool) -> float:
    """Share of (flight, parameter) pairs whose 95 % interval holds the truth: Ix, Iy, Iz (and
    rx, ry with the CoM)."""
    inertia, ci = np.column_stack(est.inertia_kg_m2), np.column_stack(est.ci95_kg_m2())
    hits = [np.abs(inertia - TRUE_DIAG) <= ci]
    if com:
        r, rci = np.column_stack(est.com_m())[:, :2], np.column_stack(est.com_ci95_m())[:, :2]
        hits.append(np.abs(r - COM_M) <= rci)
    return float(np.concatenate(hits, axis=1).mean())


# ---------------------------------------------------------------------------- the CoM option
@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator])
def test_com_recovered_exactly_without_noise(cls):
    """Noise-free data with the CoM 1 cm off: with ``com`` the inertia and (rx, ry) come back to
    the quadrature's accuracy; without it the thrust-proportional torque biases the inertia."""
    data = simulate(4, 4.0, seed=3)
    est = cls(com=True)
    fly(est, data)
    rel = np.abs(np.column_stack(est.inertia_kg_m2) / TRUE_DIAG - 1)
    r = np.column_stack(est.com_m())
    assert rel.max() < 2e-4
    assert np.abs(r[:, :2] - COM_M).max() < 2e-5  # 0.02 mm
    assert np.isnan(r[:, 2]).all()  # rz: not observable from thrust
    plain = cls()
    fly(plain, data)
    assert np.abs(np.column_stack(plain.inertia_kg_m2) / TRUE_DIAG - 1).max() > 10 * rel.max()
    assert plain.com_m() is None


def test_com_rls_equals_batch_least_squares():
    """RLS with the CoM is the batch minimiser of |θ̃ − θ̃0|² + Σ (y − φᵀθ̃)²/σ_y² (scaled units),
    built here from the regression's own points (TorqueRegression with the CoM)."""
    from quadadapt.estimators.regression import TorqueRegression, prior_scale, prior_scale_com, PMAX

    nu, tau, thrust = simulate(1, 2.0, seed=5, noise_nm=1e-3)
    reg = TorqueRegression(form="window", window_s=0.05, com=True)
    reg.reset(1)
    rows, ys = [], []
    for k in range(nu.shape[0]):
        pt = reg.update(nu[k], tau[k], DT_S, thrust[k])
        if pt is not None:
            rows.append(pt.phi[0])
            ys.append(pt.y[0])
    phi, y = np.concatenate(rows), np.concatenate(ys)
    assert phi.shape[1] == 5
    scale = np.empty(PMAX)
    prior_scale(START, 0.5, 0.1, 0.02, False, False, scale)
    prior_scale_com(scale, False, False, 0.02)
    s, row_std = scale[:5], 1e-3
    a = phi * s / row_std
    theta0 = np.r_[START, 0.0, 0.0] / s
    lhs = np.eye(5) + a.T @ a
    batch = np.linalg.solve(lhs, theta0 + a.T @ (y / row_std)) * s
    est = RLSEstimator(com=True)
    fly(est, (nu, tau, thrust))
    np.testing.assert_allclose(est.theta_rows[0], batch, rtol=1e-9, atol=1e-12)


def test_com_with_products_and_bias_refused():
    with pytest.raises(ValueError, match="11 parameters"):
        RLSEstimator(com=True, products=True, bias=True)
    assert RLSEstimator(com=True, products=True).layout.names == ("Ix", "Iy", "Iz", "Ixy", "Ixz", "Iyz", "rx", "ry")
    assert RLSEstimator(com=True, bias=True).layout.names == ("Ix", "Iy", "Iz", "bx", "by", "bz", "rx", "ry")


def test_com_options_leave_the_default_numbers_alone():
    """com=False, ci_hac=False is today's estimator: the same answers bit for bit as the
    estimator built without the keywords (the thrust column is read but unused)."""
    data = simulate(3, 1.0, seed=7, noise_nm=1e-3)
    a, b = RLSEstimator(), RLSEstimator(com=False, ci_hac=False)
    fly(a, data)
    nu, tau, thrust = data
    fly(b, (nu, tau, thrust * 0.0 + 123.0))
    assert np.array_equal(a._ans, b._ans, equal_nan=True)


# ---------------------------------------------------------------------------- intervals
@pytest.fixture(scope="module")
def white():
    return simulate(200, 5.0, seed=11, noise_nm=3e-3)


@pytest.fixture(scope="module")
def ar1():
    return simulate(200, 5.0, seed=12, noise_nm=3e-3, ar1=0.6)


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator])
@pytest.mark.parametrize("hac", [False, True])
def test_coverage_white_noise(white, cls, hac):
    """White errors of known density: both intervals are calibrated, 200 flights × 5 parameters
    (measured: RLS 0.952 old, 0.948 HAC; IV 0.938, 0.943)."""
    est = cls(com=True, ci_hac=hac)
    fly(est, white)
    print(f"\nwhite noise, {cls.name}, ci_hac={hac}: coverage {coverage(est, True):.3f}")
    assert 0.93 <= coverage(est, True) <= 0.97


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator])
def test_coverage_ar1_noise(ar1, cls):
    """AR(1) errors between windows (ρ = 0.6, a long-run variance factor (1 + ρ)/(1 − ρ) = 4 on a
    slow regressor): the old interval is far too narrow, the HAC one covers."""
    old, new = cls(com=True), cls(com=True, ci_hac=True)
    fly(old, ar1)
    fly(new, ar1)
    print(f"\nAR(1) noise, {cls.name}: coverage old {coverage(old, True):.3f}, ci_hac {coverage(new, True):.3f}")
    assert coverage(old, True) < 0.90  # measured: RLS 0.713, IV 0.859 (its MA(1) lag term helps a little)
    assert 0.93 <= coverage(new, True) <= 0.97


@pytest.fixture(scope="module")
def short_flights():
    return {d: simulate(300, d, seed=21, noise_nm=3e-3) for d in (0.5, 1.0)}


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator])
def test_ci_hac_holds_on_short_flights(short_flights, cls):
    """0.5 s and 1 s flights (10 and 20 windows), white errors: the fitted residuals' lag-1
    autocovariance is biased low by the fit (−s²·tr(P·H) per axis), which ci_hac adds back.
    Measured over these 300 flights × 5 parameters: 0.5 s RLS 0.921, IV 0.939; 1 s 0.933, 0.941
    (the inertia axes alone before the correction: 0.866, 0.900; 0.918, 0.923). On 10 windows
    the normal quantile itself is short (Student's t at 8 dof is 2.3, not 1.96)."""
    for duration, floor in ((0.5, 0.90), (1.0, 0.92)):
        est = cls(com=True, ci_hac=True)
        fly(est, short_flights[duration])
        print(f"\n{cls.name}, {duration} s: coverage {coverage(est, True):.3f}")
        assert floor <= coverage(est, True) <= 0.97


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator])
def test_ci_hac_prior_term_is_its_posterior_mean_square(cls):
    """With ci_hac the prior's term of the sandwich is w·diag((θ̃ − θ̃0)² + P_jj) (scaled units),
    not w·I: a prior that is exactly right (here the CoM at 0) no longer widens every interval
    it correlates with. Checked against the sandwich rebuilt from the estimator's own P, θ, θ0
    and σ, and against the data-only sandwich (the prior's weight set to 0); without ci_hac the
    term stays w·I."""
    from quadadapt.estimators import rls as m

    data = simulate(4, 0.6, seed=3, com_m=(0.0, 0.0), noise_nm=3e-3)  # 12 windows: the prior still matters
    for hac in (True, False):
        est = cls(com=True, ci_hac=hac)
        fly(est, data)
        p = est.layout.n
        full = est.covariance_rows()
        data_only = est.state.copy()
        data_only[:, m.R_PRIOR_W2] = 0.0
        no_prior = np.zeros((est.n_flights, m.PMAX, m.PMAX))
        type(est).covariance_kernel(data_only, est.params, no_prior)
        for i in range(est.n_flights):
            st = est.state[i]
            big_p = st[m.R_P:m.R_P + m.PP].reshape(m.PMAX, m.PMAX)[:p, :p]
            sigma = st[m.R_SCALE:m.R_SCALE + p]
            d = (st[m.R_THETA:m.R_THETA + p] - st[m.R_THETA0:m.R_THETA0 + p]) / sigma
            term = d * d + np.clip(np.diag(big_p), 0.0, None) if hac else np.ones(p)
            def prior(t: np.ndarray) -> np.ndarray:
                return np.diag(sigma) @ big_p @ (st[m.R_PRIOR_W2] * np.diag(t)) @ big_p.T @ np.diag(sigma)

            assert np.allclose(full[i], no_prior[i, :p, :p] + prior(term), rtol=1e-10, atol=0.0)
            if hac:  # the CoM's prior is exact and the data have moved every estimate less than σ
                assert np.all(term < 1.0)
                assert np.all(np.diag(full[i]) < np.diag(no_prior[i, :p, :p] + prior(np.ones(p))))


# ---------------------------------------------------------------------------- the schema
def _zoo(**entry):
    import yaml
    from pathlib import Path

    import quadadapt
    from quadadapt.config.schema import parse_scenario

    raw = yaml.safe_load((Path(quadadapt.__file__).parent.parent / "scenarios" / "zoo-com-offset.yaml").read_text())
    raw["estimators"] = [{"type": "rls", "torque": "lagged", **entry}]
    return parse_scenario(raw)


def test_schema_com_and_ci_hac():
    from quadadapt.config.build import _zoo_estimator
    from quadadapt.errors import ScenarioError

    sc = _zoo(com=True, ci_hac=True)
    est = _zoo_estimator(sc.estimators[0], sc)
    assert est.com and est.ci_hac and est.layout.names[-2:] == ("rx", "ry")
    assert _zoo().estimators[0].com is False  # the default is the constructor's (config/fields.py declared)
    with pytest.raises(ScenarioError, match=r"estimators\[0\]\.com.*11 parameters"):
        _zoo(com=True, products=True, bias=True)
    with pytest.raises(ScenarioError, match="did you mean 'com'"):
        _zoo(comm=True)


# ---------------------------------------------------------------------------- one source
_INTERPRETED = """
import json, sys
import numpy as np
sys.path.insert(0, "tests")
import test_com_and_intervals as t
from quadadapt import jit
assert not jit.ENABLED
data = t.simulate(2, 0.6, seed=21, noise_nm=2e-3, ar1=0.5)
out = {}
for name, cls in (("rls", t.RLSEstimator), ("iv", t.IVEstimator)):
    est = cls(com=True, bias=True, ci_hac=True, tau_motor_s=0.02)
    t.fly(est, data)
    out[name] = est._ans.tolist()
print(json.dumps(out))
"""


@pytest.mark.slow  # the interpreted run takes over a minute
def test_com_and_hac_kernels_interpreted_give_the_compiled_numbers():
    """NUMBA_DISABLE_JIT=1 runs the new kernel code as plain Python: the same answers (thrust
    lag, CoM columns, the HAC interval)."""
    interpreted = interpreted_json(_INTERPRETED)
    data = simulate(2, 0.6, seed=21, noise_nm=2e-3, ar1=0.5)
    for name, cls in (("rls", RLSEstimator), ("iv", IVEstimator)):
        est = cls(com=True, bias=True, ci_hac=True, tau_motor_s=0.02)
        fly(est, data)
        theirs = np.asarray(interpreted[name], dtype=float)
        assert np.isfinite(est._ans[:, 16:18]).all()
        np.testing.assert_allclose(est._ans, theirs, rtol=1e-12, atol=0.0, equal_nan=True)


# ---------------------------------------------------------------------------- the offline fit
def test_offline_fit_recovers_the_model_com():
    """A short real flight with the CoM 1 cm off: the offline fit with ``com`` finds the compiled
    model's CoM and the inertia of the fit that is told the true CoM."""
    import yaml
    from pathlib import Path

    import quadadapt
    from quadadapt import fly as fly_scenario
    from quadadapt.config.schema import parse_scenario
    from quadadapt.results import analysis

    raw = yaml.safe_load((Path(quadadapt.__file__).parent.parent / "scenarios" / "zoo-com-offset.yaml").read_text())
    raw["simulation"]["duration_s"] = 3.0
    raw["estimators"], raw["logging"]["rerun"] = [], False
    raw["controller"].pop("estimator")  # the paper's law flies it
    raw.pop("expect", None)
    result = fly_scenario(parse_scenario(raw))
    truth, nominal = result.vehicle.truth, np.array(result.scenario.vehicle.nominal.inertia_kg_m2)
    told = analysis.offline_estimate(result.log, result.vehicle.model, truth.com_m, nominal)
    fit = analysis.offline_estimate(result.log, result.vehicle.model, truth.com_m * 0.0, nominal, com=True)
    assert told.com_m is None
    assert np.abs(fit.com_m[:2] - truth.com_m[:2]).max() < 1e-5  # 0.01 mm
    assert np.isnan(fit.com_m[2])
    np.testing.assert_allclose(fit.inertia_kg_m2, told.inertia_kg_m2, rtol=2e-3)
