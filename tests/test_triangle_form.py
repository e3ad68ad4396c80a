"""The regression's triangle form (estimators/regression.py) against oracles.

- Exactness: a triangle point is the mean of the m window-form points whose windows start at m
  consecutive periods (the triangle is the box convolved with itself), to 1e-12.
- Recursive = batch: RLS on the triangle form is the batch least squares of its points
  (tests/test_estimators_zoo.py, parametrised over the forms).
- Errors in variables: under white gyro noise the triangle's least squares is attenuated far
  less than the window form's (the noise in its rate column is the difference of two m-sample
  means, not of two samples), and the bias falls as the window grows.
- Coverage: with ci_hac its 95 % intervals hold the truth 0.93-0.97 of the time over 200
  seeded flights with white torque errors (the overlap's lag-1 correlation is what the
  Newey-West term covers).
- Interpreted (NUMBA_DISABLE_JIT=1) = compiled, and the batch axis = single flights.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimator_oracles import TRUE_DIAG, interpreted_json, run_batch, run_single, simulate, tensor
from quadadapt.estimators.regression import TorqueRegression
from quadadapt.estimators.rls import RLSEstimator


def _points(reg: TorqueRegression, data, first_k: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    reg.reset(1)
    out = []
    for k in range(first_k, data.n_periods):
        sig = data.signals(k)
        pt = reg.update(np.column_stack(sig.nu_rad_s), np.column_stack(sig.tau_cmd_nm), data.dt_s,
                        np.full(1, 3.0 + 0.1 * k * data.dt_s))
        if pt is not None:
            out.append((pt.phi[0], pt.y[0]))
    return out


@pytest.mark.parametrize("m", [2, 5, 8])
def test_triangle_point_is_the_mean_of_the_shifted_window_points(m):
    data = simulate(tensor(products=(4e-4, -3e-4, 2e-4)), dt_s=0.005, duration_s=0.6, n_flights=1, seed=3,
                    gyro_noise_rad_s=0.01)
    window_s = m * data.dt_s
    opts = dict(window_s=window_s, products=True, com=True)
    tri = _points(TorqueRegression("triangle", **opts), data)
    # Window regressions fed from sample s on: their windows start at period s, s + m, ...
    shifted = [_points(TorqueRegression("window", **opts), data, first_k=s) for s in range(m)]
    assert len(tri) >= 5
    for q, (phi, y) in enumerate(tri):
        boxes = [shifted[s][q] for s in range(m)]  # the boxes starting at periods q·m + s
        np.testing.assert_allclose(phi, np.mean([b[0] for b in boxes], axis=0), rtol=0, atol=1e-12 * np.abs(phi).max())
        np.testing.assert_allclose(y, np.mean([b[1] for b in boxes], axis=0), rtol=0, atol=1e-12 * np.abs(y).max())


def test_least_squares_on_the_triangle_form_is_far_less_attenuated_by_gyro_noise():
    """0.02 rad/s white gyro noise per 5 ms sample (six times a BMI088's density): the window
    form's least squares stalls about 24 % low; the triangle's is 3-4 % low with m = 10 and
    0.5 % with m = 20 (measured), and the IV is unbiased but noisier (estimators/iv.py)."""
    data = simulate(tensor(), dt_s=0.005, duration_s=40.0, n_flights=4, seed=6, gyro_noise_rad_s=0.02, substeps=2)
    err = {}
    for name, est in (("window", RLSEstimator(window_s=0.05)), ("tri50", RLSEstimator(form="triangle", window_s=0.05)),
                      ("tri100", RLSEstimator(form="triangle", window_s=0.1))):
        final = run_batch(est, data)
        err[name] = float(np.mean(final / TRUE_DIAG - 1.0))
    print("\nmean signed error (%):", {k: round(100 * v, 3) for k, v in err.items()})
    assert err["window"] < -0.15
    assert -0.06 < err["tri50"] < 0 and abs(err["tri50"]) < 0.25 * abs(err["window"])
    assert -0.01 < err["tri100"] < 0 and abs(err["tri100"]) < 0.3 * abs(err["tri50"])


def test_triangle_interval_covers_the_truth_95_percent_of_the_time():
    """200 seeded flights, white errors in the torque the estimator is told: with ci_hac the
    triangle's 95 % intervals hold the truth 0.93-0.97 of the time pooled (0.89-0.99 per axis,
    ±2.8 binomial sd); without it (the lag-1 overlap ignored) they are too narrow."""
    n = 200
    data = simulate(tensor(), dt_s=0.01, duration_s=10.0, n_flights=n, seed=7, torque_report_noise_nm=3e-3, substeps=2)
    cover = {}
    for hac in (True, False):
        est = RLSEstimator(form="triangle", window_s=0.05, ci_hac=hac)
        final = run_batch(est, data)
        inside = np.abs(final - TRUE_DIAG) <= np.column_stack(est.ci95_kg_m2())
        cover[hac] = (inside.mean(axis=0), float(inside.mean()))
    print("\ntriangle coverage per axis, pooled: ci_hac", cover[True], "plain", cover[False])
    per_axis, pooled = cover[True]
    assert np.all((per_axis >= 0.89) & (per_axis <= 0.99)) and 0.93 <= pooled <= 0.97
    assert cover[False][1] < pooled


def _triangle_estimator() -> RLSEstimator:
    return RLSEstimator(form="triangle", window_s=0.03, com=True, ci_hac=True, tau_motor_s=0.02,
                        cusum_threshold=4.0, cusum_warmup_points=3)


def test_triangle_batch_axis_equals_single_flights():
    data = simulate(tensor(), dt_s=0.005, duration_s=2.0, n_flights=3, seed=9, gyro_noise_rad_s=0.01)
    batch = _triangle_estimator()
    final = run_batch(batch, data)
    ci = np.column_stack(batch.ci95_kg_m2())
    for i in range(data.n_flights):
        single = _triangle_estimator()
        one = run_single(single, data, i)
        assert np.max(np.abs(one - final[i])) < 1e-12
        assert np.max(np.abs(np.array(single.ci95_kg_m2()) - ci[i])) < 1e-12


_INTERPRETED = """
import json, sys
sys.path.insert(0, "tests")
import numpy as np
import test_triangle_form as t
from estimator_oracles import simulate, tensor, run_batch
from quadadapt import jit
assert not jit.ENABLED
est = t._triangle_estimator()
run_batch(est, simulate(tensor(), dt_s=0.005, duration_s=1.5, n_flights=2, seed=12, gyro_noise_rad_s=0.01))
print(json.dumps(est.state.tolist()))
"""


def test_triangle_kernels_interpreted_give_the_compiled_numbers():
    interpreted = np.asarray(interpreted_json(_INTERPRETED))
    est = _triangle_estimator()
    run_batch(est, simulate(tensor(), dt_s=0.005, duration_s=1.5, n_flights=2, seed=12, gyro_noise_rad_s=0.01))
    np.testing.assert_array_equal(np.nan_to_num(est.state, nan=-7.0), np.nan_to_num(interpreted, nan=-7.0))


def test_lag_start_estimates_the_rotors_unknown_starting_torque():
    """Lagged rotors (20 ms) that start 5 mN·m away from the first command on each axis, where
    the lag model assumes them settled on it: without lag_start the start's error biases the
    inertia; with it the three start errors δ are estimated (regression.py, "Torque source") and
    the inertia is as if the start were known. lag_settle_taus, the other remedy, drops the
    start's periods."""
    offset = np.array([0.005, -0.004, 0.003])
    data = simulate(tensor(), dt_s=0.002, duration_s=4.0, n_flights=2, seed=21, tau_motor_s=0.02, steps_nm=0.01,
                    step_s=0.05, rotor_start_offset_nm=offset)
    err, dtheta = {}, None
    for name, kw in (("plain", {}), ("lag_start", {"lag_start": True}), ("settle", {"lag_settle_taus": 10.0})):
        est = RLSEstimator(form="triangle", window_s=0.02, tau_motor_s=0.02, row_std_nm=1e-4, **kw)
        final = run_batch(est, data)
        err[name] = float(np.abs(final / TRUE_DIAG - 1.0).max())
        if name == "lag_start":
            assert est.layout.names[3:] == ("dtx", "dty", "dtz")
            dtheta = est.theta_rows[:, 3:6]
    print("\nworst axis error (%):", {k: round(100 * v, 4) for k, v in err.items()}, "δ:", np.round(dtheta, 5))
    assert err["plain"] > 5 * err["lag_start"] and err["lag_start"] < 1e-3
    assert err["settle"] < 1e-3
    np.testing.assert_allclose(dtheta, np.broadcast_to(offset, dtheta.shape), atol=2e-4)


def test_lag_start_is_refused_without_the_lag_model_and_beyond_nine_parameters():
    with pytest.raises(ValueError, match="needs the lag model"):
        RLSEstimator(lag_start=True)
    with pytest.raises(ValueError, match="more than 9 parameters"):
        RLSEstimator(lag_start=True, tau_motor_s=0.02, products=True, com=True)
    from quadadapt.config.schema import parse_scenario
    from quadadapt.errors import ScenarioError

    with pytest.raises(ScenarioError, match="lag_start"):
        parse_scenario({"estimators": [{"type": "rls", "lag_start": True}]})
