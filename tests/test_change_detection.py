"""Change detection in RLS and the IV (estimators/rls.py, "Change detection"), against oracles:
synthetic open-loop flights of a known rigid body whose inertia steps at a known time.

- after the step the CUSUM alarms within a bounded delay and the estimate is within 2 % of the
  new truth 1.5 s after the step (without the test it stays between the two plants);
- on change-free flights (200 seeded repetitions, white torque errors of known density) no
  alarm at the default threshold;
- interpreted (NUMBA_DISABLE_JIT=1) = compiled for the new kernel code.
"""

from __future__ import annotations

import numpy as np
import pytest

from estimator_oracles import interpreted_json, rk4_diag
from quadadapt.estimators.base import RateSignals, w1_from_inertia
from quadadapt.estimators.iv import IVEstimator
from quadadapt.estimators.rls import CUSUM_THRESHOLD, RLSEstimator

BEFORE = np.array([0.0080, 0.0075, 0.0140])  # kg·m²
AFTER = BEFORE * np.array([0.87, 0.86, 0.95])  # payload-drop's step (-13 %, -14 %, -5 %)
START = np.array([0.0069, 0.0069, 0.0129])  # the starting guess
DT_S = 0.005
STEP_S = 4.0
_FREQ_HZ = np.array([[0.7, 1.9], [0.9, 2.3], [0.5, 1.3]])


def simulate(n: int, duration_s: float, seed: int, step_s: float | None = STEP_S, noise_nm: float = 0.0,
             substeps: int = 4):
    """(nu (K, N, 3) rad/s, tau told (K, N, 3) N·m) of N open-loop flights of a body whose
    diagonal inertia is BEFORE until step_s and AFTER from then on (None: never); noise_nm: std
    of the told torque's white error per period, N·m."""
    rng = np.random.default_rng(seed)
    k_total = int(round(duration_s / DT_S))
    phase = rng.uniform(0, 2 * np.pi, size=(n, 3, 2))
    nu = rng.normal(0.0, 0.3, size=(n, 3))
    w2pi = 2 * np.pi * _FREQ_HZ
    out_nu, out_tau = np.empty((k_total, n, 3)), np.empty((k_total, n, 3))
    h = DT_S / substeps
    for k in range(k_total):
        t = k * DT_S
        diag = AFTER if step_s is not None and t >= step_s - 1e-12 else BEFORE
        cmd = 0.01 * np.sin(w2pi[None] * t + phase).sum(axis=2) - 0.01 * nu
        err = noise_nm * rng.standard_normal((n, 3)) if noise_nm else 0.0
        out_nu[k], out_tau[k] = nu, cmd + err
        for _ in range(substeps):
            nu = rk4_diag(diag, nu, cmd, h)
    return out_nu, out_tau


def fly(est, data, until_k: int | None = None, record: bool = False):
    """Feed N flights as (N,) components; with record, the (K, N, 3) inertia track."""
    nu, tau = data
    n = nu.shape[1]
    start = tuple(np.full(n, v) for v in START)
    est.reset(w1_from_inertia(*start), start)
    zero = np.zeros(n)
    zeros = (zero, zero, zero)
    sat = np.zeros(n, dtype=bool)
    track = []
    for k in range(nu.shape[0] if until_k is None else until_k):
        v = (nu[k, :, 0], nu[k, :, 1], nu[k, :, 2])
        est.update(RateSignals(k * DT_S, v, zeros, zeros, v, zeros, zeros,
                               (tau[k, :, 0], tau[k, :, 1], tau[k, :, 2]), sat, np.zeros(n)), DT_S)
        if record:
            track.append(np.column_stack(est.inertia_kg_m2))
    return np.asarray(track) if record else None


def _err_pct(track: np.ndarray, k: int, truth: np.ndarray) -> np.ndarray:
    """Per flight, the largest axis error (%) of the track at period k against truth."""
    return np.abs(track[k] / truth - 1.0).max(axis=1) * 100.0


class PresetCore(RLSEstimator):
    """The recommended preset's regression and change test: the triangle form, ci_hac and its
    threshold (config/schema.py RECOMMENDED_CUSUM_THRESHOLD, 14), whatever the test passes."""

    name = "preset-core"

    def __init__(self, **kwargs) -> None:
        from quadadapt.config.schema import RECOMMENDED_CUSUM_THRESHOLD

        kwargs["cusum_threshold"] = None if kwargs.get("cusum_threshold") is None else RECOMMENDED_CUSUM_THRESHOLD
        super().__init__(form="triangle", ci_hac=True, **kwargs)


