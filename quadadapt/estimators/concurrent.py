"""Concurrent learning: gradient adaptation on current and recorded regression data.

Chowdhary & Johnson 2010 (CDC, "Concurrent learning for convergence in adaptive control without
persistency of excitation") and 2011 (ACC, "A singular value maximizing data recording algorithm
for concurrent learning"). The recorded data make the parameter error converge exponentially as
soon as the stack spans the parameter space, with no need for persistent excitation afterwards.

Regression: the filtered torque regression Φ·θ = y of :mod:`.regression` (filter form), scaled
parameters θ̃ = θ/σ, Φ̃ = Φ·diag(σ). A stack holds S points (Φ̃_j, y_j). Update, once per control
period (normalised gradient, Ioannou & Sun 1996 §4.3.4, so that dt·k < 2 is stable):

    ε  = Φ̃·θ̃ − y,   ε_j = Φ̃_j·θ̃ − y_j
    dθ̃/dt = −k · (Φ̃ᵀε + Σ_j Φ̃_jᵀε_j) / (ρ² + |Φ̃|²_F + Σ_j |Φ̃_j|²_F)

Recording (singular value maximisation): every ``record_interval_s`` the current point is a
candidate. While the stack has free slots a candidate with |Φ̃|_F > ρ is added; when full, the
candidate replaces the slot whose replacement gives the largest λ_min(Σ_j Φ̃_jᵀΦ̃_j), and only if
that exceeds the stack's current λ_min (the information matrix's smallest eigenvalue never falls).
Exponential convergence rate ≈ k·λ_min/trace of the normalised information.

Caveat: a recorded point is a valid equation only while θ is constant; after a parameter change
the stack must be cleared (:meth:`ConcurrentLearningEstimator.clear_stack`).

Stage form (:mod:`quadadapt.jit`, KIND_CONCURRENT): ``concurrent_reset``, ``concurrent_update``,
the shared ``stage.zoo_answer`` (and ``concurrent_clear``, ``concurrent_min_eig``). State row
(N, 58 + 30·S, S = stack_size): the shared head of :mod:`.stage` (θ, σ, θ(0), the regression), then

    C_FILLED    53      slots in use
    C_SINCE     54      time since the last recording candidate, s (inf: record the next point)
    C_REPLACED  55      replacements so far (this flight)
    C_STACK     58      S slots of 3·PMAX + 3: Φ̃_j row-major (3, PMAX), then y_j (3)

Parameter row (N, CONCURRENT_P = 15): the head of :mod:`.stage`, then C_RATE (k, 1/s), C_SIZE (S),
C_INTERVAL (s), C_FLOOR (ρ, N·m).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

from .base import KIND_CONCURRENT
from .regression import N_PRIMITIVES, PMAX, RP_NPAR, _finite, eigh_rows, eigvalsh_rows
from .stage import Q_END, Q_REG, Z_END, Z_SCALE, Z_THETA, ZooKernelEstimator, zoo_answer, zoo_point, zoo_reset_row

C_FILLED, C_SINCE, C_REPLACED = Z_END, Z_END + 1, Z_END + 2
C_STACK = Z_END + 5
SLOT = 3 * PMAX + 3  # one recorded point: Φ̃ (3, PMAX) row-major, then y (3)
C_RATE, C_SIZE, C_INTERVAL, C_FLOOR = Q_END, Q_END + 1, Q_END + 2, Q_END + 3
CONCURRENT_P = Q_END + 4


def concurrent_width(stack_size: int) -> int:
    """The state width for a stack of ``stack_size`` points."""
    return C_STACK + SLOT * int(stack_size)


@kernel
def concurrent_clear(state: np.ndarray, params: np.ndarray) -> None:
    """Empty every flight's stack (after a known change of the vehicle); θ and the regression stay."""
    for i in range(state.shape[0]):
        for j in range(C_FILLED, state.shape[1]):
            state[i, j] = 0.0
        state[i, C_SINCE] = math.inf  # record the first usable point at once


