"""The torque regression every regression-based estimator of the zoo shares (pure numpy).

Plant (body frame, rigid body about its CoM):

    I·ν̇ + ν × (I·ν) = τ + b

with ν = (p, q, r) the body rates, τ the torque the rotors produce and b a constant torque bias
(e.g. the thrust acting at an offset CoM). The left side is linear in the parameters
θ = (Ix, Iy, Iz[, Ixy, Ixz, Iyz][, bx, by, bz]), the products being the tensor's off-diagonal
elements (``I[0,1], I[0,2], I[1,2]``, MuJoCo's ``fullinertia`` convention). Expanding ν × (I·ν):

    x: Ix·ṗ − (Iy−Iz)·q·r + Ixy·(q̇ − p·r) + Ixz·(ṙ + p·q) + Iyz·(q² − r²)
    y: Iy·q̇ − (Iz−Ix)·p·r + Ixy·(ṗ + q·r) + Ixz·(r² − p²) + Iyz·(ṙ − p·q)
    z: Iz·ṙ − (Ix−Iy)·p·q + Ixy·(p² − q²) + Ixz·(ṗ − q·r) + Iyz·(q̇ + p·r)

No rate is differentiated. Integrating the equation over one control period [t_k, t_k+1] gives
the *momentum increment* form, exact up to the quadrature of the gyroscopic term:

    A(ν_k+1 − ν_k)·θ + (∫ B(ν) dt)·θ = ∫ τ dt + b·dt

where A(·) holds the rate increments and B(ν) the quadratic products (pp, qq, rr, qr, pr, pq),
integrated by the trapezoid rule over the two samples (local error O(dt³)). Every linear
combination of valid increment equations is valid, so the two *forms* offered here are both exact
in the same sense:

- ``"filter"``: the increments are passed through the discrete first-order filter
  X_k+1 = g·X_k + (1 − g)/dt · ΔX_k, g = exp(−λ·dt). This is the λ/(s+λ) filtered regression
  (the ν̇ column becomes λ·(ν − ν_f)), one regression point per control period (rows correlated).
- ``"window"``: the increments are summed over disjoint windows of ``window_s`` and divided by the
  window length, one point per window (the integrated momentum form; with white torque errors the
  points are independent, which is what an honest covariance needs).

Both are normalised so y is a torque (N·m) and Φ has units of rad/s² (rate-squared columns in
(rad/s)², the bias column dimensionless).

Torque source: the commanded ``tau_cmd_nm`` held over the period (zero-order hold), or, with
``tau_motor_s``, the commanded torque through a first-order lag T·τ̇ = τ_cmd − τ, integrated
exactly over the held period:

    ∫ τ dt = τ_cmd·dt + (τ_k − τ_cmd)·T·(1 − e^(−dt/T)),   τ_k+1 = τ_cmd + (τ_k − τ_cmd)·e^(−dt/T).

Sources: Ljung, *System Identification* (1999), ch. 7 (prediction-error regressions, filtered
regressors); Slotine & Li, *Applied Nonlinear Control* (1991), §8.8 (filtered torque regression
for composite adaptation); Söderström & Stoica, *System Identification* (1989).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Estimator, RateSignals, Vec3, as_rows, from_rows, w1_from_inertia

# Layout of the primitive signals the forms filter/sum (one row per flight):
#   0:3 rate increments Δν (rad/s), 3:9 ∫(pp, qq, rr, qr, pr, pq) dt, 9:12 ∫τ dt, 12 ∫1 dt.
N_PRIMITIVES = 13
_PP, _QQ, _RR, _QR, _PR, _PQ = range(3, 9)


def eigh_rows(sym: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh`` over stacked symmetric matrices (..., p, p), a non-finite matrix giving
    NaN eigenvalues and vectors instead of LinAlgError: in a batch one flight's lost estimate
    (reported by its guard) must not stop the estimator for the others. Finite input: eigh's
    own bits."""
    finite = np.isfinite(sym).all(axis=(-2, -1))
    if finite.all():
        return np.linalg.eigh(sym)
    lam, q = np.linalg.eigh(np.where(finite[..., None, None], sym, np.eye(sym.shape[-1])))
    return np.where(finite[..., None], lam, np.nan), np.where(finite[..., None, None], q, np.nan)