class TriangleRLS(RLSEstimator):
    """RLS on the triangle form with the calibrated interval (the recommended preset's core)."""

    name = "rls-triangle"

    def __init__(self, **kwargs) -> None:
        super().__init__(form="triangle", ci_hac=True, **kwargs)


K_AFTER = int(round((STEP_S + 1.5) / DT_S)) - 1  # the last period 1.5 s after the step


@pytest.fixture(scope="module")
def stepped():
    """1000 flights, white told-torque errors of 3e-4 N·m per period, the step at 4 s (1000: the
    coverage band below is ±5 binomial sd on 3000 axes; 200 flights made it ±2.2 sd, and a
    calibrated interval fell outside it by chance: 0.927)."""
    return simulate(1000, 8.0, seed=7, noise_nm=3e-4)


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator, TriangleRLS, PresetCore])
def test_step_detected_and_reconverged(stepped, cls):
    """Every flight alarms within 0.75 s of the step (measured: 0.15-0.5 s); 1.5 s after it the
    estimate is within 2 % of the new truth on every axis of every flight (measured: max 0.83 %
    RLS, 0.83 % IV, 0.80 % triangle) and the 95 % intervals at the end hold it on 0.93-0.97 of
    the axes (they are those of the data since the alarm; measured 0.948-0.960); without the test
    it averages the two plants (> 2 %)."""
    est = cls(cusum_threshold=CUSUM_THRESHOLD)
    track = fly(est, stepped, record=True)
    alarms = est.alarm_times_s()
    after = [[a for a in row if a >= STEP_S] for row in alarms]
    assert all(after), "a flight without an alarm after the step"
    delay = np.array([row[0] - STEP_S for row in after])
    print(f"\n{cls.name}: delay {delay.min():.3f}-{delay.max():.3f} s, "
          f"error 1.5 s after: max {_err_pct(track, K_AFTER, AFTER).max():.3f} %")
    assert delay.max() <= 0.75
    assert (_err_pct(track, K_AFTER, AFTER) <= 2.0).all()
    inertia, ci = np.column_stack(est.inertia_kg_m2), np.column_stack(est.ci95_kg_m2())
    coverage = float((np.abs(inertia - AFTER) <= ci).mean())
    print(f"{cls.name}: coverage of the new truth at the end {coverage:.3f}")
    assert 0.93 <= coverage <= 0.97
    plain = cls()
    track0 = fly(plain, stepped, record=True)
    assert (_err_pct(track0, K_AFTER, AFTER) > 2.0).all()
    assert plain.diagnostics().get("alarms_s") is None


@pytest.fixture(scope="module")
def change_free():
    """200 change-free 20 s flights (BEFORE throughout), white errors of 1e-3 N·m per period."""
    return simulate(200, 20.0, seed=9, step_s=None, noise_nm=1e-3)


@pytest.mark.parametrize("cls", [RLSEstimator, IVEstimator, TriangleRLS, PresetCore])
def test_no_false_alarm_on_200_change_free_flights(change_free, cls):
    """No alarm in 200 × 20 s at the default threshold (a false-alarm rate below 1/4000 s, as
    an upper bound with zero seen: < 3/(200·20 s) at 95 %), and with no alarm the test changes
    nothing: the estimates and intervals are those without it, bit for bit."""
    on, off = cls(cusum_threshold=CUSUM_THRESHOLD), cls()
    fly(on, change_free)
    fly(off, change_free)
    assert on.n_alarms == 0
    np.testing.assert_array_equal(on._ans, off._ans)


def test_noise_free_flights_give_no_alarm_either():
    """Noise-free data: the residual is the quadrature's smooth error, correlated over many
    windows; normalised by its long-run std it raises no alarm (it did before that)."""
    data = simulate(50, 20.0, seed=3, step_s=None)
    for cls in (RLSEstimator, IVEstimator, PresetCore):
        est = cls(cusum_threshold=CUSUM_THRESHOLD)
        fly(est, data)
        assert est.n_alarms == 0, cls.name