@kernel
def concurrent_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """θ = I0, an empty stack, a fresh regression for every flight."""
    for i in range(state.shape[0]):
        zoo_reset_row(state[i], params[i], inertia_0[i])
    concurrent_clear(state, params)


@kernel
def _slot_entry(row: np.ndarray, s: int, j: int, k: int) -> float:
    """(Φ̃_sᵀΦ̃_s)[j, k] of stack slot s."""
    base = C_STACK + s * SLOT
    acc = 0.0
    for a in range(3):
        acc += row[base + a * PMAX + j] * row[base + a * PMAX + k]
    return acc


@kernel
def _slot_info(row: np.ndarray, s: int, p: int, out: np.ndarray) -> None:
    """Φ̃_sᵀΦ̃_s (p, p) of stack slot s into out."""
    for j in range(p):
        for k in range(p):
            out[j, k] = _slot_entry(row, s, j, k)


@kernel
def _stack_info(row: np.ndarray, p: int, out: np.ndarray) -> None:
    """Σ_j Φ̃_jᵀΦ̃_j (p, p) over the filled slots into out."""
    for j in range(p):
        for k in range(p):
            out[j, k] = 0.0
    for s in range(int(row[C_FILLED])):
        for j in range(p):
            for k in range(p):
                out[j, k] += _slot_entry(row, s, j, k)


# The recording's pruning bound is trusted only beyond this relative roundoff (of the matrices'
# scale): a trial within it of the best is decomposed as before.
BOUND_MARGIN = 1e-9


@kernel
def _trace_block(m: np.ndarray, p: int) -> float:
    acc = 0.0
    for j in range(p):
        acc += abs(m[j, j])
    return acc


@kernel
def _quad(m: np.ndarray, v: np.ndarray, p: int) -> float:
    """vᵀ·m·v over the leading p×p block."""
    acc = 0.0
    for j in range(p):
        row = 0.0
        for k in range(p):
            row += m[j, k] * v[k]
        acc += v[j] * row
    return acc


@kernel
def _slot_quad(row: np.ndarray, s: int, v: np.ndarray, p: int) -> float:
    """vᵀ·Φ̃_sᵀΦ̃_s·v = Σ_a (Φ̃_s,a·v)² of stack slot s."""
    base = C_STACK + s * SLOT
    acc = 0.0
    for a in range(3):
        d = 0.0
        for j in range(p):
            d += row[base + a * PMAX + j] * v[j]
        acc += d * d
    return acc


@kernel
def _store(row: np.ndarray, s: int, phi_s: np.ndarray, y: np.ndarray) -> None:
    base = C_STACK + s * SLOT
    for a in range(3):
        for j in range(PMAX):
            row[base + a * PMAX + j] = phi_s[a, j]
        row[base + 3 * PMAX + a] = y[a]


