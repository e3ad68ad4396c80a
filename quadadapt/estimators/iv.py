"""Recursive instrumental variables: an estimator that stays unbiased when the rates are noisy.

Why plain LS is biased: gyro noise n enters the *regressor* (errors in variables). In the window
form the rate-increment column of window w is (ν(t_w+1) + n_w+1 − ν(t_w) − n_w)/T_w; the regression
residual is −θ·(noise part of φ), correlated with φ itself, so the LS normal equations
E[φ(y − φᵀθ)] = 0 are solved by a θ shrunk toward zero, however long one flies
(Söderström & Stoica 1989, §7.3 and ch. 8).

Instruments: the regressor rows of the window ``instrument_delay_windows`` windows earlier
(default 1) *without its last period* (``RegressionPoint.phi_head``). Window w−1 shares its end
sample with window w; dropping its last period leaves no shared rate sample, so the instrument's
noise is independent of the current residual, while the true regressor stays strongly correlated
with it (the delay is about one window; measured: with 50 ms windows the full window two back,
100 ms, gave 1.5 % after 80 s where the head of the previous one gives about half that). The
instrument is causal: in closed loop the past state does not depend on future gyro noise, so it
remains valid when the torque is computed from noisy rates. The estimate solves
Σ z·(y − φᵀθ) = 0 recursively (Söderström & Stoica 1989, §8.2; Ljung 1999, §7.6):

    K = P·z / (1 + φᵀP·z),   θ̃ ← θ̃ + K·(y − φᵀθ̃),   P ← P − K·φᵀP      (P = (I + Σ z φᵀ)⁻¹)

with the same forgetting/limiting options as RLS. Interval: the IV sandwich
Cov = P·(w_prior·I + Σ_a s²_a Σ z_a z_aᵀ)·Pᵀ (Söderström & Stoica 1989, eq. 8.23) with s²_a the
mean square residual per axis at the current estimate, plus the lag-1 term (Newey & West 1987):
consecutive windows share an end sample, so under gyro noise the residuals are MA(1)-correlated.

Limits: squared-rate columns (p², q², r², only with products) have noise mean σ², a small
remaining bias ∝ σ²/ν²; the instrument needs the flight's regressor to change slowly compared
with the delay (instrument_delay_windows · window_s).
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from .rls import RLSEstimator


class IVEstimator(RLSEstimator):
    """Recursive instrumental-variable estimator on the window-form torque regression.

    Parameters: as :class:`.RLSEstimator` (``form`` must be ``"window"``, ``window_s`` at least two
    control periods), plus
    instrument_delay_windows: how many windows back the instrument rows come from (≥ 1; the
        window's last period is always left out, so no rate sample is shared).
    """

    name = "iv"

    def __init__(self, instrument_delay_windows: int = 1, form: str = "window", **kwargs: Any) -> None:
        if form != "window":
            raise ValueError("the IV estimator needs the window form (disjoint windows make the instrument independent)")
        if int(instrument_delay_windows) < 1:
            raise ValueError("instrument_delay_windows must be ≥ 1")
        super().__init__(form="window", **kwargs)
        self.instrument_delay_windows = int(instrument_delay_windows)

    def _instrument(self, phi_s: np.ndarray) -> Any:
        head = self._point_now.phi_head
        if head is None:
            raise ValueError("the IV estimator needs windows of at least two control periods")
        self._past.append(head * (self._scale[:, None, :] / self.row_std_nm))
        if len(self._past) <= self.instrument_delay_windows:
            return False
        self._z_now = self._past[0]
        return self._z_now

    def _reset_state(self, n: int) -> None:
        super()._reset_state(n)
        self._past: deque[np.ndarray] = deque(maxlen=self.instrument_delay_windows + 1)
        p = self.layout.n
        # Sufficient statistics of the squared residual per axis at the *current* estimate
        # (a running mean of residuals would keep the large early ones and inflate the interval).
        self._syy = np.zeros((n, 3))
        self._sfy = np.zeros((n, 3, p))
        self._sff = np.zeros((n, 3, p, p))
        # Lag-1 statistics: consecutive windows share an end sample, so under gyro noise the
        # residuals are MA(1) (correlation ≈ −½); ignoring it overstates the variance ~2×.
        self._prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (φ, y, z) of the last point
        self._syy1 = np.zeros((n, 3))
        self._sfy1 = np.zeros((n, 3, p))
        self._sff1 = np.zeros((n, 3, p, p))
        self._gram1 = np.zeros((n, 3, p, p))  # Σ z_k z_{k−1}ᵀ per axis
        self._pairs = np.zeros(n)

    def _account(self, theta_s, phi_s, y, eps, den) -> None:
        lam = self._last_lambda
        self._syy = lam * self._syy + y * y
        self._sfy = lam * self._sfy + phi_s * y[:, :, None]
        self._sff = lam * self._sff + phi_s[:, :, :, None] * phi_s[:, :, None, :]
        # Σ(y − φᵀθ)² = Σy² − 2θᵀΣφy + θᵀΣφφᵀθ, clipped at 0 against cancellation.
        cost = (
            self._syy
            - 2.0 * np.einsum("naj,nj->na", self._sfy, theta_s)
            + np.einsum("nj,najk,nk->na", theta_s, self._sff, theta_s)
        )
        self._cost = np.maximum(cost, 0.0)
        z = self._z_now
        self._syy1 *= lam
        self._sfy1 *= lam
        self._sff1 *= lam
        self._gram1 *= lam * lam
        self._pairs *= lam
        if self._prev is not None:
            f0, y0, z0 = self._prev
            self._syy1 += y * y0
            self._sfy1 += phi_s * y0[:, :, None] + f0 * y[:, :, None]
            self._sff1 += phi_s[:, :, :, None] * f0[:, :, None, :]
            self._gram1 += z[:, :, :, None] * z0[:, :, None, :]
            self._pairs += 1.0
        self._prev = (phi_s, y, z)

    def _meat(self) -> np.ndarray:
        """White part plus the lag-1 (Newey–West, weight 1: the residuals are MA(1)) part:
        Σ_a c_a·(H_a + H_aᵀ), c_a the lag-1 residual autocovariance, H_a = Σ z_k z_{k−1}ᵀ."""
        meat = super()._meat()
        th = self._theta / self._scale
        cross = (
            self._syy1
            - np.einsum("naj,nj->na", self._sfy1, th)
            + np.einsum("nj,najk,nk->na", th, self._sff1, th)
        )
        dof = np.maximum(self._pairs - self.layout.n / 3.0, 1.0)
        c = cross / dof[:, None]
        # A valid MA(1) autocovariance has |γ1| ≤ γ0/2; within it the meat is positive
        # semidefinite (an unclipped sample estimate can make a variance negative).
        s2 = self._cost / np.maximum(self._rows - self.layout.n / 3.0, 1.0)
        c = np.clip(c, -0.5 * s2, 0.5 * s2)
        lag = np.einsum("na,naij->nij", c, self._gram1)
        return meat + lag + np.swapaxes(lag, 1, 2)
