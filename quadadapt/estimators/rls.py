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

``ci_hac`` (calibrated intervals, off by default): the points' errors are not independent on a
flight: the motor lag the model leaves out, the quadrature error and a gust are smooth over many
windows, so consecutive residuals are positively correlated, and with a slowly varying regressor
the sandwich above understates the variance by the long-run factor (1 + ρ)/(1 − ρ) of an AR(1)
residual. With ``ci_hac`` the residual books are kept at the current estimate (the IV's
sufficient statistics, below), the middle gains the Newey–West lag-1 term c_a·(H_a + H_aᵀ),
H_a = Σ g_k g_{k−1}ᵀ, c_a the measured lag-1 residual autocovariance (Newey & West 1987), and the
lags beyond 1 are extrapolated geometrically from the measured lag-1 correlation ρ_a = c_a/s²_a
(Andrews & Monahan 1992's AR(1) plug-in): the lag term is divided by (1 − ρ_a) for ρ_a > 0
(documented lag: 1, plus the AR(1) tail; ρ_a clipped to [−½, RHO_MAX]). A negative ρ_a (the MA(1)
of consecutive windows sharing an end sample under gyro noise) has no tail (its lags ≥ 2 are 0).
The same for the IV (whose lag-1 term exists already: ``ci_hac`` adds the tail and the wider
clip). Exact for AR(1) errors on a constant regressor; for a white regressor H_a ≈ 0 and nothing
changes, as it should. RLS's s²_a then comes from the data residual at the current estimate
(the IV's books) instead of the exact cost recursion, whose cost also holds the prior's penalty
|θ̃ − θ̃0|²: on a flight starting 30-40 % off that penalty is of the order of the whole residual
sum of a 10 s flight and widened the old interval by it.
The prior's own term in the middle, w_prior·I, says that the prior's error θ̃0 − θ̃ has the stated
variance 1 on every parameter; with ``ci_hac`` it is w_prior·diag((θ̃ − θ̃0)² + P_jj) instead, the
posterior mean of that squared error (the data's account of how wrong the prior was, falling back
to the stated spread where the data say nothing: P_jj → 1). A prior that is exactly right (the CoM
at 0, the rotors settled at the start) then stops widening every interval it correlates with
(measured on the standard benchmark's flights, the RMS of error/σ over the seeds before and
after: the preset's intervals were 1.1-1.2× wider under the realistic IMU, 1.6× on figure8's Iz
through the lag start's prior, and 2-2.5× on the noise-free flights with the CoM or the lag
modelled).
The lag-1 autocovariance of residuals *fitted* to the same data is biased low by the fit itself
(the hat matrix: E Σ e_k e_{k−1} = −s²·tr(P·H_a) under white errors), so with ``ci_hac`` c_a is
taken as (Σ e_k e_{k−1} + s²_a·tr(P·H_a))/(pairs − p/3). Negligible on a 10 s flight (200
points); on a 0.5 s one (10 windows) it had made the interval 20-30 % too narrow (the inertia
axes of tests/test_com_and_intervals.py's short white-error flights: RLS 0.87 → 0.92, IV
0.90 → 0.94; 1 s: 0.92 → 0.94, 0.92 → 0.95).

CoM (``com``, regression.py): θ gains (rx, ry) (m), prior std ``com_prior_std_m``; the answer
row's ANS_COM (rx, ry, NaN) and ANS_COM_CI95 (the sandwich's intervals of rx, ry).

Change detection (``cusum_threshold`` h, ``cusum_drift`` ν, ``cusum_warmup_points`` W; off by
default): a two-sided CUSUM (Page 1954; Gustafsson 2000, *Adaptive Filtering and Change
Detection*, §3.5) per axis on the a-priori prediction residual of each point, ε_a/√(1 + φ_aᵀP·z_a)
(whitened units; its variance is s²_a, the residual variance, when the model holds), so the test
sees the plant through what the estimate fails to predict:

    x_a = sign(φ_aa)·ε_a/√(1 + φ_aᵀP·z_a)        φ_aa: the axis' own rate-increment column
    u_a = clip(x_a / √(v_a·(1 + ρ_a)/(1 − ρ_a)), ±CUSUM_CLIP)
    g⁺_a ← max(0, g⁺_a + u_a − ν),   g⁻_a ← max(0, g⁻_a − u_a − ν),   alarm when max g > h

Why signed: an inertia step ΔI_a moves the residual by ΔI_a·(angular acceleration), whose sign
alternates on any exciting path, so ε itself keeps a zero mean across the change; x_a has a mean
shift of sign(ΔI_a) (the direction a change of I_a moves the likelihood's score; a GLR in that
direction with the change's size unknown is what the drift ν stands for: ν = δ/2 for the
smallest shift δ, in std, worth detecting fast). v_a and ρ_a are x's own variance and lag-1
correlation, from books that start after the warm-up (W points) and are winsorised at
CUSUM_CLIP std: on a simulated flight with perfect state the residual is the quadrature's and
the rotor model's smooth error, positively correlated over many windows; normalising by the
AR(1) long-run std (ρ clipped to [0, CUSUM_RHO_MAX]) is what keeps its sums from drifting up to h
(measured: without it, false alarms on noise-free data). The test runs from point 2W on (W
points to converge, W to fill the books); after an alarm it pauses W points (the re-convergence)
and x's books carry on (they describe the model's error on the path, not the plant). The clip bounds what
one outlier (a gust, a glitch) adds to CUSUM_CLIP − ν, so an alarm needs ≥ h/(CUSUM_CLIP − ν)
consecutive points (≈ 6.4 windows at the defaults).