@kernel
def concurrent_record(row: np.ndarray, prm: np.ndarray, phi_s: np.ndarray, y: np.ndarray) -> None:
    """Offer one flight's point to its stack: a free slot takes a point with |Φ̃|_F > ρ; a full
    stack swaps it into the slot whose swap raises λ_min of the information most, if above now."""
    p = int(prm[Q_REG + RP_NPAR])
    size = int(prm[C_SIZE])
    norm2 = 0.0
    for a in range(3):
        for j in range(p):
            norm2 += phi_s[a, j] * phi_s[a, j]
    if not math.sqrt(norm2) > prm[C_FLOOR]:
        return
    filled = int(row[C_FILLED])
    if filled < size:
        _store(row, filled, phi_s, y)
        row[C_FILLED] = filled + 1
        return
    info = np.empty((1, p, p))
    _stack_info(row, p, info[0])
    lam_now = eigvalsh_rows(info)[0, 0]
    cand = stack_zeros((PMAX, PMAX))
    for j in range(p):
        for k in range(p):
            acc = 0.0
            for a in range(3):
                acc += phi_s[a, j] * phi_s[a, k]
            cand[j, k] = acc
    if lam_now != lam_now or not _finite(cand):  # (zeros beyond p)
        return  # every trial would be non-finite, the first of them NaN: nothing is stored
    # A swap can only win if an upper bound of its λ_min beats the best so far: the Rayleigh
    # quotient at the current weakest direction v, vᵀ(info − slot + cand)v ≥ λ_min(trial) for
    # any unit v. Trials whose bound is below max(λ_min now, the best trial so far) by more than
    # roundoff cannot change the choice (the scan keeps its order and its strict >), so they are
    # not decomposed: the same slot is chosen, at a fraction of the eigen-solves (most candidates
    # add less information in the weak direction than the slot they would replace).
    v = eigh_rows(info)[1][0, :, 0]
    info_v = _quad(info[0], v, p)
    cand_v = _quad(cand, v, p)
    margin = BOUND_MARGIN * (abs(lam_now) + _trace_block(info[0], p) + _trace_block(cand, p))
    slot = stack_zeros((PMAX, PMAX))
    trial = np.empty((1, p, p))
    best, best_lam = -1, -math.inf
    for s in range(size):
        upper = info_v - _slot_quad(row, s, v, p) + cand_v
        if upper + margin < (best_lam if best_lam > lam_now else lam_now):
            continue
        _slot_info(row, s, p, slot)
        for j in range(p):
            for k in range(p):
                trial[0, j, k] = info[0, j, k] - slot[j, k] + cand[j, k]
        lam = eigvalsh_rows(trial)[0, 0]
        if lam != lam:  # a NaN trial wins the argmax, and no NaN is better than λ_min now
            return
        if lam > best_lam:
            best, best_lam = s, lam
    if best_lam > lam_now:
        _store(row, best, phi_s, y)
        row[C_REPLACED] += 1.0


@kernel
def concurrent_step(row: np.ndarray, prm: np.ndarray, phi_s: np.ndarray, y: np.ndarray, dt_s: float) -> None:
    """Recording (every C_INTERVAL) and the normalised gradient on the point and the stack."""
    row[C_SINCE] += dt_s
    if row[C_SINCE] >= prm[C_INTERVAL] - 1e-12:
        concurrent_record(row, prm, phi_s, y)
        row[C_SINCE] = 0.0
    p = int(prm[Q_REG + RP_NPAR])
    theta_s = stack_zeros(PMAX)
    for j in range(p):
        theta_s[j] = row[Z_THETA + j] / row[Z_SCALE + j]
    grad = stack_zeros(PMAX)
    floor = prm[C_FLOOR]
    m2_now = 0.0
    for a in range(3):
        eps = 0.0
        for j in range(p):
            eps += phi_s[a, j] * theta_s[j]
        eps -= y[a]
        for j in range(p):
            grad[j] += phi_s[a, j] * eps
            m2_now += phi_s[a, j] * phi_s[a, j]
    grad_stack = stack_zeros(PMAX)
    m2_stack = 0.0
    for s in range(int(row[C_FILLED])):
        base = C_STACK + s * SLOT
        for a in range(3):
            eps = 0.0
            for j in range(p):
                eps += row[base + a * PMAX + j] * theta_s[j]
            eps -= row[base + 3 * PMAX + a]
            for j in range(p):
                v = row[base + a * PMAX + j]
                grad_stack[j] += v * eps
                m2_stack += v * v
    m2 = floor**2 + m2_now + m2_stack
    k_dt = dt_s * prm[C_RATE]
    for j in range(p):
        theta_s[j] = theta_s[j] - k_dt * (grad[j] + grad_stack[j]) / m2
        row[Z_THETA + j] = theta_s[j] * row[Z_SCALE + j]