def test_off_by_default_and_state_width():
    """None (the default) is off: no block in the state, the parameter row's test columns NaN."""
    from quadadapt.estimators.rls import C_WIDTH, PR_CUSUM_H, RLS_WIDTH, iv_width

    assert RLSEstimator().state.shape[1] == RLS_WIDTH
    assert np.isnan(RLSEstimator().params[0, PR_CUSUM_H])
    assert RLSEstimator(cusum_threshold=5.0).state.shape[1] == RLS_WIDTH + C_WIDTH
    assert IVEstimator(cusum_threshold=5.0, instrument_delay_windows=2).state.shape[1] == iv_width(2) + C_WIDTH
    assert RLSEstimator(cusum_threshold=5.0, ci_hac=True).state.shape[1] == iv_width(0) + C_WIDTH
    for bad in ({"cusum_threshold": 0.0}, {"cusum_threshold": 1.0, "cusum_drift": -1.0},
                {"cusum_threshold": 1.0, "cusum_warmup_points": 0}):
        with pytest.raises(ValueError, match="cusum"):
            RLSEstimator(**bad)


def test_diagnostics_report_the_alarms():
    data = simulate(1, 6.0, seed=4, noise_nm=3e-4)
    est = IVEstimator(cusum_threshold=CUSUM_THRESHOLD, com=False)
    nu, tau = data
    est.reset(w1_from_inertia(*START), tuple(float(v) for v in START))
    for k in range(nu.shape[0]):
        v = tuple(float(c) for c in nu[k, 0])
        z = (0.0, 0.0, 0.0)
        est.update(RateSignals(k * DT_S, v, z, z, v, z, z, tuple(float(c) for c in tau[k, 0]), False, 0.0), DT_S)
    diag = est.diagnostics()
    assert diag["n_alarms"] == 1 and STEP_S < diag["alarms_s"][0] < STEP_S + 0.75


# ---------------------------------------------------------------------------- the schema
def _zoo(**entry):
    from pathlib import Path

    import yaml

    import quadadapt
    from quadadapt.config.schema import parse_scenario

    raw = yaml.safe_load((Path(quadadapt.__file__).parent.parent / "scenarios" / "zoo-identify.yaml").read_text())
    raw["estimators"] = [entry]
    return parse_scenario(raw)


def test_schema_options():
    from quadadapt.config.build import _zoo_estimator
    from quadadapt.errors import ScenarioError

    sc = _zoo(type="iv", cusum_threshold=10.0, cusum_drift=0.7)
    est = _zoo_estimator(sc.estimators[0], sc)
    assert est.cusum_threshold == 10.0 and est.cusum_drift == 0.7
    assert _zoo(type="rls").estimators[0].cusum_threshold is None
    with pytest.raises(ScenarioError, match="did you mean 'cusum_threshold'"):
        _zoo(type="rls", cusum_treshold=3.0)
    with pytest.raises(ScenarioError, match=r"cusum_threshold"):
        _zoo(type="rls", cusum_threshold=-1.0)


# ---------------------------------------------------------------------------- one source
_INTERPRETED = """
import json, sys
sys.path.insert(0, "tests")
import test_change_detection as t
from quadadapt import jit
assert not jit.ENABLED
data = t.simulate(2, 1.6, seed=21, step_s=1.0, noise_nm=3e-4)
out = {}
for name, cls in (("rls", t.RLSEstimator), ("iv", t.IVEstimator)):
    for hac in (False, True):
        est = cls(cusum_threshold=4.0, cusum_warmup_points=5, ci_hac=hac)
        t.fly(est, data)
        out[f"{name}-{hac}"] = [est._ans.tolist(), est.state.tolist()]
print(json.dumps(out))
"""


def test_change_kernels_interpreted_give_the_compiled_numbers():
    """NUMBA_DISABLE_JIT=1 runs the change test as plain Python: the same answers and state
    (with alarms: the short flights alarm at the step). Measured: about 6 s."""
    interpreted = interpreted_json(_INTERPRETED)
    data = simulate(2, 1.6, seed=21, step_s=1.0, noise_nm=3e-4)
    for name, cls in (("rls", RLSEstimator), ("iv", IVEstimator)):
        for hac in (False, True):
            est = cls(cusum_threshold=4.0, cusum_warmup_points=5, ci_hac=hac)
            fly(est, data)
            assert est.n_alarms >= 2
            ans, state = interpreted[f"{name}-{hac}"]
            np.testing.assert_array_equal(est._ans, np.asarray(ans, dtype=float))
            np.testing.assert_array_equal(est.state, np.asarray(state, dtype=float))


