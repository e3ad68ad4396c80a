"""The estimators of the paper's law and the zoo in the stage form (quadadapt/jit.py): their
kernels against closed forms and invariants, the batch against its single flights, and the
interpreted kernels (the reference path) against the compiled ones, bit for bit."""

from __future__ import annotations


import numpy as np
import pytest

from quadadapt.estimators import paper as paper_mod
from quadadapt.estimators.base import RateSignals, signal_rows
from quadadapt.estimators.paper import PaperLaw, PaperLawParams
from quadadapt.estimators.robust import is_consistent_inertia, project_inertia

I_TRUE = np.array([0.009, 0.0095, 0.017])
W1_TRUE = np.array([(I_TRUE[1] - I_TRUE[2]) / I_TRUE[0], (I_TRUE[2] - I_TRUE[0]) / I_TRUE[1],
                    (I_TRUE[0] - I_TRUE[1]) / I_TRUE[2]])
DT = 0.001


def _signals(n: int, k: int, seed: int = 3, sat_rate: float = 0.1) -> list[RateSignals]:
    """k made-up but varied RateSignals for n flights ((N,) components)."""
    rng = np.random.default_rng(seed)
    out = []
    for j in range(k):
        nu, nud, nudd = rng.normal(0, 2, (3, n)), rng.normal(0, 2, (3, n)), rng.normal(0, 20, (3, n))
        e = nu - nud
        tau = rng.normal(0, 0.01, (3, n))
        sat = rng.uniform(size=n) < sat_rate
        out.append(RateSignals(j * DT, tuple(nu), tuple(nud), tuple(nudd), tuple(e), tuple(80 * e), tuple(80 * e),
                               tuple(tau), sat))
    return out


def _one(sig: RateSignals, i: int) -> RateSignals:
    """Flight i of a batch's signals, as the float signals of a single flight."""
    pick = lambda v: tuple(float(c[i]) for c in v)  # noqa: E731
    return RateSignals(sig.t_s, pick(sig.nu_rad_s), pick(sig.nu_d_rad_s), pick(sig.nu_d_dot_rad_s2), pick(sig.e_rad_s),
                       pick(sig.alpha_e), pick(sig.s), pick(sig.tau_cmd_nm), bool(sig.saturated[i]))


def _robust_params(g1, g2, lo, hi, bound) -> PaperLawParams:
    return PaperLawParams(gamma1=g1, gamma2=g2, inertia_min_kg_m2=lo, inertia_max_kg_m2=hi, w1_bound=bound,
                          sigma_1_s=0.5, e_mod_gain=0.3, dead_zone_rad_s=0.5, consistent_projection=True)


def test_paper_law_batch_with_per_flight_parameters_equals_its_single_flights():
    """γ1, γ2, the box and the w1 bound differ per flight: each row of the batch is, bit for bit,
    the single flight with that flight's parameters (robust modifications and the consistent
    projection on, so every branch of the kernel runs)."""
    n = 4
    g1, g2 = np.linspace(100, 600, n), np.linspace(0.5, 3.0, n)
    scale_lo, scale_hi = np.linspace(0.3, 0.9, n), np.linspace(1.1, 3.0, n)
    lo = tuple(scale_lo * I_TRUE[j] for j in range(3))
    hi = tuple(scale_hi * I_TRUE[j] for j in range(3))
    bound = np.linspace(0.2, 1.0, n)
    sigs = _signals(n, 150)
    batch = PaperLaw(_robust_params(g1, g2, lo, hi, bound))
    batch.reset(tuple(np.full(n, 0.5 * w) for w in W1_TRUE), tuple(np.full(n, 0.8 * x) for x in I_TRUE))
    for s in sigs:
        batch.update(s, DT)
    projected = False
    for i in range(n):
        single = PaperLaw(_robust_params(float(g1[i]), float(g2[i]), tuple(float(v[i]) for v in lo),
                                         tuple(float(v[i]) for v in hi), float(bound[i])))
        single.reset(tuple(float(0.5 * w) for w in W1_TRUE), tuple(float(0.8 * x) for x in I_TRUE))
        for s in sigs:
            single.update(_one(s, i), DT)
        assert all(isinstance(v, float) for v in single.w1 + single.inertia_kg_m2)
        assert np.array_equal(np.array(single.w1), np.array(batch.w1)[:, i])
        assert np.array_equal(np.array(single.inertia_kg_m2), np.array(batch.inertia_kg_m2)[:, i])
        assert single.adapting == bool(batch.adapting[i])
        w2 = np.array(single.inertia_kg_m2)
        assert np.all(w2 >= np.array([v[i] for v in lo])) and np.all(w2 <= np.array([v[i] for v in hi]))
        assert np.all(np.abs(single.w1) <= bound[i])
        assert is_consistent_inertia(*w2)
        projected |= bool(np.any(w2 == np.array([v[i] for v in hi])) or np.any(w2 == np.array([v[i] for v in lo])))
    assert projected  # the box was reached somewhere: the test saw the projection act