def eigvalsh_rows(sym: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh`` like :func:`eigh_rows` (NaN for a non-finite matrix)."""
    finite = np.isfinite(sym).all(axis=(-2, -1))
    if finite.all():
        return np.linalg.eigvalsh(sym)
    lam = np.linalg.eigvalsh(np.where(finite[..., None, None], sym, np.eye(sym.shape[-1])))
    return np.where(finite[..., None], lam, np.nan)


@dataclass(frozen=True)
class ParameterLayout:
    """Which parameters the regression carries: 3 diagonal inertias, optionally the 3 products
    (Ixy, Ixz, Iyz) and optionally a constant torque bias (bx, by, bz)."""

    products: bool = False
    bias: bool = False

    @property
    def n_inertia(self) -> int:
        return 6 if self.products else 3

    @property
    def n(self) -> int:
        return self.n_inertia + (3 if self.bias else 0)

    @property
    def names(self) -> tuple[str, ...]:
        names = ["Ix", "Iy", "Iz"] + (["Ixy", "Ixz", "Iyz"] if self.products else [])
        return tuple(names + (["bx", "by", "bz"] if self.bias else []))


def regressor_from_primitives(prim: np.ndarray, layout: ParameterLayout) -> tuple[np.ndarray, np.ndarray]:
    """Filtered/windowed primitives (N, 13) → Φ (N, 3, p), y (N, 3) with Φ·θ = y.

    The primitives must already be normalised (divided by the period or window length), so the
    first three are "filtered ν̇" (rad/s²) and y is a torque (N·m)."""
    n = prim.shape[0]
    ap, aq, ar = prim[:, 0], prim[:, 1], prim[:, 2]
    pp, qq, rr, qr, pr, pq = (prim[:, j] for j in range(3, 9))
    phi = np.zeros((n, 3, layout.n))
    # Diagonal inertias (see the module docstring for the expansion).
    phi[:, 0, 0], phi[:, 0, 1], phi[:, 0, 2] = ap, -qr, qr
    phi[:, 1, 0], phi[:, 1, 1], phi[:, 1, 2] = pr, aq, -pr
    phi[:, 2, 0], phi[:, 2, 1], phi[:, 2, 2] = -pq, pq, ar
    if layout.products:
        phi[:, 0, 3], phi[:, 0, 4], phi[:, 0, 5] = aq - pr, ar + pq, qq - rr
        phi[:, 1, 3], phi[:, 1, 4], phi[:, 1, 5] = ap + qr, rr - pp, ar - pq
        phi[:, 2, 3], phi[:, 2, 4], phi[:, 2, 5] = pp - qq, ap - qr, aq + pr
    if layout.bias:
        # The bias enters the right side; moved to the left it is −b·∫1 dt.
        k = layout.n_inertia
        for i in range(3):
            phi[:, i, k + i] = -prim[:, 12]
    return phi, prim[:, 9:12].copy()


@dataclass
class RegressionPoint:
    """One regression point for N flights: Φ (N, 3, p) · θ = y (N, 3).

    prim: the normalised primitives it was built from (N, 13), for estimators that need the
    filtered ν̇, f = (qr, pr, pq) or τ separately. span_s: the time the point summarises (the window
    length, or the control period for the filter form). phi_head (window form, windows of ≥ 2
    periods): Φ of the same window without its last period, so it shares no rate sample with the
    next window (an instrument for it)."""

    phi: np.ndarray
    y: np.ndarray
    prim: np.ndarray
    span_s: float
    phi_head: np.ndarray | None = None


class TorqueRegression:
    """Builds regression points from the stream of :class:`RateSignals` (N flights at once).

    Parameters
    ----------
    form: ``"filter"`` (one point per period, λ/(s+λ) filtered) or ``"window"`` (one point per
        disjoint window, integrated momentum form).
    filter_rate_1_s: λ of the filter form, 1/s (bandwidth of the regression; higher follows
        faster, passes more noise).
    window_s: window length of the window form, s (rounded to whole control periods, ≥ 1).
    tau_motor_s: nominal rotor time constant T, s; None uses the commanded torque as is.
    products / bias: carry the products of inertia / a constant torque bias.
    """

    def __init__(
        self,
        form: str = "filter",
        filter_rate_1_s: float = 20.0,
        window_s: float = 0.05,
        tau_motor_s: float | None = None,
        products: bool = False,
        bias: bool = False,
    ) -> None:
        if form not in ("filter", "window"):
            raise ValueError(f"regression form must be 'filter' or 'window', not {form!r}")
        if filter_rate_1_s <= 0 or window_s <= 0:
            raise ValueError("filter_rate_1_s and window_s must be positive")
        if tau_motor_s is not None and tau_motor_s <= 0:
            raise ValueError("tau_motor_s must be positive or None")
        self.form = form
        self.filter_rate_1_s = float(filter_rate_1_s)
        self.window_s = float(window_s)
        self.tau_motor_s = tau_motor_s
        self.layout = ParameterLayout(products=products, bias=bias)
        self.reset(1)

    def reset(self, n_flights: int) -> None:
        self._n = n_flights
        self._nu_prev: np.ndarray | None = None
        self._tau_prev: np.ndarray | None = None
        self._tau_lag: np.ndarray | None = None  # the modelled rotor torque at the last sample
        self._acc = np.zeros((n_flights, N_PRIMITIVES))
        self._count = 0
        self.n_points = 0

    def _increment(self, nu: np.ndarray, dt_s: float) -> np.ndarray:
        """Primitive increments over the period that just ended (from the previous sample)."""
        prev = self._nu_prev
        inc = np.empty((nu.shape[0], N_PRIMITIVES))
        inc[:, 0:3] = nu - prev
        # Trapezoid rule for the products: both end samples are measured rates.
        a, b = prev, nu
        half = 0.5 * dt_s
        inc[:, _PP] = half * (a[:, 0] * a[:, 0] + b[:, 0] * b[:, 0])
        inc[:, _QQ] = half * (a[:, 1] * a[:, 1] + b[:, 1] * b[:, 1])
        inc[:, _RR] = half * (a[:, 2] * a[:, 2] + b[:, 2] * b[:, 2])
        inc[:, _QR] = half * (a[:, 1] * a[:, 2] + b[:, 1] * b[:, 2])
        inc[:, _PR] = half * (a[:, 0] * a[:, 2] + b[:, 0] * b[:, 2])
        inc[:, _PQ] = half * (a[:, 0] * a[:, 1] + b[:, 0] * b[:, 1])
        if self.tau_motor_s is None:
            inc[:, 9:12] = self._tau_prev * dt_s
        else:
            tm = self.tau_motor_s
            decay = np.exp(-dt_s / tm)
            gap = self._tau_lag - self._tau_prev
            inc[:, 9:12] = self._tau_prev * dt_s + gap * tm * (1.0 - decay)
            self._tau_lag = self._tau_prev + gap * decay
        inc[:, 12] = dt_s
        return inc

    def update(self, nu_rows: np.ndarray, tau_rows: np.ndarray, dt_s: float) -> RegressionPoint | None:
        """Feed one sample: rates at the start of the coming period (N, 3) and the torque held over
        it (N, 3). Returns a point when one is complete (always None on the first sample)."""
        point = None
        if self._nu_prev is not None:
            inc = self._increment(nu_rows, dt_s)
            if self.form == "filter":
                g = np.exp(-self.filter_rate_1_s * dt_s)
                self._acc = g * self._acc + ((1.0 - g) / dt_s) * inc
                point = self._point(self._acc.copy(), dt_s)
            else:
                head = self._acc
                self._acc = self._acc + inc
                self._count += 1
                if self._count >= max(1, int(round(self.window_s / dt_s))):
                    span = self._acc[0, 12]
                    point = self._point(self._acc / self._acc[:, 12:13], span)
                    if self._count >= 2:
                        point.phi_head = regressor_from_primitives(head / head[:, 12:13], self.layout)[0]
                    self._acc = np.zeros_like(self._acc)
                    self._count = 0
        elif self.tau_motor_s is not None:
            # Assume the rotors start settled on the first command (no better knowledge).
            self._tau_lag = tau_rows.copy()
        self._nu_prev = nu_rows.copy()
        self._tau_prev = tau_rows.copy()
        return point

    def _point(self, prim: np.ndarray, span_s: float) -> RegressionPoint:
        phi, y = regressor_from_primitives(prim, self.layout)
        self.n_points += 1
        return RegressionPoint(phi=phi, y=y, prim=prim, span_s=float(span_s))


class RegressionEstimator(Estimator):
    """Shared bookkeeping of the regression-based estimators (not an estimator by itself).

    Holds the parameter vector θ (N, p) in *scaled* units θ̃ = θ / σ, where σ are the prior
    standard deviations (``prior_rel_std``·I0 per diagonal inertia, ``products_prior_rel_std``·mean(I0)
    per product, ``bias_prior_std_nm`` per bias component). Scaling makes gradient gains and
    covariance bounds dimensionless and comparable across axes; Φ̃ = Φ·diag(σ). ``row_std_nm``
    is the assumed std of one row's equation error; it weights data against the prior in the
    least-squares estimators (intervals use the measured residual variance instead).
    """

    name = "regression"

    def __init__(
        self,
        regression: TorqueRegression,
        prior_rel_std: float = 0.5,
        products_prior_rel_std: float = 0.1,
        bias_prior_std_nm: float = 0.02,
        row_std_nm: float = 1e-3,
    ) -> None:
        if min(prior_rel_std, products_prior_rel_std, bias_prior_std_nm, row_std_nm) <= 0:
            raise ValueError("prior and row standard deviations must be positive")
        self.row_std_nm = float(row_std_nm)
        self.regression = regression
        self.layout = regression.layout
        self.prior_rel_std = float(prior_rel_std)
        self.products_prior_rel_std = float(products_prior_rel_std)
        self.bias_prior_std_nm = float(bias_prior_std_nm)
        self._like: Any = 0.0
        self._theta = np.zeros((1, self.layout.n))
        self._scale = np.ones((1, self.layout.n))

    # -- life cycle ---------------------------------------------------------------------------
    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        self._like = inertia_0_kg_m2[0]
        i0 = as_rows(inertia_0_kg_m2)
        n = i0.shape[0]
        lay = self.layout
        theta = np.zeros((n, lay.n))
        theta[:, :3] = i0
        scale = np.empty((n, lay.n))
        scale[:, :3] = self.prior_rel_std * np.abs(i0)
        if lay.products:
            scale[:, 3:6] = self.products_prior_rel_std * np.abs(i0).mean(axis=1, keepdims=True)
        if lay.bias:
            scale[:, lay.n_inertia:] = self.bias_prior_std_nm
        self._scale = scale
        self._theta0 = theta.copy()
        self._theta = theta
        self.regression.reset(n)
        self._reset_state(n)

    def _reset_state(self, n: int) -> None:
        """Estimator-specific state (called by reset after θ and the scale are set)."""

    def update(self, sig: RateSignals, dt_s: float) -> None:
        # The regression sees every period (it integrates increments); the estimator's own step
        # may or may not use the point.
        nu = as_rows(sig.nu_rad_s)
        point = self.regression.update(nu, as_rows(sig.tau_cmd_nm), dt_s)
        self._step(sig, nu, point, dt_s)

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        raise NotImplementedError

    # -- helpers ------------------------------------------------------------------------------
    def scaled(self, point: RegressionPoint) -> np.ndarray:
        """Φ̃ = Φ·diag(σ) (N, 3, p): the regressor of the scaled parameters."""
        return point.phi * self._scale[:, None, :]

    def whitened(self, point: RegressionPoint) -> tuple[np.ndarray, np.ndarray]:
        """(Φ̃/σ_y, y/σ_y): rows in units of the assumed row error std ``row_std_nm``, so that the
        prior (unit std in θ̃) and the data are weighted as a Bayesian LS would (recursive LS)."""
        return point.phi * (self._scale[:, None, :] / self.row_std_nm), point.y / self.row_std_nm

    @property
    def theta_rows(self) -> np.ndarray:
        """θ in SI units (N, p), order as :attr:`ParameterLayout.names`."""
        return self._theta.copy()

    # -- answers ------------------------------------------------------------------------------
    # Copies: a caller may keep the answers (a log), and the state is updated in place.
    @property
    def inertia_kg_m2(self) -> Vec3:
        return from_rows(self._theta[:, :3].copy(), self._like)

    @property
    def w1(self) -> Vec3:
        return w1_from_inertia(*self.inertia_kg_m2)

    def products_kg_m2(self) -> Vec3 | None:
        if not self.layout.products:
            return None
        return from_rows(self._theta[:, 3:6].copy(), self._like)

    def torque_bias_nm(self) -> Vec3 | None:
        if not self.layout.bias:
            return None
        return from_rows(self._theta[:, self.layout.n_inertia:].copy(), self._like)

    def diagnostics(self) -> dict[str, Any]:
        return {"regression_points": self.regression.n_points}


def make_regression(
    form: str,
    filter_rate_1_s: float,
    window_s: float,
    tau_motor_s: float | None,
    products: bool,
    bias: bool,
) -> TorqueRegression:
    """The one place estimators build their regression from their keyword parameters."""
    return TorqueRegression(
        form=form,
        filter_rate_1_s=filter_rate_1_s,
        window_s=window_s,
        tau_motor_s=tau_motor_s,
        products=products,
        bias=bias,
    )