On an alarm: P ← P0 (= I, the prior's spread around the current estimate), the residual books
and the gram sums restart (so the interval is that of the data since the alarm: intervals stay
calibrated across a change), θ carries on; the alarm time (s since the estimator's reset) is
recorded, ``diagnostics()['alarms_s']``. Defaults (CUSUM_*, pinned in tests/test_defaults.py):
ν = 0.5, h = 16, W = 10 — chosen on tests/test_change_detection.py's oracles (no alarm on 200
change-free 20 s flights with white torque errors, delay 0.2-0.5 s for a −13 % step) and on the
benchmark's payload drop at 1.5 s, which W = 20 (the test from 2 s on) caught too late.

The :class:`.IVEstimator` reuses the same recursion with instruments in place of φ in the gain.

The stage form (quadadapt/jit.py): the kernels ``rls_reset``, ``rls_update`` and ``rls_answer``
(KernelEstimator's uniform signatures, base.py) do all the arithmetic; ``iv_*`` (iv.py) are the
same kernels with the instrument. PMAX = 9 (regression.py): matrices are stored PMAX×PMAX
row-major whatever p, only the leading p×p block is used.

State, one float64 row per flight (RLS_WIDTH for RLS; the IV appends its block, iv.py):

    R_REG       0:26      the torque regression's state (regression.py, REG_WIDTH)
    R_THETA     26:35     θ in SI units (kg·m², N·m), order of ParameterLayout.names
    R_THETA0    35:44     θ at the reset
    R_SCALE     44:53     σ, the prior std per parameter (θ̃ = θ/σ; 1 beyond p)
    R_P         53:134    P (scaled units), PMAX×PMAX row-major
    R_COST      134:137   minimised cost per axis row (scaled units)
    R_ROWS      137:140   (forgetting-weighted) number of rows per axis
    R_GRAM      140:383   Σ λ^2(k−j) g_a g_aᵀ per axis a, 3 × PMAX×PMAX (g: φ, or the instrument)
    R_PRIOR_W2  383       weight² of the prior pseudo-observation in the sandwich
    R_RESETS    384       covariance resets of this flight so far
    R_LAMBDA    385       λ of the last point used
    R_CI95      386:389   the ci95 half-widths (kg·m²) of the current state, once computed
    R_CI_FRESH  389       1.0 when R_CI95 belongs to the current state (the answer kernel computes
                          the sandwich only after a point changed it: the window form's periods
                          without a point cost no sandwich)
    R_COM_CI95  390:392   the ci95 half-widths (m) of rx, ry (NaN without the CoM), with R_CI95
    (offsets as of REG_WIDTH = 29: the regression block grew by 3 with the thrust primitive; RLS
    with ``ci_hac`` has the IV's books after RLS_WIDTH too, iv_width(0) columns in all)
    the change test's block, C_WIDTH = 36 columns, is the row's *last* columns (after the IV's
    queue) and only there when ``cusum_threshold`` is set (offsets C_* relative to its start):
    C_GPOS 0:3, C_GNEG 3:6 the CUSUM sums; C_NPTS 6 points since the start or the last alarm;
    C_CLOCK 7 s since the reset; C_ALARMS 8; C_LAST_STAT 9 the largest sum after the last point;
    C_XX 10:13, C_XL 13:16, C_XPREV 16:19, C_XN 19 the signed residual's books; C_TIMES 20:36
    the first 16 alarm times, s

Parameters, one float64 row per flight (RLS_P columns):

    PR_REG         0:8    the regression's parameters (regression.py, REG_P)
    PR_FORGET      8      forgetting time constant T, s (NaN: none)
    PR_TRACE_MAX   9      bound on tr P (NaN: none)
    PR_EIG_MAX     10     bound on P's eigenvalues (NaN: none)
    PR_RESET_MIN   11     reset floor of P's smallest eigenvalue (NaN: never)
    PR_PRIOR_REL   12     prior_rel_std
    PR_PROD_PRIOR  13     products_prior_rel_std
    PR_BIAS_PRIOR  14     bias_prior_std_nm, N·m
    PR_ROW_STD     15     row_std_nm, N·m
    PR_DELAY       17     the IV's instrument_delay_windows (0 for RLS)
    PR_COM_PRIOR   18     com_prior_std_m, m
    PR_CI_HAC      19     1.0: the calibrated (HAC, AR(1)-tail) interval; 0.0: as before
    PR_CUSUM_H     20     the change test's threshold h (NaN: no test)
    PR_CUSUM_NU    21     its drift ν (in std of the normalised residual)
    PR_CUSUM_WARMUP 22    its warm-up W, points
    PR_SHIFT       23     the IV's instrument_shift_periods s (0: the earlier window's head; iv.py)
    (offsets as of REG_P = 10)

Kernels (KernelEstimator's uniform signatures; sig rows are base.py's SIG_* layout):

    rls_reset(state (N, W), params (N, RLS_P), w1_0 (N, 3), inertia_0 (N, 3))
    rls_update(state, params, sig (N, SIG_WIDTH), dt_s, active (N,) bool)
    rls_answer(state, params, out (N, ANS_WIDTH))       w1, inertia, ci95, products, bias
        (NaN where not carried), adapting = 1.0
    rls_covariance(state, params, out (N, PMAX, PMAX))  Cov(θ) in SI units (leading p×p)
    grow_covariance(pm (PMAX, PMAX), lam, p)             P ← P/λ with the hard trace cap

One update couples the flights of a batch in one place, as the numpy code did: with cov_eig_max,
when any flight's P has an eigenvalue above the bound, every flight's P is rebuilt from its
clipped eigen-decomposition (for RLS that changes nothing but roundoff; the IV's P is not
symmetric, so it matters). ``rls_update`` is therefore a two-pass loop over the flights.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

from .base import (ANS_BIAS, ANS_ADAPTING, ANS_CI95, ANS_COM, ANS_COM_CI95, ANS_INERTIA, ANS_PRODUCTS, ANS_W1,
                   KIND_RLS, SIG_NU, KernelEstimator, from_rows)
from .regression import (COM_PRIOR_STD_M, LAG_SETTLE_TAUS, RP_LAG0, NO_POINT, N_PRIMITIVES, PMAX, POINT_HEAD, REG_P, REG_WIDTH, RP_BIAS,
                         RP_COM, RP_NPAR, RP_PRODUCTS, RS_POINTS, RS_SPAN, ParameterLayout, check_regression,
                         eigh_rows, prior_scale, prior_scale_com, regression_params, regression_reset,
                         regression_step, regressor_row_full, whiten)

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal

# Hard bound on tr P per parameter (scaled units, P0 = I): the largest trace bound the schema
# allows. Forgetting divides P by λ = exp(−span/T) per point; with T far below the span λ
# underflows to 0 (P/λ = ∞, then NaN, then LinAlgError in eigh), and over a long unexcited flight
# P/λ^k overflows. Capping the growth keeps P finite whatever T; a well-posed flight never gets
# near it (bit-identical numbers below it).
P_TRACE_HARD_PER_PARAMETER = 1e12

# ci_hac: the largest lag-1 residual correlation the AR(1) tail extrapolates (1/(1 − ρ) ≤ 20): a
# residual that is nearly a constant is a model error no interval of this kind can cover.
RHO_MAX = 0.95

PP = PMAX * PMAX
# State row (see the module docstring).
R_REG = 0
R_THETA = R_REG + REG_WIDTH
R_THETA0 = R_THETA + PMAX
R_SCALE = R_THETA0 + PMAX
R_P = R_SCALE + PMAX
R_COST = R_P + PP
R_ROWS = R_COST + 3
R_GRAM = R_ROWS + 3
R_PRIOR_W2 = R_GRAM + 3 * PP
R_RESETS = R_PRIOR_W2 + 1
R_LAMBDA = R_RESETS + 1
R_CI95 = R_LAMBDA + 1
R_CI_FRESH = R_CI95 + 3
R_COM_CI95 = R_CI_FRESH + 1
RLS_WIDTH = R_COM_CI95 + 2

# Parameter row.
PR_REG = 0
PR_FORGET, PR_TRACE_MAX, PR_EIG_MAX, PR_RESET_MIN = REG_P, REG_P + 1, REG_P + 2, REG_P + 3
PR_PRIOR_REL, PR_PROD_PRIOR, PR_BIAS_PRIOR, PR_ROW_STD, PR_DELAY = REG_P + 4, REG_P + 5, REG_P + 6, REG_P + 7, REG_P + 8
PR_COM_PRIOR, PR_CI_HAC = REG_P + 9, REG_P + 10
PR_CUSUM_H, PR_CUSUM_NU, PR_CUSUM_WARMUP = REG_P + 11, REG_P + 12, REG_P + 13
PR_SHIFT = REG_P + 14  # the IV's instrument_shift_periods s (0: the earlier window's head instead)
RLS_P = REG_P + 15

# Change detection (module docstring, "Change detection"): the block is the state row's last
# C_WIDTH columns (after the IV's queue), present only when the test is on.
C_GPOS = 0          # 0:3  the upper CUSUM sums g+ per axis
C_GNEG = 3          # 3:6  the lower sums g−
C_NPTS = 6          # points since the start or the last alarm (warm-up and books count them)
C_CLOCK = 7         # s since the estimator's reset (dt_s summed over the active updates)
C_ALARMS = 8        # alarms so far
C_LAST_STAT = 9     # the largest of the six sums after the last point
C_XX = 10           # 10:13 Σx² of the signed residual x = ±ε/√(1 + φᵀP·z) (winsorised), per axis
C_XL = 13           # 13:16 Σ x_k·x_k−1
C_XPREV = 16        # 16:19 the last x
C_XN = 19           # points in those books
C_TIMES = 20        # C_TIMES_SLOTS alarm times, s since the reset (0 beyond C_ALARMS)
C_TIMES_SLOTS = 16
C_WIDTH = C_TIMES + C_TIMES_SLOTS

# Defaults (the schema's; tests/test_defaults.py pins them): drift ν in units of the normalised
# residual's std, threshold h, warm-up points, and the clip of one point's contribution.
CUSUM_DRIFT = 0.5
CUSUM_THRESHOLD = 16.0
CUSUM_WARMUP_POINTS = 10
CUSUM_CLIP = 3.0
CUSUM_RHO_MAX = 0.9  # the largest lag-1 correlation the long-run factor (1 + ρ)/(1 − ρ) uses

# The IV's block after the RLS state (iv.py documents it; defined here because the shared update
# kernel keeps its books).
I_SYY = RLS_WIDTH
I_SFY = I_SYY + 3
I_SFF = I_SFY + 3 * PMAX
I_SYY1 = I_SFF + 3 * PP
I_SFY1 = I_SYY1 + 3
I_SFF1 = I_SFY1 + 3 * PMAX
I_GRAM1 = I_SFF1 + 3 * PP
I_PAIRS = I_GRAM1 + 3 * PP
I_HAVE_PREV = I_PAIRS + 1
I_PREV_PHI = I_HAVE_PREV + 1
I_PREV_Y = I_PREV_PHI + 3 * PMAX
I_PREV_Z = I_PREV_Y + 3
I_QLEN = I_PREV_Z + 3 * PMAX
I_QHEAD = I_QLEN + 1
I_ERR = I_QHEAD + 1
I_QUEUE = I_ERR + 1  # (delay + 1) slots of 3 × PMAX instrument rows, a ring (I_QHEAD: the oldest)
# The shifted instrument's block (instrument_shift_periods s > 0), after the queue (offsets
# relative to its start): the rates of the last s samples (a ring), how many are in, the ring's
# next slot, 1.0 once the shifted start of the current window is known, and that start's rates.
S_LEN, S_NEXT, S_HAVE_START, S_START, S_RING = 0, 1, 2, 3, 6


def iv_width(delay_windows: int, shift_periods: int = 0) -> int:
    """The IV's state width for ``delay_windows`` windows of instrument delay (the earlier
    window's head) or, with ``shift_periods`` s > 0, the shifted instrument's ring of s samples."""
    if shift_periods > 0:
        return I_QUEUE + S_RING + 3 * int(shift_periods)
    return I_QUEUE + (int(delay_windows) + 1) * 3 * PMAX


@kernel
def _shift_push(st: np.ndarray, s0: int, s: int, nu: np.ndarray, back: np.ndarray) -> bool:
    """The shifted instrument's ring (at st[s0:]): ``back`` ← the rates of s samples ago (True
    when the ring holds s samples), then this sample's rates ``nu`` go in."""
    full = st[s0 + S_LEN] >= s
    nxt = int(st[s0 + S_NEXT])
    for a in range(3):
        back[a] = st[s0 + S_RING + 3 * nxt + a]  # the oldest slot is the next to write
        st[s0 + S_RING + 3 * nxt + a] = nu[a]
    st[s0 + S_NEXT] = (nxt + 1) % s
    if not full:
        st[s0 + S_LEN] += 1.0
    return full


@kernel
def _trace(pm: np.ndarray, p: int) -> float:
    """tr P summed in numpy's order (pairwise: 8 partial sums from 8 terms on), so the numbers
    are those of np.trace."""
    if p < 8:
        s = 0.0
        for j in range(p):
            s += pm[j, j]
        return s
    r0, r1, r2, r3 = pm[0, 0], pm[1, 1], pm[2, 2], pm[3, 3]
    r4, r5, r6, r7 = pm[4, 4], pm[5, 5], pm[6, 6], pm[7, 7]
    s = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for j in range(8, p):
        s += pm[j, j]
    return s


@kernel
def _edot(u: np.ndarray, v: np.ndarray, n: int) -> float:
    """Σ u_j·v_j over j < n in the order of numpy's einsum contraction of two contiguous rows
    (two lanes, blocks of 8 from the back, zero-filled tail), so the numbers are the numpy
    code's: the recursion amplifies a reordered sum's roundoff early in a flight."""
    l0, l1 = 0.0, 0.0
    j = 0
    while n - j >= 8:
        a0 = u[j + 6] * v[j + 6] + l0
        a1 = u[j + 7] * v[j + 7] + l1
        a0 = u[j + 4] * v[j + 4] + a0
        a1 = u[j + 5] * v[j + 5] + a1
        a0 = u[j + 2] * v[j + 2] + a0
        a1 = u[j + 3] * v[j + 3] + a1
        l0 = u[j] * v[j] + a0
        l1 = u[j + 1] * v[j + 1] + a1
        j += 8
    while j < n:
        l0 = u[j] * v[j] + l0
        if j + 1 < n:
            l1 = u[j + 1] * v[j + 1] + l1
        j += 2
    return l0 + l1


@kernel
def grow_covariance(pm: np.ndarray, lam: float, p: int) -> None:
    """P ← P/λ in place (p×p block of ``pm``), with tr P capped at P_TRACE_HARD_PER_PARAMETER·p
    (the cap scales P to that trace instead; λ may have underflowed to 0)."""
    if lam == 1.0:
        return
    cap = P_TRACE_HARD_PER_PARAMETER * p
    tr = _trace(pm, p)
    if tr <= lam * cap:  # tr P/λ ≤ cap, without dividing (λ may be 0)
        for j in range(p):
            for k in range(p):
                pm[j, k] = pm[j, k] / lam
    else:
        f = cap / (tr if not (tr < 1e-300) else 1e-300)  # NaN stays NaN (np.maximum)
        for j in range(p):
            for k in range(p):
                pm[j, k] = pm[j, k] * f


@kernel
def _reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """θ = (I0, 0, ...), P = I, empty books, a fresh regression (RLS and IV)."""
    regression_reset(state[:, R_REG:R_REG + REG_WIDTH])
    for i in range(state.shape[0]):
        for j in range(REG_WIDTH, state.shape[1]):
            state[i, j] = 0.0
        rp = params[i, PR_REG:PR_REG + REG_P]
        p = int(rp[RP_NPAR])
        for j in range(3):
            state[i, R_THETA + j] = inertia_0[i, j]
            state[i, R_THETA0 + j] = inertia_0[i, j]
        prior_scale(inertia_0[i], params[i, PR_PRIOR_REL], params[i, PR_PROD_PRIOR], params[i, PR_BIAS_PRIOR],
                    rp[RP_PRODUCTS] != 0.0, rp[RP_BIAS] != 0.0, state[i, R_SCALE:R_SCALE + PMAX])
        if rp[RP_COM] != 0.0:
            prior_scale_com(state[i, R_SCALE:R_SCALE + PMAX], rp[RP_PRODUCTS] != 0.0, rp[RP_BIAS] != 0.0,
                            params[i, PR_COM_PRIOR])
        if rp[RP_LAG0] != 0.0:  # the lag start error δ: a torque, the bias's prior std (regression.py)
            for j in range(p - 3, p):
                state[i, R_SCALE + j] = params[i, PR_BIAS_PRIOR]
        for j in range(p):
            state[i, R_P + j * PMAX + j] = 1.0
        state[i, R_PRIOR_W2] = 1.0


@kernel
def rls_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """Reset every flight to the initial estimate inertia_0 (N, 3), kg·m² (w1_0 unused)."""
    _reset(state, params, w1_0, inertia_0)


@kernel
def _iv_account(st: np.ndarray, p: int, lam: float, theta_s: np.ndarray, phi_s: np.ndarray, y_s: np.ndarray,
                z: np.ndarray) -> None:
    """The IV's residual books: sufficient statistics of the squared residual at the current
    estimate, and their lag-1 counterparts (consecutive windows share an end sample, so under gyro
    noise the residuals are MA(1), correlation ≈ −½; ignoring it overstates the variance ~2×)."""
    for a in range(3):
        ya = y_s[a]
        st[I_SYY + a] = lam * st[I_SYY + a] + ya * ya
        for j in range(p):
            st[I_SFY + a * PMAX + j] = lam * st[I_SFY + a * PMAX + j] + phi_s[a, j] * ya
            for k in range(p):
                o = I_SFF + a * PP + j * PMAX + k
                st[o] = lam * st[o] + phi_s[a, j] * phi_s[a, k]
        # Σ(y − φᵀθ)² = Σy² − 2θᵀΣφy + θᵀΣφφᵀθ, clipped at 0 against cancellation.
        lin = _edot(st[I_SFY + a * PMAX:I_SFY + (a + 1) * PMAX], theta_s, p)
        quad = 0.0
        for j in range(p):
            for k in range(p):
                quad += theta_s[j] * st[I_SFF + a * PP + j * PMAX + k] * theta_s[k]
        cost = st[I_SYY + a] - 2.0 * lin + quad
        st[R_COST + a] = cost if not (cost < 0.0) else 0.0
    lam2 = lam * lam
    for a in range(3):
        st[I_SYY1 + a] *= lam
        for j in range(p):
            st[I_SFY1 + a * PMAX + j] *= lam
            for k in range(p):
                st[I_SFF1 + a * PP + j * PMAX + k] *= lam
                st[I_GRAM1 + a * PP + j * PMAX + k] *= lam2
    st[I_PAIRS] *= lam
    if st[I_HAVE_PREV] != 0.0:
        for a in range(3):
            y0 = st[I_PREV_Y + a]
            st[I_SYY1 + a] += y_s[a] * y0
            for j in range(p):
                f0j = st[I_PREV_PHI + a * PMAX + j]
                st[I_SFY1 + a * PMAX + j] += phi_s[a, j] * y0 + f0j * y_s[a]
                for k in range(p):
                    st[I_SFF1 + a * PP + j * PMAX + k] += phi_s[a, j] * st[I_PREV_PHI + a * PMAX + k]
                    st[I_GRAM1 + a * PP + j * PMAX + k] += z[a, j] * st[I_PREV_Z + a * PMAX + k]
        st[I_PAIRS] += 1.0
    st[I_HAVE_PREV] = 1.0
    for a in range(3):
        st[I_PREV_Y + a] = y_s[a]
        for j in range(PMAX):
            st[I_PREV_PHI + a * PMAX + j] = phi_s[a, j]
            st[I_PREV_Z + a * PMAX + j] = z[a, j]


@kernel
def _update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float, active: np.ndarray,
            iv: bool) -> None:
    """One control update of RLS (iv False) or the IV (iv True) for every active flight."""
    n = state.shape[0]
    phi = stack_zeros((3, PMAX))
    y = stack_zeros(3)
    prim = stack_zeros(N_PRIMITIVES)
    inc = stack_zeros(N_PRIMITIVES)
    head = stack_zeros((3, PMAX))
    phi_s = stack_zeros((3, PMAX))
    y_s = stack_zeros(3)
    z = stack_zeros((3, PMAX))
    y_z = stack_zeros(3)
    pm = stack_zeros((PMAX, PMAX))
    theta_s = stack_zeros(PMAX)
    pz = stack_zeros(PMAX)
    kg = stack_zeros(PMAX)
    ftp = stack_zeros(PMAX)
    eps = stack_zeros(3)
    den = stack_zeros(3)
    nu3 = stack_zeros(3)
    back = stack_zeros(3)
    shifted_inc = stack_zeros(3)
    # Second pass (eigenvalue bound, resetting): which flights, their decompositions.
    # The second pass's arrays exist only when a flight bounds or resets P by its eigenvalues;
    # otherwise a change test's reset runs at the end of its flight's own update (the order is
    # the same: nothing else touches that flight after it), and the update allocates nothing
    # (four heap arrays a call were a third of a window-form update's cost).
    need_eig = False
    for i in range(n):
        if active[i] and not (math.isnan(params[i, PR_EIG_MAX]) and math.isnan(params[i, PR_RESET_MIN])):
            need_eig = True
            break
    if need_eig:
        decomposed = np.zeros(n)  # 1.0: flight i was decomposed
        eig_lam = np.empty((n, PMAX))  # read only where decomposed
        eig_q = np.empty((n, PMAX, PMAX))
        alarm = np.zeros(n)
    else:
        decomposed = stack_zeros(1)  # never indexed
        eig_lam = stack_zeros((1, PMAX))
        eig_q = stack_zeros((1, PMAX, PMAX))
        alarm = stack_zeros(1)
    any_above = False
    for i in range(n):
        if not active[i]:
            continue
        cusum = not math.isnan(params[i, PR_CUSUM_H])
        if cusum:
            state[i, state.shape[1] - C_WIDTH + C_CLOCK] += dt_s
        ready = regression_step(state, i, R_REG, params, PR_REG, sig, dt_s, phi, y, prim, head, inc)
        shift = int(params[i, PR_SHIFT]) if iv else 0
        if shift > 0:
            # The rates s samples before this one: the shifted window's end (and, at a point, the
            # next window's shifted start).
            s0 = I_QUEUE
            for a in range(3):
                nu3[a] = sig[i, SIG_NU + a]
            full = _shift_push(state[i], s0, shift, nu3, back)
            if ready == NO_POINT:
                continue
            have_start = state[i, s0 + S_HAVE_START] != 0.0
            for a in range(3):
                start_a = state[i, s0 + S_START + a]
                shifted_inc[a] = back[a] - start_a
                state[i, s0 + S_START + a] = back[a]
            state[i, s0 + S_HAVE_START] = 1.0 if full else 0.0
            if not (have_start and full):
                continue  # the first window (no shifted start yet): the regression goes on, no point is used
        elif ready == NO_POINT:
            continue
        st = state[i]
        p = int(params[i, PR_REG + RP_NPAR])
        scale = st[R_SCALE:R_SCALE + PMAX]
        row_std = params[i, PR_ROW_STD]
        st[R_CI_FRESH] = 0.0
        whiten(phi, y, scale, row_std, p, phi_s, y_s)
        if iv and shift > 0:
            # The instrument: this window's regressor with its rate increments taken s samples
            # earlier at both ends (iv.py, "The shifted instrument").
            span = st[R_REG + RS_SPAN]
            for a in range(3):
                prim[a] = shifted_inc[a] / span
            regressor_row_full(prim, params[i, PR_REG + RP_PRODUCTS] != 0.0, params[i, PR_REG + RP_BIAS] != 0.0,
                               params[i, PR_REG + RP_COM] != 0.0, params[i, PR_REG + RP_LAG0] != 0.0, head, y_z)
            whiten(head, y_z, scale, row_std, p, z, y_z)
        elif iv:
            if ready != POINT_HEAD:
                st[I_ERR] = 1.0  # windows of one period: no instrument (the class raises)
                continue
            # Queue the head's rows; the instrument is the one instrument_delay_windows back.
            whiten(head, y, scale, row_std, p, z, y_z)
            slots = int(params[i, PR_DELAY]) + 1
            qlen, qhead = int(st[I_QLEN]), int(st[I_QHEAD])
            if qlen < slots:
                slot = (qhead + qlen) % slots
                qlen += 1
            else:
                slot = qhead
                qhead = (qhead + 1) % slots
            st[I_QLEN], st[I_QHEAD] = qlen, qhead
            for a in range(3):
                for j in range(PMAX):
                    st[I_QUEUE + slot * 3 * PMAX + a * PMAX + j] = z[a, j]
            if qlen < slots:
                continue  # not delay windows back yet
            for a in range(3):
                for j in range(PMAX):
                    z[a, j] = st[I_QUEUE + qhead * 3 * PMAX + a * PMAX + j]
        else:
            for a in range(3):
                for j in range(PMAX):
                    z[a, j] = phi_s[a, j]
        t_forget = params[i, PR_FORGET]
        # exp(−span/T) → 0 for T ≪ span is meant: forget everything.
        lam = 1.0 if math.isnan(t_forget) else math.exp(-st[R_REG + RS_SPAN] / t_forget)
        st[R_LAMBDA] = lam
        for j in range(PMAX):
            for k in range(PMAX):
                pm[j, k] = st[R_P + j * PMAX + k]
        grow_covariance(pm, lam, p)
        lam2 = lam * lam
        for a in range(3):
            st[R_COST + a] *= lam
            st[R_ROWS + a] *= lam
            for j in range(p):
                for k in range(p):
                    st[R_GRAM + a * PP + j * PMAX + k] *= lam2
        st[R_PRIOR_W2] *= lam2
        for j in range(p):
            theta_s[j] = st[R_THETA + j] / scale[j]
        # The point's three rows, one at a time: K = P·z/(1 + φᵀP·z), θ̃ += K·ε, P −= K·φᵀP.
        for a in range(3):
            for j in range(p):
                pz[j] = _edot(pm[j], z[a], p)
            d = 1.0 + _edot(phi_s[a], pz, p)
            e = y_s[a] - _edot(phi_s[a], theta_s, p)
            for j in range(p):
                kg[j] = pz[j] / d
                theta_s[j] += kg[j] * e
            if iv:
                for k in range(p):
                    acc = 0.0
                    for j in range(p):
                        acc += phi_s[a, j] * pm[j, k]
                    ftp[k] = acc
            else:
                # For RLS P is symmetric, so φᵀP = (Pφ)ᵀ.
                for k in range(p):
                    ftp[k] = pz[k]
            for j in range(p):
                for k in range(p):
                    pm[j, k] -= kg[j] * ftp[k]
            eps[a] = e
            den[a] = d
        for j in range(p):
            st[R_THETA + j] = theta_s[j] * scale[j]
        for a in range(3):
            for j in range(p):
                for k in range(p):
                    st[R_GRAM + a * PP + j * PMAX + k] += z[a, j] * z[a, k]
        if iv or params[i, PR_CI_HAC] != 0.0:
            _iv_account(st, p, lam, theta_s, phi_s, y_s, z)
        else:
            for a in range(3):
                st[R_COST + a] += eps[a] * eps[a] / den[a]  # RLS's exact cost recursion
        for a in range(3):
            st[R_ROWS + a] += 1.0
        alarm_now = cusum and _cusum_step(st, params[i], phi_s, eps, den)
        if not iv:
            for j in range(p):  # keep P symmetric against roundoff
                for k in range(j + 1, p):
                    m = 0.5 * (pm[j, k] + pm[k, j])
                    pm[j, k] = m
                    pm[k, j] = m
                pm[j, j] = 0.5 * (pm[j, j] + pm[j, j])
        c = params[i, PR_TRACE_MAX]
        if not math.isnan(c):
            tr = _trace(pm, p)
            if tr > c:
                f = c / (tr if not (tr < 1e-300) else 1e-300)
                for j in range(p):
                    for k in range(p):
                        pm[j, k] = pm[j, k] * f
        for j in range(PMAX):
            for k in range(PMAX):
                st[R_P + j * PMAX + k] = pm[j, k]
        emax, floor = params[i, PR_EIG_MAX], params[i, PR_RESET_MIN]
        if not (math.isnan(emax) and math.isnan(floor)):
            sym = np.empty((1, p, p))
            for j in range(p):
                for k in range(p):
                    sym[0, j, k] = 0.5 * (pm[j, k] + pm[k, j])
            # A non-finite P (a flight whose estimate is lost, reported by its guard) gives NaN,
            # not LinAlgError: the other flights of a batch go on.
            w, q = eigh_rows(sym)
            decomposed[i] = 1.0
            for j in range(p):
                eig_lam[i, j] = w[0, j]
                if w[0, j] > emax:
                    any_above = True
                for k in range(p):
                    eig_q[i, j, k] = q[0, j, k]
        if alarm_now:
            if need_eig:
                alarm[i] = 1.0
            else:
                _change_reset(st, params[i], iv)
    if not need_eig:
        return
    for i in range(n):
        if decomposed[i] == 0.0:
            continue
        st = state[i]
        p = int(params[i, PR_REG + RP_NPAR])
        emax, floor = params[i, PR_EIG_MAX], params[i, PR_RESET_MIN]
        lam_c = eig_lam[i]
        if not math.isnan(emax) and any_above:
            for j in range(p):
                if lam_c[j] > emax:
                    lam_c[j] = emax
            for j in range(p):
                for k in range(p):
                    acc = 0.0
                    for m in range(p):
                        acc += eig_q[i, j, m] * lam_c[m] * eig_q[i, k, m]
                    st[R_P + j * PMAX + k] = acc
        if not math.isnan(floor) and lam_c[0] < floor:
            for j in range(p):
                for k in range(p):
                    st[R_P + j * PMAX + k] = 1.0 if j == k else 0.0
            st[R_RESETS] += 1.0
    for i in range(n):
        if alarm[i] != 0.0:
            _change_reset(state[i], params[i], iv)


@kernel
def _cusum_step(st: np.ndarray, prm: np.ndarray, phi_s: np.ndarray, eps: np.ndarray, den: np.ndarray) -> bool:
    """One point of the change test (module docstring, "Change detection"); True on an alarm.
    eps, den: the point's a-priori residuals and 1 + φᵀP·z per row (whitened units)."""
    cb = st.shape[0] - C_WIDTH
    st[cb + C_NPTS] += 1.0
    npts = st[cb + C_NPTS]
    warm = prm[PR_CUSUM_WARMUP]
    if npts <= warm:
        return False  # the estimate is still converging (from the start, or after an alarm)
    h, nu = prm[PR_CUSUM_H], prm[PR_CUSUM_NU]
    testing = st[cb + C_XN] >= warm  # the books hold W points
    top = 0.0
    for a in range(3):
        d = abs(den[a])
        x = eps[a] / math.sqrt(d if d > 0.0 else 1.0)
        # Signed by the axis' own rate increment: an inertia change of that axis moves the
        # residual with the angular acceleration's sign, so the product's mean shifts with it.
        if phi_s[a, a] < 0.0:
            x = -x
        n_b = st[cb + C_XN]
        v = st[cb + C_XX + a] / n_b if n_b > 0.0 else 0.0
        if testing and v > 0.0:
            rho = st[cb + C_XL + a] / st[cb + C_XX + a]
            rho = rho if rho > 0.0 else 0.0
            rho = rho if rho < CUSUM_RHO_MAX else CUSUM_RHO_MAX
            # Normalised by the long-run std of an AR(1) with the measured lag-1 correlation: the
            # sums of positively correlated residuals (smooth model error) grow faster than √n.
            u = x / math.sqrt(v * (1.0 + rho) / (1.0 - rho))
            # Clipped: one outlier (a gust, a glitch) adds at most CUSUM_CLIP − ν.
            u = u if u < CUSUM_CLIP else CUSUM_CLIP
            u = u if u > -CUSUM_CLIP else -CUSUM_CLIP
            gp = st[cb + C_GPOS + a] + u - nu
            gn = st[cb + C_GNEG + a] - u - nu
            gp = gp if gp > 0.0 else 0.0
            gn = gn if gn > 0.0 else 0.0
            st[cb + C_GPOS + a] = gp
            st[cb + C_GNEG + a] = gn
            if gp > top:
                top = gp
            if gn > top:
                top = gn
        if v > 0.0:  # the books winsorised at CUSUM_CLIP std: a change does not inflate them much
            sd = CUSUM_CLIP * math.sqrt(v)
            x = x if x < sd else sd
            x = x if x > -sd else -sd
        st[cb + C_XX + a] += x * x
        if n_b > 0.0:
            st[cb + C_XL + a] += x * st[cb + C_XPREV + a]
        st[cb + C_XPREV + a] = x
    st[cb + C_XN] += 1.0
    st[cb + C_LAST_STAT] = top
    return top > h


@kernel
def _change_reset(st: np.ndarray, prm: np.ndarray, iv: bool) -> None:
    """On an alarm: P ← P0 (= I, scaled units), the residual books and the sums emptied, the
    alarm time recorded; θ carries on (it is the start of the re-convergence)."""
    p = int(prm[PR_REG + RP_NPAR])
    for j in range(PMAX):
        for k in range(PMAX):
            st[R_P + j * PMAX + k] = 1.0 if (j == k and j < p) else 0.0
    for j in range(PMAX):
        st[R_THETA0 + j] = st[R_THETA + j]
    for a in range(3):
        st[R_COST + a] = 0.0
        st[R_ROWS + a] = 0.0
    for j in range(3 * PP):
        st[R_GRAM + j] = 0.0
    st[R_PRIOR_W2] = 1.0
    st[R_CI_FRESH] = 0.0
    if iv or prm[PR_CI_HAC] != 0.0:
        for j in range(I_SYY, I_HAVE_PREV + 1):  # the books at the estimate and their lag-1 part
            st[j] = 0.0
    cb = st.shape[0] - C_WIDTH
    for j in range(C_GPOS, C_NPTS + 1):
        st[cb + j] = 0.0
    # x's books (variance, lag-1 correlation) carry on: they describe the model's error on this
    # path, not the plant's parameters, and are winsorised against the change's own residuals.
    k = int(st[cb + C_ALARMS])
    if k < C_TIMES_SLOTS:
        st[cb + C_TIMES + k] = st[cb + C_CLOCK]
    st[cb + C_ALARMS] = k + 1.0


@kernel
def rls_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float, active: np.ndarray) -> None:
    """One control update (sig rows, dt_s s) for every active flight, in place."""
    _update(state, params, sig, dt_s, active, False)


