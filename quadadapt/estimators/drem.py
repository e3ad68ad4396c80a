"""DREM: dynamic regressor extension and mixing.

Aranovskiy, Bobtsov, Ortega & Pyrkin 2017 (IEEE TAC 62(7), "Performance enhancement of parameter
estimators via dynamic regressor extension and mixing"); the Kreisselmeier-type extension used here
is from Ortega, Nikiforov & Gerasimov 2020 (Annual Reviews in Control, "On modified parameter
estimators for identification and adaptive control").

Regression: the filtered torque regression Φ·θ = y (filter form, :mod:`.regression`), scaled
parameters θ̃ = θ/σ, Φ̃ = Φ·diag(σ).

Extension (an LTI filter, Kreisselmeier's): integrate the regression's normal equations through a
stable first-order filter with forgetting rate μ,

    Ω̇ = −μ·Ω + Φ̃ᵀΦ̃,   Ẏ = −μ·Y + Φ̃ᵀy            ⇒   Y = Ω·θ̃  (square, p × p, exactly)

discretised exactly for one point held per period (Ω ← e^(−μdt)·Ω + dt·Φ̃ᵀΦ̃).

Mixing: multiply by the adjugate, adj(Ω)·Ω = det(Ω)·I, giving p decoupled scalar regressions

    𝒴_i = Δ·θ̃_i,   Δ = det(Ω_n),   𝒴 = adj(Ω_n)·Y_n,   Ω_n = Ω/(tr Ω / p), Y_n = Y/(tr Ω / p)

(the normalisation by the mean eigenvalue makes Δ ∈ [0, 1] a pure conditioning measure). For the
positive definite Ω_n (an exciting path) Δ and 𝒴 = Δ·Ω_n⁻¹·Y_n come from its Cholesky factor; for a
semidefinite one, from Ω_n = Q·Λ·Qᵀ: the adjugate Q·diag(Π_{j≠i} λ_j)·Qᵀ, well defined when Ω_n is
singular.

Estimation: one scalar normalised gradient per parameter,

    dθ̃_i/dt = k·Δ·(𝒴_i − Δ·θ̃_i) / (Δ² + δ)

integrated exactly over the period with Δ, 𝒴 held (unconditionally stable). Each θ̃_i converges
monotonically, at rate k·Δ²/(Δ² + δ), when Δ is not square-integrable (the DREM condition, weaker
than persistent excitation of Φ).

Stage form (:mod:`quadadapt.jit`, KIND_DREM): ``drem_reset``, ``drem_update``, and the shared
``stage.zoo_answer``.
State row (N, DREM_WIDTH): the shared head of :mod:`.stage` (θ, σ, θ(0), the regression), then

    D_OMEGA   53:134   Ω, PMAX × PMAX row-major (the p × p top-left block is used)
    D_YV      134:143  Y (PMAX)
    D_DELTA   143      Δ of the last point

Parameter row (N, DREM_P): the head of :mod:`.stage`, then D_RATE (k, 1/s), D_MU (μ, 1/s),
D_FLOOR (δ).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

from .base import KIND_DREM
from .regression import N_PRIMITIVES, PMAX, RP_NPAR, eigh_rows
from .stage import Q_END, Q_REG, Z_END, Z_SCALE, Z_THETA, ZooKernelEstimator, zoo_answer, zoo_point, zoo_reset_row

D_OMEGA = Z_END
D_YV = D_OMEGA + PMAX * PMAX
D_DELTA = D_YV + PMAX
DREM_WIDTH = D_DELTA + 1
D_RATE, D_MU, D_FLOOR = Q_END, Q_END + 1, Q_END + 2
DREM_P = Q_END + 3


@kernel
def drem_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """θ = I0, empty extension (Ω = 0, Y = 0, Δ = 0) for every flight."""
    for i in range(state.shape[0]):
        for j in range(DREM_WIDTH):
            state[i, j] = 0.0
        zoo_reset_row(state[i], params[i], inertia_0[i])


@kernel
def _omega_n(row: np.ndarray, j: int, k: int, c: float) -> float:
    """Ω_n[j, k], symmetrised: Ω/c with c = tr Ω/p."""
    return 0.5 * (row[D_OMEGA + j * PMAX + k] / c + row[D_OMEGA + k * PMAX + j] / c)


@kernel
def drem_step(row: np.ndarray, prm: np.ndarray, phi_s: np.ndarray, y: np.ndarray, dt_s: float) -> None:
    """Extension, mixing and the scalar gradients for one flight's point (Φ̃ (3, PMAX), y (3,))."""
    p = int(prm[Q_REG + RP_NPAR])
    g = math.exp(-prm[D_MU] * dt_s)
    for j in range(p):
        for k in range(p):
            acc = 0.0
            for a in range(3):
                acc += phi_s[a, j] * phi_s[a, k]
            row[D_OMEGA + j * PMAX + k] = g * row[D_OMEGA + j * PMAX + k] + dt_s * acc
        acc = 0.0
        for a in range(3):
            acc += phi_s[a, j] * y[a]
        row[D_YV + j] = g * row[D_YV + j] + dt_s * acc
    trace = 0.0
    for j in range(p):
        trace += row[D_OMEGA + j * PMAX + j]
    mean_eig = trace / p
    ok = mean_eig > 0
    c = mean_eig if ok else 1.0
    delta = 0.0
    mixed = stack_zeros(PMAX)  # 𝒴 = adj(Ω_n)·Y_n
    if ok:
        # Ω_n positive definite (the exciting case): Cholesky Ω_n = L·Lᵀ, Δ = Π L_jj², and
        # adj(Ω_n)·Y_n = Δ·Ω_n⁻¹·Y_n by two triangular solves: p³/6 flops in place of an eigen-
        # decomposition (numba's LAPACK eigh cost 1.96 µs a period).
        chol = stack_zeros((PMAX, PMAX))
        definite = True
        for j in range(p):
            for k in range(j + 1):
                acc = _omega_n(row, j, k, c)
                for m in range(k):
                    acc -= chol[j, m] * chol[k, m]
                if k < j:
                    chol[j, k] = acc / chol[k, k]
                elif acc > 0.0:
                    chol[j, j] = math.sqrt(acc)
                else:
                    definite = False  # singular or indefinite to rounding: the eigen path below
            if not definite:
                break
        if definite:
            delta = 1.0
            for j in range(p):
                delta *= chol[j, j] * chol[j, j]
            z = stack_zeros(PMAX)
            for j in range(p):  # L·z = Y_n
                acc = row[D_YV + j] / c
                for k in range(j):
                    acc -= chol[j, k] * z[k]
                z[j] = acc / chol[j, j]
            for j in range(p - 1, -1, -1):  # Lᵀ·x = z
                acc = z[j]
                for k in range(j + 1, p):
                    acc -= chol[k, j] * z[k]
                z[j] = acc / chol[j, j]
            for j in range(p):
                mixed[j] = delta * z[j]
        else:
            # Semidefinite: the eigen form, adj(Ω_n) = Q·diag(Π_{j≠i} λ_j)·Qᵀ (λ < 0 clipped to
            # 0), well defined when Ω_n is singular (then Δ = 0 and the step below is 0 anyway).
            sym = np.empty((1, p, p))
            for j in range(p):
                for k in range(p):
                    sym[0, j, k] = _omega_n(row, j, k, c)
            lam_rows, q_rows = eigh_rows(sym)
            lam, q = lam_rows[0], q_rows[0]
            delta = 1.0
            for j in range(p):
                if lam[j] < 0.0:  # PSD up to roundoff (NaN stays NaN)
                    lam[j] = 0.0
                delta *= lam[j]
            # The products from prefix and suffix products (no division: λ may be 0).
            others = stack_zeros(PMAX)
            prefix = 1.0
            for j in range(p):
                others[j] = prefix
                prefix *= lam[j]
            suffix = 1.0
            for j in range(p - 1, -1, -1):
                others[j] = others[j] * suffix
                suffix *= lam[j]
            for i in range(p):
                acc = 0.0
                for k in range(p):
                    yn = row[D_YV + k] / c
                    for j in range(p):
                        acc += q[i, j] * others[j] * q[k, j] * yn
                mixed[i] = acc
    d2 = delta * delta
    floor, rate_k = prm[D_FLOOR], prm[D_RATE]
    r = rate_k * d2 / (d2 + floor)
    x = r * dt_s
    # φ1(x) = (1 − e^(−x))/x, the exact step of a scalar linear ODE held over the period.
    phi1 = -math.expm1(-x) / max(x, 1e-300) if x > 1e-12 else 1.0
    for i in range(p):
        scale = row[Z_SCALE + i]
        theta_s = row[Z_THETA + i] / scale
        rate = rate_k * delta * (mixed[i] - delta * theta_s) / (d2 + floor)
        theta_s = theta_s + dt_s * phi1 * rate
        row[Z_THETA + i] = theta_s * scale
    row[D_DELTA] = delta