def test_paper_law_kernels_interpreted_equal_compiled():
    """The reference path: the same kernels run as plain Python (``.py_func``, what
    NUMBA_DISABLE_JIT=1 runs) give the compiled numbers bit for bit."""
    if not hasattr(paper_mod.paper_update, "py_func"):
        pytest.skip("kernels are not compiled here (numba missing or disabled)")
    n = 3
    prm = _robust_params(np.array([200.0, 400.0, 50.0]), np.array([1.0, 2.0, 0.1]), tuple(0.5 * I_TRUE),
                         tuple(1.5 * I_TRUE), 0.8)
    rows = prm.rows(n)
    states = [np.zeros((n, paper_mod.S_WIDTH)) for _ in range(2)]
    w1_0, i_0 = np.tile(0.5 * W1_TRUE, (n, 1)), np.tile(0.8 * I_TRUE, (n, 1))
    for state, reset in zip(states, (paper_mod.paper_reset, paper_mod.paper_reset.py_func)):
        reset(state, rows, w1_0, i_0)
    active = np.array([True, True, False])
    for s in _signals(n, 100):
        sig = signal_rows(s, n)
        paper_mod.paper_update(states[0], rows, sig, DT, active)
        paper_mod.paper_update.py_func(states[1], rows, sig, DT, active)
    assert np.array_equal(states[0], states[1])
    assert np.array_equal(states[0][2, :6], np.concatenate([w1_0[2], i_0[2]]))  # the inactive flight
    out = [np.empty(n), np.empty(n)]
    args = (rows, np.ones((n, 3)), states[0][:, 0:3].copy(), states[0][:, 3:6].copy(), np.tile(W1_TRUE, (n, 1)),
            np.tile(I_TRUE, (n, 1)))
    paper_mod.paper_lyapunov(*args, out[0])
    paper_mod.paper_lyapunov.py_func(*args, out[1])
    assert np.array_equal(out[0], out[1])


def test_paper_law_pauses_freezes_and_its_dead_zone_holds():
    """pause_on_saturation: a saturated update leaves the estimates as they were; adapt=False
    never moves them and reports adapting False; inside the dead zone nothing moves."""
    n = 6
    sigs = _signals(n, 60, sat_rate=0.5)
    start = (tuple(np.full(n, 0.5 * w) for w in W1_TRUE), tuple(np.full(n, 0.8 * x) for x in I_TRUE))
    law = PaperLaw(PaperLawParams(gamma1=30.0, gamma2=0.1, projection=False))
    law.reset(*start)
    for s in sigs:
        before = np.array(law.inertia_kg_m2)
        law.update(s, DT)
        after = np.array(law.inertia_kg_m2)
        assert np.array_equal(after[:, s.saturated], before[:, s.saturated])
        assert np.array_equal(law.adapting, ~s.saturated)
        assert np.all(after[:, ~s.saturated] != before[:, ~s.saturated])
    frozen = PaperLaw(PaperLawParams(gamma1=30.0, gamma2=0.1, adapt=False))
    frozen.reset(*start)
    for s in sigs:
        frozen.update(s, DT)
    assert np.array_equal(np.array(frozen.inertia_kg_m2), np.array(start[1])) and not np.any(frozen.adapting)
    wide = PaperLaw(PaperLawParams(gamma1=30.0, gamma2=0.1, dead_zone_rad_s=1e3, pause_on_saturation=False))
    wide.reset(*start)
    for s in sigs:
        wide.update(s, DT)
    assert np.array_equal(np.array(wide.w1), np.array(start[0])) and np.all(wide.adapting)