@kernel
def _sandwich(state: np.ndarray, params: np.ndarray, i: int, iv: bool, meat: np.ndarray, lag: np.ndarray,
              vec: np.ndarray) -> int:
    """The sandwich's middle for flight i into meat (PMAX, PMAX), scaled units; returns p.
    RLS: w_prior·I + Σ_a s²_a·G_a. IV: plus the lag-1 part (Newey–West, weight 1: the residuals
    are MA(1)) Σ_a c_a·(H_a + H_aᵀ), c_a the lag-1 residual autocovariance, H_a = Σ z_k z_{k−1}ᵀ.
    Scratch: lag (PMAX, PMAX), vec (3, PMAX)."""
    st = state[i]
    p = int(params[i, PR_REG + RP_NPAR])
    third = p / 3.0
    s2, c, th = vec[0], vec[1], vec[2]
    for a in range(3):
        dof = st[R_ROWS + a] - third
        s2[a] = st[R_COST + a] / (dof if not (dof < 1.0) else 1.0)
    w2 = st[R_PRIOR_W2]
    hac = params[i, PR_CI_HAC] != 0.0
    for j in range(p):
        for k in range(p):
            acc = 0.0
            for a in range(3):
                acc += s2[a] * st[R_GRAM + a * PP + j * PMAX + k]
            meat[j, k] = acc
        # The prior's pseudo-observation: its error θ̃0 − θ̃ has variance 1 as the prior states it;
        # with ci_hac, its posterior mean square (θ̃ − θ̃0)² + P_jj instead (module docstring).
        prior_var = 1.0
        if hac:
            d = (st[R_THETA + j] - st[R_THETA0 + j]) / st[R_SCALE + j]
            pjj = st[R_P + j * PMAX + j]
            prior_var = d * d + (pjj if pjj > 0.0 else 0.0)
        meat[j, j] = meat[j, j] + w2 * prior_var
    if iv or hac:
        for j in range(p):
            th[j] = st[R_THETA + j] / st[R_SCALE + j]
        dof = st[I_PAIRS] - third
        dof = dof if not (dof < 1.0) else 1.0
        for a in range(3):
            lin = _edot(st[I_SFY1 + a * PMAX:I_SFY1 + (a + 1) * PMAX], th, p)
            quad = 0.0
            for j in range(p):
                for k in range(p):
                    quad += th[j] * st[I_SFF1 + a * PP + j * PMAX + k] * th[k]
            s1 = st[I_SYY1 + a] - lin + quad
            if hac:
                # Fitted residuals are correlated by the fit itself: E Σ e_k e_{k−1} = −s²·tr(P·H_a)
                # for white errors (the hat matrix's lag-1 part), −0.1 to −0.2 of s² per pair on
                # a 0.5 s flight; adding it back keeps short flights' intervals from shrinking
                # (the IV: its own P and the instruments' lag-1 gram, the same to first order).
                lev = 0.0
                for j in range(p):
                    for k in range(p):
                        lev += st[R_P + j * PMAX + k] * st[I_GRAM1 + a * PP + k * PMAX + j]
                s1 += s2[a] * lev
            ca = s1 / dof
            # A valid MA(1) autocovariance has |γ1| ≤ γ0/2; within it the meat is positive
            # semidefinite (an unclipped sample estimate can make a variance negative).
            lo, hi = -0.5 * s2[a], (RHO_MAX if hac else 0.5) * s2[a]
            if ca < lo:
                ca = lo
            if ca > hi:
                ca = hi
            if hac and ca > 0.0:
                # AR(1) tail: lags ≥ 2 as ρ^(l−1) times lag 1 (slowly varying regressor).
                ca = ca / (1.0 - ca / s2[a])
            c[a] = ca
        for j in range(p):
            for k in range(p):
                acc = 0.0
                for a in range(3):
                    acc += c[a] * st[I_GRAM1 + a * PP + j * PMAX + k]
                lag[j, k] = acc
        for j in range(p):
            for k in range(p):
                meat[j, k] = meat[j, k] + lag[j, k] + lag[k, j]
    return p


