"""Recursive least squares with exponential forgetting, covariance limiting and resetting.

Regression (see :mod:`.regression`): each point gives three rows φ_a·θ = y_a (a = x, y, z), by
default in the integrated momentum form over disjoint windows (errors independent between points
when the torque errors are white). In scaled parameters θ̃ = θ/σ (prior std σ, P0 = I), rows are
processed one at a time (Ljung & Söderström 1983, §2.6; Ljung 1999, §11.2):

    P ← P/λ                              once per point, λ = exp(−span/T_forget) (1 without forgetting)
    K = P·φ / (1 + φᵀP·φ)
    θ̃ ← θ̃ + K·(y − φᵀθ̃)
    P ← P − K·φᵀP

Without forgetting this is exactly the batch minimiser of |θ̃ − θ̃0|² + Σ (y − φᵀθ̃)² (tested to 1e-9).

Covariance limiting (against wind-up of P under forgetting in unexcited directions): bounded trace
(P ← P·c/tr P when tr P > c) and/or bounded eigenvalues (P ← Q·min(Λ, c)·Qᵀ). Covariance resetting
(Goodwin & Sin 1984; Ioannou & Sun 1996, §4.6): P ← P0 when its smallest eigenvalue falls below a
floor, so the gain never vanishes and the estimate can follow a change.

Uncertainty: the minimised cost per axis row is accumulated exactly through the a-priori residuals,
V_a += ε²/(1 + φᵀPφ) (Ljung & Söderström 1983, eq. 2.20), giving a residual variance
s²_a = V_a/(n_a − p/3). The covariance is the sandwich
Cov(θ̃) = P·(w_prior·I + Σ_a s²_a·Σ λ^(2(k−j)) φ_a φ_aᵀ)·P (White 1980; with equal s²_a and no
forgetting it is s²·P), and ci95 = 1.96·√diag, in kg·m². It is honest when the points' errors are
independent (the window form, white torque errors); with the filter form or under resetting/limiting
it is an approximation.

The :class:`.IVEstimator` reuses the same recursion with instruments in place of φ in the gain.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import RateSignals, Vec3, from_rows
from .regression import RegressionEstimator, RegressionPoint, eigh_rows, make_regression

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal

# Hard bound on tr P per parameter (scaled units, P0 = I): the largest trace bound the schema
# allows. Forgetting divides P by λ = exp(−span/T) per point; with T far below the span λ
# underflows to 0 (P/λ = ∞, then NaN, then LinAlgError in eigh), and over a long unexcited flight
# P/λ^k overflows. Capping the growth keeps P finite whatever T; a well-posed flight never gets
# near it (bit-identical numbers below it).
P_TRACE_HARD_PER_PARAMETER = 1e12


def recursive_rows(
    theta: np.ndarray,
    p_mat: np.ndarray,
    phi: np.ndarray,
    y: np.ndarray,
    z: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One point's rows through (instrumental-variable) RLS, N flights at once.

    theta (N, p), p_mat (N, p, p), phi/z (N, 3, p), y (N, 3). With z None this is RLS (z = φ).
    Returns the new θ, P, the a-priori residuals ε (N, 3) and the denominators 1 + φᵀPz (N, 3).
    """
    theta = theta.copy()
    p_mat = p_mat.copy()
    eps = np.empty(y.shape)
    den = np.empty(y.shape)
    for a in range(3):
        f = phi[:, a, :]
        g = f if z is None else z[:, a, :]
        pz = np.einsum("nij,nj->ni", p_mat, g)
        d = 1.0 + np.einsum("ni,ni->n", f, pz)
        k = pz / d[:, None]
        e = y[:, a] - np.einsum("ni,ni->n", f, theta)
        theta += k * e[:, None]
        # P − K·φᵀP; for RLS P is symmetric so φᵀP = (Pφ)ᵀ.
        ftp = pz if z is None else np.einsum("ni,nij->nj", f, p_mat)
        p_mat -= k[:, :, None] * ftp[:, None, :]
        eps[:, a] = e
        den[:, a] = d
    return theta, p_mat, eps, den