# ---------------------------------------------------------------------------- the recommended configuration
def test_recommended_preset_resolves_to_the_triangle_rls_with_every_real_vehicle_option():
    from quadadapt.config.build import _zoo_estimator

    sc = _zoo(type="recommended")
    sec = sc.estimators[0]
    assert (sec.type, sec.name, sec.form, sec.window_s, sec.torque, sec.com, sec.lag_start, sec.ci_hac,
            sec.cusum_threshold) == ("rls", "recommended", "triangle", 0.05, "lagged", True, True, True, 14.0)
    est = _zoo_estimator(sec, sc)
    assert type(est) is RLSEstimator and est.tau_motor_s == sc.rotors.tau_m_s and est.form == "triangle"
    assert est.lag_start and est.layout.names[-3:] == ("dtx", "dty", "dtz")
    override = _zoo(type="recommended", name="rec2", window_s=0.1, cusum_threshold=None).estimators[0]
    assert (override.name, override.window_s, override.cusum_threshold, override.com) == ("rec2", 0.1, None, True)


def test_the_benchmarks_first_row_is_the_recommended_preset():
    from pathlib import Path

    import yaml

    import quadadapt
    from quadadapt.config.schema import parse_scenario, to_plain

    raw = yaml.safe_load((Path(quadadapt.__file__).parent.parent / "benchmarks" / "standard.yaml").read_text())
    assert raw["first"] == "recommended" and raw["estimators"][0]["name"] == "recommended"
    written = parse_scenario({"estimators": [raw["estimators"][0]]}).estimators[0]
    preset = parse_scenario({"estimators": [{"type": "recommended"}]}).estimators[0]
    assert to_plain(written) == to_plain(preset)


def test_update_cost_of_the_recommended_configuration():
    """What the recommended configuration costs per control update, against the plain IV, and
    DREM's (printed with -s; docs/estimation.md and docs/estimators.md quote them): the update and answer kernels on a batch of
    100 flights, per flight and update (5 ms periods, 50 ms windows: one point every 10 updates).
    The bound is loose (a shared machine); the number is what the doc reports."""
    import time

    from quadadapt.estimators.base import ANS_WIDTH, SIG_WIDTH, RateSignals, signal_rows

    n, k_total = 100, 400
    nu, tau = simulate(n, k_total * DT_S, seed=1, noise_nm=3e-4)
    zero = np.zeros(n)
    sig = np.zeros((k_total, n, SIG_WIDTH))
    for k in range(k_total):
        v = (nu[k, :, 0], nu[k, :, 1], nu[k, :, 2])
        signal_rows(RateSignals(k * DT_S, v, (zero,) * 3, (zero,) * 3, v, (zero,) * 3, (zero,) * 3,
                                (tau[k, :, 0], tau[k, :, 1], tau[k, :, 2]), np.zeros(n, dtype=bool),
                                np.full(n, 3.0)), n, sig[k])
    cost = {}
    from quadadapt.estimators.drem import DREMEstimator

    configs = {"iv": lambda: IVEstimator(),
               "recommended": lambda: RLSEstimator(form="triangle", com=True, lag_start=True, ci_hac=True,
                                                   tau_motor_s=0.02, cusum_threshold=14.0),
               "drem": lambda: DREMEstimator(), "drem-bias": lambda: DREMEstimator(bias=True)}
    for name, make in configs.items():
        est = make()
        upd, ans = type(est).update_kernel, type(est).answer_kernel
        out, act = np.zeros((n, ANS_WIDTH)), np.ones(n, dtype=bool)
        best = np.inf
        for _ in range(5):
            start = tuple(np.full(n, v) for v in START)
            est.reset(w1_from_inertia(*start), start)
            t0 = time.perf_counter()
            for k in range(k_total):
                upd(est.state, est.params, sig[k], DT_S, act)
                ans(est.state, est.params, out)
            best = min(best, (time.perf_counter() - t0) / (k_total * n) * 1e6)
        cost[name] = best
    print(f"\nper flight and control update (batch of {n}): iv {cost['iv']:.3f} µs, "
          f"recommended {cost['recommended']:.3f} µs, drem {cost['drem']:.3f} µs (p = 3), "
          f"{cost['drem-bias']:.3f} µs (p = 6)")
    assert cost["recommended"] < 100.0