@kernel
def concurrent_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float,
                      active: np.ndarray) -> None:
    """One control period for the active flights: the regression, and on a point the step."""
    phi = stack_zeros((3, PMAX))
    phi_s = stack_zeros((3, PMAX))
    head = stack_zeros((3, PMAX))
    y = stack_zeros(3)
    prim = stack_zeros(N_PRIMITIVES)
    for i in range(state.shape[0]):
        if active[i] and zoo_point(state[i], params[i], sig[i], dt_s, phi, y, prim, head, phi_s):
            concurrent_step(state[i], params[i], phi_s, y, dt_s)


@kernel
def concurrent_min_eig(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """λ_min of each flight's stack information Σ Φ̃_jᵀΦ̃_j (scaled units, N²·m²) into out (N,)."""
    for i in range(state.shape[0]):
        p = int(params[i, Q_REG + RP_NPAR])
        info = np.empty((1, p, p))
        _stack_info(state[i], p, info[0])
        out[i] = eigvalsh_rows(info)[0, 0]


class ConcurrentLearningEstimator(ZooKernelEstimator):
    """Concurrent learning with a singular-value-maximising data stack.

    Parameters
    ----------
    rate_1_s: k, the normalised gradient's rate, 1/s (dt·k < 2 for stability).
    stack_size: S, the number of recorded regression points (each 3 rows).
    record_interval_s: time between recording candidates, s.
    floor_nm: ρ, normaliser floor and minimum |Φ̃|_F of a recorded point, N·m (scaled units).
    filter_rate_1_s: λ of the filtered torque regression, 1/s.
    tau_motor_s, products, bias: regression options (see :class:`.TorqueRegression`).
    prior_rel_std, products_prior_rel_std, bias_prior_std_nm: the scaling σ (see
        :class:`.RegressionEstimator`).
    """

    name = "concurrent"
    KIND = KIND_CONCURRENT
    P_WIDTH = CONCURRENT_P
    reset_kernel = staticmethod(concurrent_reset)
    update_kernel = staticmethod(concurrent_update)
    answer_kernel = staticmethod(zoo_answer)

    def __init__(
        self,
        rate_1_s: float = 50.0,
        stack_size: int = 20,
        record_interval_s: float = 0.05,
        floor_nm: float = 1e-4,
        filter_rate_1_s: float = 20.0,
        tau_motor_s: float | None = None,
        products: bool = False,
        bias: bool = False,
        prior_rel_std: float = 0.5,
        products_prior_rel_std: float = 0.1,
        bias_prior_std_nm: float = 0.02,
    ) -> None:
        super().__init__(filter_rate_1_s, tau_motor_s, products, bias, prior_rel_std, products_prior_rel_std,
                         bias_prior_std_nm)
        if rate_1_s < 0 or int(stack_size) < 1 or record_interval_s <= 0 or floor_nm <= 0:
            raise ValueError("rate_1_s ≥ 0, stack_size ≥ 1, record_interval_s > 0 and floor_nm > 0 needed")
        self.rate_1_s = float(rate_1_s)
        self.stack_size = int(stack_size)
        self.record_interval_s = float(record_interval_s)
        self.floor_nm = float(floor_nm)
        self.WIDTH = concurrent_width(self.stack_size)
        self.reset((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))

    def own_params(self, row: np.ndarray) -> None:
        row[C_RATE], row[C_SIZE] = self.rate_1_s, self.stack_size
        row[C_INTERVAL], row[C_FLOOR] = self.record_interval_s, self.floor_nm

    @property
    def n_replacements(self) -> int:
        """Stack replacements so far, summed over the flights."""
        return int(np.sum(self.state[:, C_REPLACED]))

    def clear_stack(self) -> None:
        """Forget the recorded data (after a known change of the vehicle)."""
        concurrent_clear(self.state, self.params)

    def stack_min_eig(self) -> Any:
        """λ_min of the stack's information Σ Φ̃_jᵀΦ̃_j (scaled units, N²·m²), per flight."""
        out = np.empty(self.n_flights)
        concurrent_min_eig(self.state, self.params, out)
        return self._column(out)

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["stack_min_eig"] = self.stack_min_eig()
        out["stack_replacements"] = self.n_replacements
        return out
