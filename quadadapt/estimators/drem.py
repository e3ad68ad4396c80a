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
symmetric Ω_n = Q·Λ·Qᵀ the adjugate is Q·diag(Π_{j≠i} λ_j)·Qᵀ, well defined even when Ω_n is singular.

Estimation: one scalar normalised gradient per parameter,

    dθ̃_i/dt = k·Δ·(𝒴_i − Δ·θ̃_i) / (Δ² + δ)

integrated exactly over the period with Δ, 𝒴 held (unconditionally stable). Each θ̃_i converges
monotonically, at rate k·Δ²/(Δ² + δ), when Δ is not square-integrable (the DREM condition, weaker
than persistent excitation of Φ).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import RateSignals, from_rows
from .regression import RegressionEstimator, RegressionPoint, eigh_rows, make_regression


class DREMEstimator(RegressionEstimator):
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
        super().__init__(
            make_regression("filter", filter_rate_1_s, 1.0, tau_motor_s, products, bias),
            prior_rel_std=prior_rel_std,
            products_prior_rel_std=products_prior_rel_std,
            bias_prior_std_nm=bias_prior_std_nm,
        )
        if rate_1_s < 0 or extension_forgetting_1_s < 0 or det_floor <= 0:
            raise ValueError("rate_1_s ≥ 0, extension_forgetting_1_s ≥ 0 and det_floor > 0 needed")
        self.rate_1_s = float(rate_1_s)
        self.extension_forgetting_1_s = float(extension_forgetting_1_s)
        self.det_floor = float(det_floor)

    def _reset_state(self, n: int) -> None:
        p = self.layout.n
        self._omega = np.zeros((n, p, p))
        self._yv = np.zeros((n, p))
        self._delta = np.zeros(n)

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        if point is None:
            return
        p = self.layout.n
        phi_s = self.scaled(point)
        g = np.exp(-self.extension_forgetting_1_s * dt_s)
        self._omega = g * self._omega + dt_s * np.einsum("naj,nak->njk", phi_s, phi_s)
        self._yv = g * self._yv + dt_s * np.einsum("naj,na->nj", phi_s, point.y)
        mean_eig = np.trace(self._omega, axis1=1, axis2=2) / p
        ok = mean_eig > 0
        c = np.where(ok, mean_eig, 1.0)
        omega_n = self._omega / c[:, None, None]
        yn = self._yv / c[:, None]
        lam, q = eigh_rows(0.5 * (omega_n + np.swapaxes(omega_n, 1, 2)))
        lam = np.maximum(lam, 0.0)  # PSD up to roundoff
        delta = np.prod(lam, axis=1)
        # adj(Ω_n) = Q·diag(Π_{j≠i} λ_j)·Qᵀ
        # Π_{j≠i} λ_j from prefix and suffix products (no division: λ may be 0).
        ones = np.ones((lam.shape[0], 1))
        prefix = np.cumprod(np.concatenate([ones, lam[:, :-1]], axis=1), axis=1)
        suffix = np.cumprod(np.concatenate([ones, lam[:, :0:-1]], axis=1), axis=1)[:, ::-1]
        others = prefix * suffix
        mixed = np.einsum("nij,nj,nkj,nk->ni", q, others, q, yn)
        delta = np.where(ok, delta, 0.0)
        mixed = np.where(ok[:, None], mixed, 0.0)
        theta_s = self._theta / self._scale
        d2 = delta * delta
        r = self.rate_1_s * d2 / (d2 + self.det_floor)
        x = r * dt_s
        # φ1(x) = (1 − e^(−x))/x, the exact step of a scalar linear ODE held over the period.
        phi1 = np.where(x > 1e-12, -np.expm1(-x) / np.maximum(x, 1e-300), 1.0)
        rate = self.rate_1_s * delta[:, None] * (mixed - delta[:, None] * theta_s) / (d2 + self.det_floor)[:, None]
        theta_s = theta_s + dt_s * phi1[:, None] * rate
        self._theta = theta_s * self._scale
        self._delta = delta

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["drem_delta"] = from_rows(self._delta[:, None], self._like)[0]
        return out