@kernel
def drem_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float, active: np.ndarray) -> None:
    """One control period for the active flights: the regression, and on a point the DREM step."""
    phi = stack_zeros((3, PMAX))
    phi_s = stack_zeros((3, PMAX))
    head = stack_zeros((3, PMAX))
    y = stack_zeros(3)
    prim = stack_zeros(N_PRIMITIVES)
    for i in range(state.shape[0]):
        if active[i] and zoo_point(state[i], params[i], sig[i], dt_s, phi, y, prim, head, phi_s):
            drem_step(state[i], params[i], phi_s, y, dt_s)


class DREMEstimator(ZooKernelEstimator):
    """DREM with a Kreisselmeier (filtered normal equations) extension and adjugate mixing.

    Parameters
    ----------
    rate_1_s: k, the scalar gradients' rate, 1/s.
    extension_forgetting_1_s: μ, the extension filter's forgetting rate, 1/s (0: pure integral).
    det_floor: δ in the normalisation (Δ² + δ): below √δ the scalar gradients slow down.
    filter_rate_1_s: λ of the filtered torque regression, 1/s.
    tau_motor_s, products, bias: regression options (see :class:`.TorqueRegression`).
    prior_rel_std, products_prior_rel_std, bias_prior_std_nm: the scaling σ (see
        :class:`.RegressionEstimator`).
    """

    name = "drem"
    KIND = KIND_DREM
    WIDTH = DREM_WIDTH
    P_WIDTH = DREM_P
    reset_kernel = staticmethod(drem_reset)
    update_kernel = staticmethod(drem_update)
    answer_kernel = staticmethod(zoo_answer)

    def __init__(
        self,
        rate_1_s: float = 20.0,
        extension_forgetting_1_s: float = 0.5,
        det_floor: float = 1e-10,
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
        if rate_1_s < 0 or extension_forgetting_1_s < 0 or det_floor <= 0:
            raise ValueError("rate_1_s ≥ 0, extension_forgetting_1_s ≥ 0 and det_floor > 0 needed")
        self.rate_1_s = float(rate_1_s)
        self.extension_forgetting_1_s = float(extension_forgetting_1_s)
        self.det_floor = float(det_floor)
        self.reset((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))

    def own_params(self, row: np.ndarray) -> None:
        row[D_RATE], row[D_MU], row[D_FLOOR] = self.rate_1_s, self.extension_forgetting_1_s, self.det_floor

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["drem_delta"] = self._column(self.state[:, D_DELTA])
        return out