def test_sigma_modification_alone_decays_geometrically():
    """With e = 0 the law's own rates vanish, so σ-modification alone leaks towards the start
    θ* = θ(0) ... which is where it is: nothing moves. Written back away from θ*, each update is
    θ − θ* ← (1 − σ·dt)(θ − θ*), a geometric decay (closed form)."""
    sigma = 40.0
    law = PaperLaw(PaperLawParams(gamma1=30.0, gamma2=0.1, sigma_1_s=sigma, pause_on_saturation=False,
                                  projection=False))
    star = tuple(float(x) for x in I_TRUE)
    law.reset((0.0, 0.0, 0.0), star)
    zero = (0.0, 0.0, 0.0)
    still = RateSignals(0.0, (1.0, -2.0, 0.5), zero, zero, zero, zero, zero, zero, False)
    law.update(still, DT)
    assert law.inertia_kg_m2 == star
    law._w2 = tuple(2.0 * x for x in star)
    for _ in range(100):
        law.update(still, DT)
    expected = I_TRUE + (1 - sigma * DT) ** 100 * I_TRUE
    np.testing.assert_allclose(law.inertia_kg_m2, expected, rtol=1e-12)
    assert all(isinstance(v, float) for v in law.inertia_kg_m2)


def test_the_lyapunov_function_against_28():
    """V = ½|e|² + Σ(ŵ1−w1)²/(2γ1) + Σ(ŵ2−I)²/(2γ2·I) (SPEC (28)) for floats and a batch; at the
    truth only ½|e|² is left."""
    law = PaperLaw(PaperLawParams(gamma1=0.3, gamma2=0.05))
    e = (0.1, -0.2, 0.3)
    at_truth = law.log_values(e, tuple(W1_TRUE), tuple(I_TRUE), tuple(W1_TRUE), tuple(I_TRUE))["lyapunov_v"]
    assert isinstance(at_truth, float) and at_truth == pytest.approx(0.5 * 0.14, rel=1e-15)
    rng = np.random.default_rng(5)
    n = 5
    g1, g2 = rng.uniform(0.1, 1, n), rng.uniform(0.01, 0.1, n)
    batch = PaperLaw(PaperLawParams(gamma1=g1, gamma2=g2))
    batch.reset(tuple(np.zeros(n) for _ in range(3)), tuple(np.full(n, x) for x in I_TRUE))
    e, w1, w2 = rng.normal(0, 1, (n, 3)), rng.normal(0, 0.5, (n, 3)), I_TRUE * rng.uniform(0.5, 1.5, (n, 3))
    v = batch.log_values(tuple(e.T), tuple(w1.T), tuple(w2.T), tuple(W1_TRUE), tuple(I_TRUE))["lyapunov_v"]
    expected = (0.5 * np.sum(e**2, axis=1) + np.sum((w1 - W1_TRUE) ** 2, axis=1) / (2 * g1)
                + np.sum((w2 - I_TRUE) ** 2 / I_TRUE, axis=1) / (2 * g2))
    np.testing.assert_allclose(v, expected, rtol=1e-13)


def test_the_compiled_paths_write_back_reaches_the_state():
    """sim/compiled/run.py writes _w1, _w2 and adapting back (floats, or per-flight components
    mixed with floats as a batch's are); the answers are then those values."""
    law = PaperLaw(PaperLawParams(gamma1=1.0, gamma2=1.0))
    law.reset((0.0, 0.0, 0.0), (0.01, 0.01, 0.02))
    law._w1, law._w2, law.adapting = (0.1, 0.2, 0.3), (0.011, 0.012, 0.021), False
    assert law.w1 == (0.1, 0.2, 0.3) and law._w2 == (0.011, 0.012, 0.021) and law.adapting is False
    batch = PaperLaw(PaperLawParams(gamma1=1.0, gamma2=1.0))
    batch.reset((0.0, 0.0, 0.0), (0.01, 0.01, 0.02))
    batch._w2 = (np.array([np.nan, 0.01]), 0.01, 0.02)
    batch.adapting = np.array([True, False])
    w2 = np.array(batch.inertia_kg_m2)
    assert w2.shape == (3, 2) and np.isnan(w2[0, 0]) and w2[0, 1] == 0.01 and np.all(w2[1:] == [[0.01], [0.02]])
    assert list(batch.adapting) == [True, False]
    assert batch.state.shape == (2, paper_mod.S_WIDTH)


