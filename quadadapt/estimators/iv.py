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
With ``ci_hac`` a positive lag-1 correlation (smooth model error: unmodelled lag, gusts) is
extrapolated to all lags as an AR(1) (rls.py's module docstring); a negative one is left as is.

The shifted instrument (``instrument_shift_periods`` s ≥ 1): the instrument of window
[t_k, t_k+1] is the *same* window's regressor with its rate increments taken s samples earlier
at both ends, (ν(t_k+1 − s·dt) − ν(t_k − s·dt))/T_w (the gyroscopic and thrust columns as the
window's own). With a white gyro the samples t_k − s·dt and t_k+1 − s·dt carry noise independent
of the residual's (which holds only the noise at t_k and t_k+1), so the instrument is valid; and
being the same window one sample earlier it is correlated with the regressor almost perfectly on
any path slower than the sample rate, where the earlier window's head decorrelates on a fast path
(a real Crazyflie log: the earlier-window IV is −106 % off there, the shifted one within 2.3 %)
and is a weak instrument on a slow one (figure-8 under the realistic IMU: 23 % against 1.9 %).
Its noise shares the residual's axis but not its samples; in closed loop the noise at t_k
reaches the true rate at t_k+1 − s·dt through the rate loop, a bias of order k_rate·dt/2 of the
least-squares one (0.4 % of it at 8 1/s and 1 kHz). A gyro whose output is low-pass filtered
(the Crazyflie firmware's) has noise correlated over a few samples: a shift of one sample then
leaves part of the least-squares attenuation, and a larger s trades it against the model error
that the longer lever brings in (log15: s = 1, 3, 5, 25 give −1.2, −2.2, −3.2, −12 % against the
offline fit). The first window after a reset or a hole has no shifted start and gives no point.

Limits: squared-rate columns (p², q², r², only with products) have noise mean σ², a small
remaining bias ∝ σ²/ν²; the instrument needs the flight's regressor to change slowly compared
with the delay (instrument_delay_windows · window_s).

The stage form: ``iv_reset``, ``iv_update``, ``iv_answer`` are rls.py's kernels with the
instrument (one source for the shared recursion). State: rls.py's RLS_WIDTH columns, then

    I_SYY, I_SFY, I_SFF        Σy², Σφy, Σφφᵀ per axis (3, 3×PMAX, 3×PMAX×PMAX), forgetting-weighted
    I_SYY1, I_SFY1, I_SFF1     their lag-1 counterparts Σy_k y_k−1, Σ(φ_k y_k−1 + φ_k−1 y_k), Σφ_k φ_k−1ᵀ
    I_GRAM1                    Σ z_k z_k−1ᵀ per axis (3×PMAX×PMAX)
    I_PAIRS                    (weighted) number of lag-1 pairs
    I_HAVE_PREV, I_PREV_PHI, I_PREV_Y, I_PREV_Z   the last point's whitened φ, y and instrument
    I_QLEN, I_QHEAD            the instrument queue's fill and its oldest slot
    I_ERR                      1.0 once a window of a single period came (no instrument: the class
                               raises the one-line error; the kernel skips the point)
    I_QUEUE                    (instrument_delay_windows + 1) slots of 3×PMAX whitened head rows;
                               with the shift instead: S_LEN, S_NEXT (the ring's fill and next
                               slot), S_HAVE_START, S_START (3: the window's shifted start rates),
                               S_RING (3·s: the last s samples' rates), offsets from I_QUEUE

(offsets in rls.py; width :func:`quadadapt.estimators.rls.iv_width`). Parameters: rls.py's row,
PR_DELAY = instrument_delay_windows, PR_SHIFT = instrument_shift_periods (0: the earlier window).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadadapt.jit import kernel

from .base import KIND_IV, RateSignals
from .rls import I_ERR, I_HAVE_PREV, I_QUEUE, S_HAVE_START, S_LEN, S_NEXT, RLSEstimator, _answer, _covariance, _reset, _update, iv_width


@kernel
def iv_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """Reset every flight to the initial estimate inertia_0 (N, 3), kg·m² (w1_0 unused)."""
    _reset(state, params, w1_0, inertia_0)


@kernel
def iv_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float, active: np.ndarray) -> None:
    """One control update (sig rows, dt_s s) for every active flight, in place."""
    _update(state, params, sig, dt_s, active, True)


@kernel
def iv_answer(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Every flight's answers into out (N, ANS_WIDTH), as rls_answer with the IV's sandwich."""
    _answer(state, params, out, True)


@kernel
def iv_covariance(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Cov(θ) in SI units (the IV sandwich) into out (N, PMAX, PMAX)."""
    _covariance(state, params, out, True)


class IVEstimator(RLSEstimator):
    """Recursive instrumental-variable estimator on the window-form torque regression.

    Parameters: as :class:`.RLSEstimator` (``form`` must be ``"window"``, ``window_s`` at least two
    control periods), plus
    instrument_delay_windows: how many windows back the instrument rows come from (≥ 1; the
        window's last period is always left out, so no rate sample is shared).
    instrument_shift_periods: s ≥ 1: the shifted instrument instead (module docstring): this
        window's regressor with its rate increments s samples earlier; 0: the earlier window.
    ``com`` (the CoM offset rx, ry) and ``ci_hac`` (the calibrated interval: the lag-1 term plus
    the AR(1) tail for a positive lag-1 correlation, rls.py) as for RLS.
    """

    name = "iv"
    KIND = KIND_IV
    reset_kernel = staticmethod(iv_reset)
    update_kernel = staticmethod(iv_update)
    answer_kernel = staticmethod(iv_answer)
    covariance_kernel = staticmethod(iv_covariance)

    def restart_regression(self) -> None:
        """As :meth:`.RLSEstimator.restart_regression`; the next point pairs with no earlier one."""
        super().restart_regression()
        self.state[:, I_HAVE_PREV] = 0.0
        if self.instrument_shift_periods > 0:  # no shifted sample from before the hole
            for col in (S_LEN, S_NEXT, S_HAVE_START):
                self.state[:, I_QUEUE + col] = 0.0

    def __init__(self, instrument_delay_windows: int = 1, instrument_shift_periods: int = 0, form: str = "window",
                 **kwargs: Any) -> None:
        if form != "window":
            raise ValueError("the IV estimator needs the window form (disjoint windows make the instrument independent)")
        if int(instrument_delay_windows) < 1:
            raise ValueError("instrument_delay_windows must be ≥ 1")
        if int(instrument_shift_periods) < 0:
            raise ValueError("instrument_shift_periods must be ≥ 0 (0: the earlier window's head)")
        self.instrument_delay_windows = int(instrument_delay_windows)
        self.instrument_shift_periods = int(instrument_shift_periods)
        super().__init__(form="window", **kwargs)

    def new_state(self, n: int) -> np.ndarray:
        return np.zeros((n, iv_width(self.instrument_delay_windows, self.instrument_shift_periods) + self._cusum_width()))

    def update(self, sig: RateSignals, dt_s: float) -> None:
        super().update(sig, dt_s)
        if self.state[0, I_ERR] != 0.0:
            raise ValueError("the IV estimator needs windows of at least two control periods")