@kernel
def _covariance_entry(state: np.ndarray, i: int, meat: np.ndarray, p: int, r: int, c: int) -> float:
    """Cov(θ)[r, c] of flight i in SI units: (P·meat·Pᵀ)[r, c]·σ_r·σ_c."""
    acc = 0.0
    for j in range(p):
        prj = state[i, R_P + r * PMAX + j]
        for k in range(p):
            acc += prj * meat[j, k] * state[i, R_P + c * PMAX + k]
    return acc * state[i, R_SCALE + r] * state[i, R_SCALE + c]


@kernel
def _covariance(state: np.ndarray, params: np.ndarray, out: np.ndarray, iv: bool) -> None:
    meat, lag, vec = stack_zeros((PMAX, PMAX)), stack_zeros((PMAX, PMAX)), stack_zeros((3, PMAX))
    for i in range(state.shape[0]):
        p = _sandwich(state, params, i, iv, meat, lag, vec)
        for r in range(PMAX):
            for c in range(PMAX):
                out[i, r, c] = _covariance_entry(state, i, meat, p, r, c) if r < p and c < p else 0.0


@kernel
def rls_covariance(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Cov(θ) in SI units into out (N, PMAX, PMAX) (leading p×p block; the rest 0)."""
    _covariance(state, params, out, False)


@kernel
def _com_column(params: np.ndarray, i: int) -> int:
    """θ's index of rx (ry follows): the CoM's two columns come last, before the lag start's three."""
    return int(params[i, PR_REG + RP_NPAR]) - 2 - (3 if params[i, PR_REG + RP_LAG0] != 0.0 else 0)


@kernel
def _answer(state: np.ndarray, params: np.ndarray, out: np.ndarray, iv: bool) -> None:
    meat, lag, vec = stack_zeros((PMAX, PMAX)), stack_zeros((PMAX, PMAX)), stack_zeros((3, PMAX))
    for i in range(state.shape[0]):
        ix, iy, iz = state[i, R_THETA], state[i, R_THETA + 1], state[i, R_THETA + 2]
        out[i, ANS_W1], out[i, ANS_W1 + 1], out[i, ANS_W1 + 2] = (iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz
        out[i, ANS_INERTIA], out[i, ANS_INERTIA + 1], out[i, ANS_INERTIA + 2] = ix, iy, iz
        if state[i, R_CI_FRESH] == 0.0:
            p = _sandwich(state, params, i, iv, meat, lag, vec)
            for r in range(3):
                v = _covariance_entry(state, i, meat, p, r, r)
                state[i, R_CI95 + r] = Z95 * math.sqrt(v if not (v < 0.0) else 0.0)
            if params[i, PR_REG + RP_COM] != 0.0:
                kc = _com_column(params, i)
                for r in range(2):
                    v = _covariance_entry(state, i, meat, p, kc + r, kc + r)
                    state[i, R_COM_CI95 + r] = Z95 * math.sqrt(v if not (v < 0.0) else 0.0)
            state[i, R_CI_FRESH] = 1.0
        for r in range(3):
            out[i, ANS_CI95 + r] = state[i, R_CI95 + r]
        k = 3
        if params[i, PR_REG + RP_PRODUCTS] != 0.0:
            for r in range(3):
                out[i, ANS_PRODUCTS + r] = state[i, R_THETA + 3 + r]
            k = 6
        else:
            for r in range(3):
                out[i, ANS_PRODUCTS + r] = np.nan
        for r in range(3):
            out[i, ANS_BIAS + r] = state[i, R_THETA + k + r] if params[i, PR_REG + RP_BIAS] != 0.0 else np.nan
        out[i, ANS_ADAPTING] = 1.0
        if params[i, PR_REG + RP_COM] != 0.0:
            kc = _com_column(params, i)
            for r in range(2):
                out[i, ANS_COM + r] = state[i, R_THETA + kc + r]
                out[i, ANS_COM_CI95 + r] = state[i, R_COM_CI95 + r]
        else:
            for r in range(2):
                out[i, ANS_COM + r] = np.nan
                out[i, ANS_COM_CI95 + r] = np.nan
        out[i, ANS_COM + 2] = np.nan  # rz: not observable from thrust
        out[i, ANS_COM_CI95 + 2] = np.nan


@kernel
def rls_answer(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Every flight's answers into out (N, ANS_WIDTH): w1, inertia (kg·m²), ci95 half-widths
    (kg·m²), products (NaN if not carried), bias (N·m, NaN if not carried), adapting 1.0, CoM
    (rx, ry, NaN) and its ci95 (m, NaN if not carried).
    Writes the state's ci95 cache (R_CI95) where a point changed it."""
    _answer(state, params, out, False)


class RLSEstimator(KernelEstimator):
    """Recursive least squares on the torque regression.

    Parameters
    ----------
    form: regression form, ``"window"`` (default: disjoint windows, honest intervals), ``"filter"``
        or ``"triangle"`` (triangle-weighted windows, half-width ``window_s``: the gyro noise in
        the regressor averaged, regression.py; with ``ci_hac`` for honest intervals).
    window_s: window length of the window form (the triangle's half-width, its point spacing), s.
    filter_rate_1_s: bandwidth λ of the filter form, 1/s.
    tau_motor_s: nominal rotor time constant for the torque lag model, s (None: commanded torque).
    products: estimate the products of inertia too (full tensor, 6 inertia parameters).
    bias: estimate a constant torque bias (3 parameters, N·m; absorbs a CoM offset only at constant
        thrust).
    com: estimate the CoM offset (rx, ry), m, from the thrust-proportional torque (2 parameters;
        rz is not observable from thrust). Not together with both products and bias.
    com_prior_std_m: prior std of each CoM coordinate, m.
    ci_hac: the calibrated interval (module docstring: Newey–West lag 1 plus the AR(1) tail from
        the measured lag-1 residual correlation); False: the interval as before.
    cusum_threshold: the change test's threshold h (module docstring, "Change detection"); on an
        alarm P is reset to P0 and the residual books restart. None: no test (the default).
    cusum_drift: its drift ν, in std of the normalised residual.
    cusum_warmup_points: W: the test runs from point 2W after the start or an alarm.
    lag_settle_taus: with the lag model, the periods within this many rotor time constants of the
        first sample give no point (regression.py, "Torque source": the trade it makes); 0 (the
        default): they do.
    lag_start: estimate the lag model's start error δ (3 parameters, N·m; regression.py,
        "Torque source") instead: the start's periods are kept and the inertia is unbiased by
        the guessed starting state. Needs the lag model.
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

    The numbers live in ``state`` (N, RLS_WIDTH) and ``params`` (N, RLS_P) (module docstring).
    """

    name = "rls"
    KIND = KIND_RLS
    HAS = frozenset({"ci95"})
    reset_kernel = staticmethod(rls_reset)
    update_kernel = staticmethod(rls_update)
    answer_kernel = staticmethod(rls_answer)
    covariance_kernel = staticmethod(rls_covariance)

    def restart_regression(self) -> None:
        """Start the regression front end again, so that no point spans a hole in the data (a
        replayed log); the estimate, its covariance and the books carry on."""
        block = np.ascontiguousarray(self.state[:, R_REG:R_REG + REG_WIDTH])
        regression_reset(block)
        self.state[:, R_REG:R_REG + REG_WIDTH] = block
        if self.state.shape[1] > I_HAVE_PREV:  # ci_hac's (or the IV's) lag-1 books: no pair across the hole
            self.state[:, I_HAVE_PREV] = 0.0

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
        com: bool = False,
        com_prior_std_m: float = COM_PRIOR_STD_M,
        ci_hac: bool = False,
        cusum_threshold: float | None = None,
        cusum_drift: float = CUSUM_DRIFT,
        cusum_warmup_points: int = CUSUM_WARMUP_POINTS,
        lag_settle_taus: float = LAG_SETTLE_TAUS,
        lag_start: bool = False,
    ) -> None:
        check_regression(form, filter_rate_1_s, window_s, tau_motor_s, bool(products), bool(bias), bool(com),
                         bool(lag_start))
        if com_prior_std_m <= 0:
            raise ValueError("com_prior_std_m must be positive")
        if min(prior_rel_std, products_prior_rel_std, bias_prior_std_nm, row_std_nm) <= 0:
            raise ValueError("prior and row standard deviations must be positive")
        for label, value in (
            ("forgetting_time_s", forgetting_time_s),
            ("cov_trace_max", cov_trace_max),
            ("cov_eig_max", cov_eig_max),
            ("reset_min_eig", reset_min_eig),
        ):
            if value is not None and value <= 0:
                raise ValueError(f"{label} must be positive or None")
        self.form = form
        self.window_s = float(window_s)
        self.filter_rate_1_s = float(filter_rate_1_s)
        self.tau_motor_s = tau_motor_s
        self.layout = ParameterLayout(products=bool(products), bias=bool(bias), com=bool(com), lag0=bool(lag_start))
        self.lag_start = bool(lag_start)
        self.HAS = frozenset({"ci95"} | ({"products"} if products else set()) | ({"bias"} if bias else set())
                             | ({"com"} if com else set()))
        self.com = bool(com)
        self.com_prior_std_m = float(com_prior_std_m)
        self.ci_hac = bool(ci_hac)
        if cusum_threshold is not None and not cusum_threshold > 0:
            raise ValueError("cusum_threshold must be positive or None")
        if not cusum_drift >= 0:
            raise ValueError("cusum_drift must be ≥ 0")
        if int(cusum_warmup_points) < 1:
            raise ValueError("cusum_warmup_points must be ≥ 1")
        self.cusum_threshold = None if cusum_threshold is None else float(cusum_threshold)
        self.cusum_drift = float(cusum_drift)
        self.cusum_warmup_points = int(cusum_warmup_points)
        self.forgetting_time_s = forgetting_time_s
        self.cov_trace_max = cov_trace_max
        self.cov_eig_max = cov_eig_max
        self.reset_min_eig = reset_min_eig
        self.prior_rel_std = float(prior_rel_std)
        self.products_prior_rel_std = float(products_prior_rel_std)
        self.bias_prior_std_nm = float(bias_prior_std_nm)
        self.row_std_nm = float(row_std_nm)
        self.instrument_delay_windows = getattr(self, "instrument_delay_windows", 0)
        row = np.full(RLS_P, np.nan)
        row[PR_REG:PR_REG + REG_P] = regression_params(form, self.filter_rate_1_s, self.window_s, tau_motor_s,
                                                       products, bias, com, lag_settle_taus, lag_start)
        for col, value in ((PR_FORGET, forgetting_time_s), (PR_TRACE_MAX, cov_trace_max),
                           (PR_EIG_MAX, cov_eig_max), (PR_RESET_MIN, reset_min_eig)):
            row[col] = np.nan if value is None else float(value)
        row[PR_PRIOR_REL], row[PR_PROD_PRIOR] = self.prior_rel_std, self.products_prior_rel_std
        row[PR_BIAS_PRIOR], row[PR_ROW_STD] = self.bias_prior_std_nm, self.row_std_nm
        row[PR_DELAY] = float(self.instrument_delay_windows)
        row[PR_SHIFT] = float(getattr(self, "instrument_shift_periods", 0))
        row[PR_COM_PRIOR] = self.com_prior_std_m
        row[PR_CI_HAC] = float(self.ci_hac)
        if self.cusum_threshold is not None:  # NaN threshold: the test is off
            row[PR_CUSUM_H], row[PR_CUSUM_NU] = self.cusum_threshold, self.cusum_drift
            row[PR_CUSUM_WARMUP] = float(self.cusum_warmup_points)
        self.param_row = row
        self.reset((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))  # arrays exist before the flight's reset

    def params_rows(self, n: int) -> np.ndarray:
        return np.broadcast_to(self.param_row, (n, RLS_P))

    def new_state(self, n: int) -> np.ndarray:
        # ci_hac keeps the IV's residual books (at the current estimate, with their lag-1 part).
        return np.zeros((n, (iv_width(0) if self.ci_hac else RLS_WIDTH) + self._cusum_width()))

    def _cusum_width(self) -> int:
        """The change-detection block's width (C_WIDTH when the test is on, else 0)."""
        return C_WIDTH if self.cusum_threshold is not None else 0

    def alarm_times_s(self) -> list[list[float]]:
        """Per flight, the change-detection alarm times, s since the estimator's reset (the
        first C_TIMES_SLOTS of them; [] without the test)."""
        if self.cusum_threshold is None:
            return [[] for _ in range(self.n_flights)]
        block = self.state[:, self.state.shape[1] - C_WIDTH:]
        out = []
        for row in block:
            k = min(int(row[C_ALARMS]), C_TIMES_SLOTS)
            out.append([float(t) for t in row[C_TIMES:C_TIMES + k]])
        return out

    @property
    def n_alarms(self) -> int:
        """Change-detection alarms so far, summed over the flights (0 without the test)."""
        if self.cusum_threshold is None:
            return 0
        return int(self.state[:, self.state.shape[1] - C_WIDTH + C_ALARMS].sum())

    # -- views of the state (tests and diagnostics read them; copies) ---------------------------
    @property
    def _p(self) -> np.ndarray:
        """P in scaled units (N, p, p)."""
        p = self.layout.n
        return self.state[:, R_P:R_P + PP].reshape(-1, PMAX, PMAX)[:, :p, :p].copy()

    @_p.setter
    def _p(self, value: np.ndarray) -> None:
        p = self.layout.n
        self.state[:, R_P:R_P + PP].reshape(-1, PMAX, PMAX)[:, :p, :p] = value  # a view: writes the state
        self.state[:, R_CI_FRESH] = 0.0
        self._answer()

    def _grow(self, lam: float) -> np.ndarray:
        """P/λ with the hard trace cap (grow_covariance), without changing the state."""
        p = self.layout.n
        out = self.state[:, R_P:R_P + PP].reshape(-1, PMAX, PMAX).copy()
        for i in range(out.shape[0]):
            grow_covariance(out[i], float(lam), p)
        return out[:, :p, :p]

    @property
    def _scale(self) -> np.ndarray:
        return self.state[:, R_SCALE:R_SCALE + self.layout.n].copy()

    @property
    def _theta0(self) -> np.ndarray:
        return self.state[:, R_THETA0:R_THETA0 + self.layout.n].copy()

    @property
    def theta_rows(self) -> np.ndarray:
        """θ in SI units (N, p), order as :attr:`ParameterLayout.names`."""
        return self.state[:, R_THETA:R_THETA + self.layout.n].copy()

    @property
    def n_resets(self) -> int:
        """Covariance resets so far, summed over the flights."""
        return int(self.state[:, R_RESETS].sum())

    def covariance_rows(self) -> np.ndarray:
        """Cov(θ) in SI units (N, p, p), the sandwich of the module docstring."""
        out = np.zeros((self.n_flights, PMAX, PMAX))
        type(self).covariance_kernel(self.state, self.params, out)
        p = self.layout.n
        return out[:, :p, :p]

    def diagnostics(self) -> dict[str, Any]:
        like = 0.0 if self._scalar and self.n_flights == 1 else np.zeros(self.n_flights)
        return {"regression_points": int(self.state[0, R_REG + RS_POINTS]),
                "cov_trace": from_rows(np.trace(self._p, axis1=1, axis2=2)[:, None], like)[0],
                "cov_resets": self.n_resets,
                **({"alarms_s": (self.alarm_times_s()[0] if self._scalar and self.n_flights == 1
                                 else self.alarm_times_s()),
                    "n_alarms": self.n_alarms} if self.cusum_threshold is not None else {})}