def test_an_empty_consistent_set_is_one_line_at_reset():
    params = PaperLawParams(gamma1=1.0, gamma2=1.0, inertia_min_kg_m2=(0.001, 0.001, 0.01),
                            inertia_max_kg_m2=(0.002, 0.002, 0.02), consistent_projection=True)
    with pytest.raises(ValueError, match="consistent-inertia set is empty"):
        PaperLaw(params).reset((0.0, 0.0, 0.0), (0.001, 0.001, 0.01))
    with pytest.raises(ValueError, match="sigma_1_s must be ≥ 0"):
        PaperLawParams(gamma1=1.0, gamma2=1.0, sigma_1_s=-1.0)


def test_projection_kernel_one_point_is_the_nearest_consistent_point():
    """A point breaking a triangle inequality goes to the plane Ix + Iy = Iz along its normal
    (closed form: x − ((n·x − 0)/|n|²)·n, n = (1, 1, −1)), when that foot lies in the box."""
    x = np.array([0.004, 0.005, 0.012])
    nrm = np.array([1.0, 1.0, -1.0])
    foot = x - (nrm @ x) / 3.0 * nrm
    got = np.array(project_inertia(*map(float, x), lower_kg_m2=1e-4, upper_kg_m2=0.1))
    np.testing.assert_allclose(got, foot, rtol=1e-14)
    assert got[0] + got[1] == pytest.approx(got[2], rel=1e-14)


# ---------------------------------------------------------------------------------------------
# DREM, concurrent learning, composite adaptation
# ---------------------------------------------------------------------------------------------
from quadadapt.estimators import composite as composite_mod  # noqa: E402
from quadadapt.estimators import concurrent as concurrent_mod  # noqa: E402
from quadadapt.estimators import drem as drem_mod  # noqa: E402
from quadadapt.estimators.composite import CompositeEstimator  # noqa: E402
from quadadapt.estimators.concurrent import ConcurrentLearningEstimator  # noqa: E402
from quadadapt.estimators.drem import DREMEstimator  # noqa: E402
from quadadapt.estimators.regression import PMAX  # noqa: E402
from quadadapt.estimators.stage import Z_SCALE, Z_THETA  # noqa: E402


