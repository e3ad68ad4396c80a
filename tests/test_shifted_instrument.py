"""The IV's shifted instrument (instrument_shift_periods, estimators/iv.py) against oracles.

- A batch IV computed here in numpy from the raw signals (its own window sums, its own shifted
  rate increments, its own solve) equals the recursive estimator to rounding: the kernel forms
  the instrument the docstring says, and the recursion is the batch IV with the prior.
- Under white gyro noise it is unbiased where least squares is not, and its error is below the
  earlier-window instrument's on the same data (the instrument is more strongly correlated with
  the regressor: the same window, one sample earlier).
- The interpreted kernels (NUMBA_DISABLE_JIT) give the compiled numbers.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from estimator_oracles import NOMINAL, TRUE_DIAG, interpreted_json, run_batch, simulate, tensor
from quadadapt.estimators.iv import IVEstimator
from quadadapt.estimators.rls import RLSEstimator


@functools.lru_cache(maxsize=None)
def noisy_data():
    """Four 80 s flights at 200 Hz, 0.02 rad/s white gyro noise: LS ends about 25 % low."""
    return simulate(tensor(), dt_s=0.005, duration_s=80.0, n_flights=4, seed=6, gyro_noise_rad_s=0.02, substeps=2)


def _batch_shifted_iv(data, flight: int, periods: int, shift: int, prior_rel_std: float = 0.5,
                      row_std_nm: float = 1e-3) -> np.ndarray:
    """The batch IV with the prior, from first principles: windows of ``periods`` samples,
    φ·θ = y per axis (Δν/T, trapezoid ∫ products/T, ∫τ/T with the torque held), the instrument
    the same rows with Δν taken ``shift`` samples earlier at both ends; the first window (no
    earlier start sample) is left out. θ̃ = (I + Σ z̃ φ̃ᵀ)⁻¹ (θ̃0 + Σ z̃ ỹ) in scaled units."""
    nu = data.nu_meas[:, flight]
    tau = data.tau_cmd[:, flight]
    dt = data.dt_s
    sigma = prior_rel_std * NOMINAL
    a_mat = np.eye(3)
    b_vec = NOMINAL / sigma
    k_end = periods
    first = True
    while k_end < nu.shape[0]:
        k0 = k_end - periods
        span = periods * dt
        dnu = (nu[k_end] - nu[k0]) / span
        seg = nu[k0:k_end + 1]
        prod = lambda i, j: np.sum(0.5 * dt * (seg[:-1, i] * seg[:-1, j] + seg[1:, i] * seg[1:, j])) / span  # noqa: E731
        qr, pr, pq = prod(1, 2), prod(0, 2), prod(0, 1)
        y = tau[k0:k_end].sum(axis=0) * dt / span

        def rows(d):
            return np.array([[d[0], -qr, qr], [pr, d[1], -pr], [-pq, pq, d[2]]])

        if not first:
            phi = rows(dnu)
            z = rows((nu[k_end - shift] - nu[k0 - shift]) / span)
            phi_s, z_s, y_s = phi * sigma / row_std_nm, z * sigma / row_std_nm, y / row_std_nm
            a_mat += z_s.T @ phi_s
            b_vec += z_s.T @ y_s
        first = False
        k_end += periods
    return np.linalg.solve(a_mat, b_vec) * sigma


@pytest.mark.parametrize("shift", [1, 3])
def test_the_recursive_shifted_iv_is_the_batch_iv_computed_from_the_raw_signals(shift):
    data = simulate(tensor(), dt_s=0.005, duration_s=6.0, n_flights=2, seed=3, gyro_noise_rad_s=0.01)
    est = IVEstimator(window_s=0.05, instrument_shift_periods=shift)
    run_batch(est, data)
    for flight in range(2):
        oracle = _batch_shifted_iv(data, flight, periods=10, shift=shift)
        np.testing.assert_allclose(est.theta_rows[flight, :3], oracle, rtol=1e-9)


def test_shifted_instrument_is_unbiased_under_gyro_noise_and_beats_the_earlier_window():
    data = noisy_data()
    every = 4000  # 20 s
    errors = {}
    for name, est in (("ls", RLSEstimator(window_s=0.05)), ("iv-window", IVEstimator(window_s=0.05)),
                      ("iv-shift", IVEstimator(window_s=0.05, instrument_shift_periods=1))):
        _, hist = run_batch(est, data, record_every=every)
        errors[name] = np.abs(hist / TRUE_DIAG - 1).mean(axis=(1, 2))  # at 20, 40, 60, 80 s
    print({k: np.round(100 * v, 3) for k, v in errors.items()})
    assert errors["ls"][-1] > 0.2  # attenuated: about 25 % low, however long
    shifted = errors["iv-shift"]
    assert shifted[-1] < 0.01 and shifted[-1] < 0.6 * shifted[0]  # falls with the data, ends within 1 %
    assert shifted[-1] < 0.7 * errors["iv-window"][-1]


def test_a_shift_needs_no_window_of_two_periods_and_is_refused_below_zero():
    with pytest.raises(ValueError, match="instrument_shift_periods"):
        IVEstimator(instrument_shift_periods=-1)
    # With the shift a window of one period has an instrument (the sample before each end).
    data = simulate(tensor(), dt_s=0.005, duration_s=2.0, n_flights=1, seed=1)
    est = IVEstimator(window_s=0.005, instrument_shift_periods=1)
    run_batch(est, data)
    assert np.all(np.isfinite(est.theta_rows))


def test_restarting_the_regression_drops_the_shifted_samples_from_before_the_hole():
    """After restart_regression (a hole in a replayed log) the first window has no shifted start:
    the estimate is that of the second segment alone, fed after the first (no point pairs a
    sample before the hole with one after it)."""
    from estimator_oracles import reset_batch

    data = simulate(tensor(), dt_s=0.005, duration_s=3.0, n_flights=1, seed=2, gyro_noise_rad_s=0.01)
    half = data.n_periods // 2
    est = IVEstimator(window_s=0.05, instrument_shift_periods=2)
    reset_batch(est, 1)
    for k in range(half):
        est.update(data.signals(k), data.dt_s)
    theta_half = est.theta_rows.copy()
    est.restart_regression()
    est.update(data.signals(half + 7), data.dt_s)  # a jump: the samples between are missing
    assert np.array_equal(est.theta_rows, theta_half)
    for k in range(half + 8, data.n_periods):
        est.update(data.signals(k), data.dt_s)
    assert not np.array_equal(est.theta_rows, theta_half)  # the second segment's windows came in
    assert np.all(np.abs(est.theta_rows[0, :3] / TRUE_DIAG - 1) < 0.2)


_INTERPRETED = """
import json, sys
sys.path.insert(0, "tests")
from estimator_oracles import simulate, tensor, run_batch
from quadadapt import jit
from quadadapt.estimators.iv import IVEstimator
assert not jit.ENABLED
data = simulate(tensor(), dt_s=0.005, duration_s=1.0, n_flights=2, seed=4, gyro_noise_rad_s=0.01, tau_motor_s=0.02)
est = IVEstimator(window_s=0.03, instrument_shift_periods=2, com=True, ci_hac=True, cusum_threshold=4.0, tau_motor_s=0.02)
run_batch(est, data)
print(json.dumps(est.state.tolist()))
"""


def test_the_interpreted_kernels_give_the_compiled_numbers():
    interpreted = np.asarray(interpreted_json(_INTERPRETED))
    data = simulate(tensor(), dt_s=0.005, duration_s=1.0, n_flights=2, seed=4, gyro_noise_rad_s=0.01, tau_motor_s=0.02)
    est = IVEstimator(window_s=0.03, instrument_shift_periods=2, com=True, ci_hac=True, cusum_threshold=4.0,
                      tau_motor_s=0.02)
    run_batch(est, data)
    scale = np.maximum(np.abs(interpreted), 1e-300)
    assert np.max(np.abs(est.state - interpreted) / scale) < 1e-12