class RLSEstimator(RegressionEstimator):
    """Recursive least squares on the torque regression.

    Parameters
    ----------
    form: regression form, ``"window"`` (default: disjoint windows, honest intervals) or ``"filter"``.
    window_s: window length of the window form, s.
    filter_rate_1_s: bandwidth λ of the filter form, 1/s.
    tau_motor_s: nominal rotor time constant for the torque lag model, s (None: commanded torque).
    products: estimate the products of inertia too (full tensor, 6 inertia parameters).
    bias: estimate a constant torque bias (3 parameters, N·m; covers a CoM offset).
    forgetting_time_s: time constant T of exponential forgetting, s (λ = exp(−span/T) per point);
        None: no forgetting (the estimate is the batch LS of all data).
    cov_trace_max: bound on tr P in scaled units (P0 = I has trace p); None: no bound.
    cov_eig_max: bound on each eigenvalue of P in scaled units (P0 = I); None: no bound.
    reset_min_eig: reset P to P0 when its smallest eigenvalue (scaled units) drops below this;
        None: never.
    prior_rel_std, products_prior_rel_std, bias_prior_std_nm: prior standard deviations: per
        diagonal inertia as a fraction of its initial estimate, per product as a fraction of the
        mean initial inertia, per bias component in N·m. They set P0 and the scaling.
    row_std_nm: assumed std of one row's equation error, N·m: the data's weight against the
        prior (P0 = I in units where rows are divided by it). The interval does not use it.
    """

    name = "rls"

    def __init__(
        self,
        form: str = "window",
        window_s: float = 0.05,
        filter_rate_1_s: float = 20.0,
        tau_motor_s: float | None = None,
        products: bool = False,
        bias: bool = False,
        forgetting_time_s: float | None = None,
        cov_trace_max: float | None = None,
        cov_eig_max: float | None = None,
        reset_min_eig: float | None = None,
        prior_rel_std: float = 0.5,
        products_prior_rel_std: float = 0.1,
        bias_prior_std_nm: float = 0.02,
        row_std_nm: float = 1e-3,
    ) -> None:
        super().__init__(
            make_regression(form, filter_rate_1_s, window_s, tau_motor_s, products, bias),
            prior_rel_std=prior_rel_std,
            products_prior_rel_std=products_prior_rel_std,
            bias_prior_std_nm=bias_prior_std_nm,
            row_std_nm=row_std_nm,
        )
        for label, value in (
            ("forgetting_time_s", forgetting_time_s),
            ("cov_trace_max", cov_trace_max),
            ("cov_eig_max", cov_eig_max),
            ("reset_min_eig", reset_min_eig),
        ):
            if value is not None and value <= 0:
                raise ValueError(f"{label} must be positive or None")
        self.forgetting_time_s = forgetting_time_s
        self.cov_trace_max = cov_trace_max
        self.cov_eig_max = cov_eig_max
        self.reset_min_eig = reset_min_eig

    def _reset_state(self, n: int) -> None:
        p = self.layout.n
        self._p = np.broadcast_to(np.eye(p), (n, p, p)).copy()
        self._cost = np.zeros((n, 3))  # minimised cost per axis row (scaled units, N·m²)
        self._rows = np.zeros((n, 3))  # (forgetting-weighted) number of rows per axis
        self._gram = np.zeros((n, 3, p, p))  # Σ λ^2(k−j) g_a g_aᵀ per axis (g = instrument or φ)
        self._prior_w2 = np.ones(n)  # weight² of the prior pseudo-observation in the sandwich
        self.n_resets = 0

    def _instrument(self, phi_s: np.ndarray) -> Any:
        """The instrument rows (N, 3, p) for this point; None: RLS itself (z = φ); False: no
        instrument yet, skip the point. The IV subclass overrides it."""
        return None

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        if point is None:
            return
        phi_s, y_s = self.whitened(point)
        self._point_now = point
        z = self._instrument(phi_s)
        if z is False:  # the instrument is not available yet
            return
        with np.errstate(under="ignore"):  # exp(−span/T) → 0 for T ≪ span is meant: forget everything
            lam = 1.0 if self.forgetting_time_s is None else float(np.exp(-point.span_s / self.forgetting_time_s))
        self._last_lambda = lam
        p_mat = self._grow(lam)
        self._cost *= lam
        self._rows *= lam
        self._gram *= lam * lam
        self._prior_w2 *= lam * lam
        theta_s = self._theta / self._scale
        theta_s, p_mat, eps, den = recursive_rows(theta_s, p_mat, phi_s, y_s, z)
        self._theta = theta_s * self._scale
        g = phi_s if z is None else z
        self._gram += g[:, :, :, None] * g[:, :, None, :]
        self._account(theta_s, phi_s, y_s, eps, den)
        self._rows += 1.0
        if z is None:
            p_mat = 0.5 * (p_mat + np.swapaxes(p_mat, 1, 2))  # keep P symmetric against roundoff
        self._p = self._limit(p_mat)

    def _grow(self, lam: float) -> np.ndarray:
        """P/λ, with tr P capped at the hard bound (see P_TRACE_HARD_PER_PARAMETER)."""
        if lam == 1.0:
            return self._p / lam
        cap = P_TRACE_HARD_PER_PARAMETER * self.layout.n
        tr = np.trace(self._p, axis1=1, axis2=2)
        fits = tr <= lam * cap  # tr P/λ ≤ cap, without dividing (λ may be 0)
        if fits.all():
            return self._p / lam
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            grown = self._p / lam if lam > 0 else np.zeros_like(self._p)
            capped = self._p * (cap / np.maximum(tr, 1e-300))[:, None, None]
        return np.where(fits[:, None, None], grown, capped)

    def _account(self, theta_s, phi_s, y, eps, den) -> None:
        """Residual bookkeeping for the interval: RLS's exact cost recursion."""
        self._cost += eps * eps / den

    def _limit(self, p_mat: np.ndarray) -> np.ndarray:
        p = self.layout.n
        if self.cov_trace_max is not None:
            tr = np.trace(p_mat, axis1=1, axis2=2)
            factor = np.where(tr > self.cov_trace_max, self.cov_trace_max / np.maximum(tr, 1e-300), 1.0)
            p_mat = p_mat * factor[:, None, None]
        if self.cov_eig_max is not None or self.reset_min_eig is not None:
            sym = 0.5 * (p_mat + np.swapaxes(p_mat, 1, 2))
            # A non-finite row (a flight whose estimate is lost, reported by its guard) gives
            # NaN, not LinAlgError: the other flights of a batch go on.
            lam, q = eigh_rows(sym)
            if self.cov_eig_max is not None and np.any(lam > self.cov_eig_max):
                lam_c = np.minimum(lam, self.cov_eig_max)
                p_mat = np.einsum("nij,nj,nkj->nik", q, lam_c, q)
                lam = lam_c
            if self.reset_min_eig is not None:
                reset = lam[:, 0] < self.reset_min_eig
                if np.any(reset):
                    p_mat = np.where(reset[:, None, None], np.eye(p)[None], p_mat)
                    self.n_resets += int(reset.sum())
        return p_mat

    def _meat(self) -> np.ndarray:
        """The sandwich's middle (N, p, p), scaled units."""
        p = self.layout.n
        dof = np.maximum(self._rows - p / 3.0, 1.0)
        s2 = self._cost / dof  # (N, 3)
        return self._prior_w2[:, None, None] * np.eye(p)[None] + np.einsum("na,naij->nij", s2, self._gram)

    def covariance_rows(self) -> np.ndarray:
        """Cov(θ) in SI units (N, p, p), the sandwich of the module docstring."""
        meat = self._meat()
        cov_s = np.einsum("nij,njk,nlk->nil", self._p, meat, self._p)
        return cov_s * self._scale[:, :, None] * self._scale[:, None, :]

    def ci95_kg_m2(self) -> Vec3:
        cov = self.covariance_rows()
        half = Z95 * np.sqrt(np.maximum(np.diagonal(cov, axis1=1, axis2=2)[:, :3], 0.0))
        return from_rows(half, self._like)

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["cov_trace"] = from_rows(np.trace(self._p, axis1=1, axis2=2)[:, None], self._like)[0]
        out["cov_resets"] = self.n_resets
        return out