def _exact_points(k: int, p: int, theta_s: np.ndarray, seed: int = 4) -> list[tuple[np.ndarray, np.ndarray]]:
    """k regression points (Φ̃ (3, PMAX), y (3,)) with y = Φ̃·θ̃ exactly up to rounding."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        phi = np.zeros((3, PMAX))
        phi[:, :p] = rng.normal(0, 1e-3, (3, p))
        out.append((phi, phi[:, :p] @ theta_s))
    return out


def _reset_one(est, inertia=I_TRUE) -> np.ndarray:
    est.reset(tuple(float(w) for w in W1_TRUE), tuple(float(x) for x in inertia))
    return est.state[0]


@pytest.mark.parametrize("make, step", [
    (lambda: DREMEstimator(products=True, bias=True), drem_mod.drem_step),
    (lambda: ConcurrentLearningEstimator(products=True, bias=True, stack_size=4, record_interval_s=DT),
     concurrent_mod.concurrent_step),
], ids=["drem", "concurrent"])
def test_at_the_truth_exact_points_leave_the_estimate_where_it_is(make, step):
    """θ is a fixed point of the step when every point is an exact equation Φ̃·θ̃ = y (the
    prediction errors vanish; DREM's mixed regressions are 𝒴 = Δ·θ̃): it stays there to rounding,
    and (concurrent) the recorded points stay valid equations."""
    est = make()
    row = _reset_one(est)
    p = est.layout.n
    theta_s = row[Z_THETA:Z_THETA + p] / row[Z_SCALE:Z_SCALE + p]
    start = row[Z_THETA:Z_THETA + p].copy()
    for phi, y in _exact_points(60, p, theta_s):
        step(row, est.params[0], phi, y, DT)
    np.testing.assert_allclose(row[Z_THETA:Z_THETA + p], start, rtol=0, atol=1e-12 * np.max(start))
    if isinstance(est, ConcurrentLearningEstimator):
        assert row[concurrent_mod.C_FILLED] == 4 and est.n_replacements > 0
        for s in range(4):
            base = concurrent_mod.C_STACK + s * concurrent_mod.SLOT
            phi_j = row[base:base + 3 * PMAX].reshape(3, PMAX)[:, :p]
            np.testing.assert_allclose(phi_j @ theta_s, row[base + 3 * PMAX:base + 3 * PMAX + 3], rtol=1e-12,
                                       atol=1e-18)


def test_drem_converges_from_away_on_exact_points_and_delta_is_a_conditioning_measure():
    """From 30 % off, DREM's scalar gradients bring every θ̃_i to the truth (each converges
    monotonically once Δ > 0); Δ = det(Ω/(tr Ω/p)) lies in (0, 1]."""
    est = DREMEstimator(rate_1_s=200.0)
    row = _reset_one(est, 1.3 * I_TRUE)
    theta_s = I_TRUE / row[Z_SCALE:Z_SCALE + 3]
    for phi, y in _exact_points(1500, 3, theta_s):
        drem_mod.drem_step(row, est.params[0], phi, y, DT)
    np.testing.assert_allclose(row[Z_THETA:Z_THETA + 3], I_TRUE, rtol=1e-6)
    assert 0.0 < row[drem_mod.D_DELTA] <= 1.0


@pytest.mark.parametrize("products, bias", [(False, False), (True, True)], ids=["p3", "p9"])
@pytest.mark.parametrize("rank", ["full", "deficient", "unexcited"])
def test_drem_mixing_is_the_adjugate_of_the_normalised_extension(products, bias, rank):
    """One DREM step against numpy: Δ = det(Ω_n), 𝒴 = adj(Ω_n)·Y_n (Ω_n = Ω/(tr Ω/p), adj = Δ·Ω_n⁻¹
    on a positive definite Ω, the Cholesky path), and θ̃_i stepped by the exact scalar flow; on a
    rank-deficient Ω (the eigen path, or a pivot at rounding) Δ = 0 and θ stays where it is."""
    est = DREMEstimator(products=products, bias=bias, rate_1_s=50.0)
    row = _reset_one(est, 1.2 * I_TRUE)
    p = est.layout.n
    rng = np.random.default_rng(4)
    a = rng.normal(size=(p, p if rank == "full" else p - 2))
    omega = a @ a.T + (0.3 * np.eye(p) if rank == "full" else 0.0)
    if rank == "unexcited":  # a parameter no point has touched: an exact zero pivot, the eigen path
        omega = a[:, :1] @ a[:, :1].T + np.eye(p)
        omega[-1, :] = omega[:, -1] = 0.0
    yv = rng.normal(size=p)
    row[drem_mod.D_OMEGA:drem_mod.D_OMEGA + PMAX * PMAX].reshape(PMAX, PMAX)[:p, :p] = omega
    row[drem_mod.D_YV:drem_mod.D_YV + p] = yv
    theta0 = row[Z_THETA:Z_THETA + p] / row[Z_SCALE:Z_SCALE + p]
    prm = est.params[0]
    drem_mod.drem_step(row, prm, np.zeros((3, PMAX)), np.zeros(3), DT)  # no new point: Ω, Y decay by g
    g = np.exp(-prm[drem_mod.D_MU] * DT)
    c = np.trace(g * omega) / p
    omega_n, y_n = g * omega / c, g * yv / c
    delta = np.linalg.det(omega_n)
    if rank != "full":  # zero to rounding (a pivot can come out 1e-17 instead of 0)
        assert 0.0 <= row[drem_mod.D_DELTA] < 1e-12
        np.testing.assert_allclose(row[Z_THETA:Z_THETA + p] / row[Z_SCALE:Z_SCALE + p], theta0, rtol=1e-12)
        return
    mixed = delta * np.linalg.solve(omega_n, y_n)
    k, floor = prm[drem_mod.D_RATE], prm[drem_mod.D_FLOOR]
    x = k * delta * delta / (delta * delta + floor) * DT
    step = DT * (-np.expm1(-x) / x) * k * delta * (mixed - delta * theta0) / (delta * delta + floor)
    assert row[drem_mod.D_DELTA] == pytest.approx(delta, rel=1e-12)
    np.testing.assert_allclose(row[Z_THETA:Z_THETA + p] / row[Z_SCALE:Z_SCALE + p], theta0 + step, rtol=1e-12)


def test_the_concurrent_stack_information_never_falls_once_full():
    """Singular value maximisation: after the stack is full, λ_min of Σ Φ̃ᵀΦ̃ never decreases;
    clear_stack empties it (λ_min 0) and keeps θ."""
    est = ConcurrentLearningEstimator(stack_size=3, record_interval_s=DT)
    row = _reset_one(est)
    lam = []
    for phi, y in _exact_points(80, 3, np.ones(3), seed=8):
        concurrent_mod.concurrent_step(row, est.params[0], phi, y, DT)
        if row[concurrent_mod.C_FILLED] == 3:
            lam.append(est.stack_min_eig())
    assert len(lam) > 70 and all(b >= a for a, b in zip(lam, lam[1:])) and lam[-1] > lam[0]
    theta = est.theta_rows.copy()
    est.clear_stack()
    assert est.stack_min_eig() == 0.0 and est.n_replacements == 0 and np.array_equal(est.theta_rows, theta)


def _brute_force_swap(row: np.ndarray, p: int, size: int, phi: np.ndarray) -> int:
    """The recording rule written plainly (numpy's eigvalsh on every trial): the slot a full stack
    swaps the candidate into, or -1 when no swap raises λ_min."""
    def info(slots):
        return sum(row[concurrent_mod.C_STACK + s * concurrent_mod.SLOT:][:3 * PMAX].reshape(3, PMAX)[:, :p].T
                   @ row[concurrent_mod.C_STACK + s * concurrent_mod.SLOT:][:3 * PMAX].reshape(3, PMAX)[:, :p]
                   for s in slots)
    full = info(range(size))
    cand = phi[:, :p].T @ phi[:, :p]
    lam_now = np.linalg.eigvalsh(full)[0]
    lams = []
    for s in range(size):
        lams.append(np.linalg.eigvalsh(full - info([s]) + cand)[0])
    best = int(np.argmax(lams))
    return best if lams[best] > lam_now else -1


@pytest.mark.parametrize("p_extra", [dict(), dict(bias=True), dict(products=True, bias=True)],
                         ids=["inertia", "bias", "products+bias"])
def test_the_pruned_recording_chooses_the_slot_every_trial_would(p_extra):
    """Oracle for the recording's pruning (the Rayleigh bound at the weakest direction skips the
    trials that cannot win): on random full stacks and candidates, of several scales and
    conditionings, the slot chosen (or none) is the one the plain rule finds by decomposing every
    trial, and the stack is unchanged when no swap is made."""
    rng = np.random.default_rng(11)
    est = ConcurrentLearningEstimator(stack_size=6, record_interval_s=DT, floor_nm=1e-12, **p_extra)
    p = est.layout.n
    swaps = keeps = 0
    for trial in range(300):
        row = _reset_one(est).copy()
        scale = 10.0 ** rng.uniform(-4, 1)
        weak = rng.uniform(1e-3, 1.0, p)  # per-column excitation: some directions weakly excited
        for s in range(6):
            phi = np.zeros((3, PMAX))
            phi[:, :p] = rng.normal(0, scale, (3, p)) * weak
            concurrent_mod.concurrent_record(row, est.params[0], phi, phi[:, :p] @ np.ones(p))
        assert row[concurrent_mod.C_FILLED] == 6
        phi = np.zeros((3, PMAX))
        phi[:, :p] = rng.normal(0, scale, (3, p)) * (1.0, weak, 0.1 * weak)[trial % 3]
        want = _brute_force_swap(row, p, 6, phi)
        before = row.copy()
        concurrent_mod.concurrent_record(row, est.params[0], phi, phi[:, :p] @ np.ones(p))
        changed = [s for s in range(6) if not np.array_equal(
            row[concurrent_mod.C_STACK + s * concurrent_mod.SLOT:concurrent_mod.C_STACK + (s + 1) * concurrent_mod.SLOT],
            before[concurrent_mod.C_STACK + s * concurrent_mod.SLOT:concurrent_mod.C_STACK + (s + 1) * concurrent_mod.SLOT])]
        if want < 0:
            keeps += 1
            assert changed == [] and row[concurrent_mod.C_REPLACED] == before[concurrent_mod.C_REPLACED]
        else:
            swaps += 1
            assert changed == [want] and row[concurrent_mod.C_REPLACED] == before[concurrent_mod.C_REPLACED] + 1
    assert swaps > 30 and keeps > 30  # both branches exercised


def test_composite_tracking_part_alone_is_the_papers_law_with_its_own_w1():
    """With the prediction-error rates 0 and no projection, one composite update is the paper's
    law (26) on Ŵ1 and Ŵ2, with s formed from the composite's own Ŵ1 (closed form)."""
    est = CompositeEstimator(gamma1=3.0, gamma2=0.7, pe_rate_1_s=0.0, pe_rate_w1_1_s=0.0, project=False)
    est.reset((0.1, -0.2, 0.3), tuple(float(x) for x in I_TRUE))
    nu, e, nudd = np.array([0.5, -1.0, 2.0]), np.array([0.1, 0.2, -0.3]), np.array([1.0, 2.0, 3.0])
    f = np.array([nu[1] * nu[2], nu[0] * nu[2], nu[0] * nu[1]])
    w1 = np.array([0.1, -0.2, 0.3])
    sig = RateSignals(0.0, tuple(nu), (0.0, 0.0, 0.0), tuple(nudd), tuple(e), tuple(80 * e), (9.0, 9.0, 9.0),
                      (0.0, 0.0, 0.0), False)
    est.update(sig, DT)
    np.testing.assert_allclose(est.w1, w1 + DT * 3.0 * f * e, rtol=1e-14)
    np.testing.assert_allclose(est.inertia_kg_m2, I_TRUE + DT * 0.7 * e * (80 * e + w1 * f - nudd), rtol=1e-14)
    frozen = sig._replace(saturated=True)
    before = est.inertia_kg_m2
    est.update(frozen, DT)
    assert est.inertia_kg_m2 == before


@pytest.mark.parametrize("make, module, prefix", [
    (lambda: DREMEstimator(products=True, bias=True, tau_motor_s=0.02), drem_mod, "drem"),
    (lambda: ConcurrentLearningEstimator(bias=True, stack_size=3, record_interval_s=0.002), concurrent_mod,
     "concurrent"),
    (lambda: CompositeEstimator(products=True, bias=True, gamma1=300.0, gamma2=5.0, box_rel=(0.8, 1.25)),
     composite_mod, "composite"),
], ids=["drem", "concurrent", "composite"])
def test_zoo_kernels_interpreted_equal_compiled(make, module, prefix):
    """The reference path: each update kernel run as plain Python (``.py_func``) gives the
    compiled numbers bit for bit, over a batch with one inactive flight."""
    update = getattr(module, f"{prefix}_update")
    if not hasattr(update, "py_func"):
        pytest.skip("kernels are not compiled here (numba missing or disabled)")
    n = 3
    est = make()
    est.reset(tuple(np.full(n, float(w)) for w in W1_TRUE), tuple(np.full(n, float(x)) for x in I_TRUE))
    states = [est.state.copy(), est.state.copy()]
    active = np.array([True, False, True])
    for s in _signals(n, 120):
        sig = signal_rows(s._replace(tau_cmd_nm=tuple(0.01 * c for c in s.nu_rad_s)), n)
        update(states[0], est.params, sig, DT, active)
        update.py_func(states[1], est.params, sig, DT, active)
    assert np.array_equal(states[0], states[1])
    assert np.array_equal(states[0][1], est.state[1])  # the inactive flight did not move
    assert not np.array_equal(states[0][0], est.state[0])
