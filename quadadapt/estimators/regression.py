"""The torque regression every regression-based estimator of the zoo shares, in the stage form.

Plant (body frame, rigid body about its CoM):

    I·ν̇ + ν × (I·ν) = τ + b

with ν = (p, q, r) the body rates, τ the torque the rotors produce and b a constant torque bias.

CoM option (``com``): the rotor thrust F = (0, 0, T) (T the collective, body z) acts through the
geometric centre, the body origin, and τ is the rotors' torque about it. With the CoM at
r = (rx, ry, rz) from the origin (body frame, MuJoCo's body ``ipos``), the thrust's torque about
the CoM adds (−r) × F = (−ry·T, rx·T, 0): it scales with T, so a constant bias does not absorb it.
rz multiplies nothing (F is along z): it is not observable from thrust and not estimated.
Moved to the left side it adds two parameters (rx, ry) with regressor columns −∫T dt (y row, rx)
and +∫T dt (x row, ry), normalised like the other primitives (a mean thrust, N). The left side is linear in the parameters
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
combination of valid increment equations is valid, so the three *forms* offered here are all exact
in the same sense:

- ``"filter"``: the increments are passed through the discrete first-order filter
  X_k+1 = g·X_k + (1 − g)/dt · ΔX_k, g = exp(−λ·dt). This is the λ/(s+λ) filtered regression
  (the ν̇ column becomes λ·(ν − ν_f)), one regression point per control period (rows correlated).
- ``"window"``: the increments are summed over disjoint windows of ``window_s`` and divided by the
  window length, one point per window (the integrated momentum form; with white torque errors the
  points are independent, which is what an honest covariance needs).
- ``"triangle"``: the period equations weighted by a triangle of half-width ``window_s`` (m
  periods: weights 1/m, 2/m, …, 1, …, 1/m over 2m − 1 periods), one point per m periods, divided
  by the weighted length m·dt. The triangle is the box convolved with itself: the point is the
  mean of the m window-form points whose windows start at each of m consecutive periods, so it is
  as exact as they are. What it changes is where the gyro noise enters: the window form's rate
  increment holds the noise of its two end samples only, (n_end − n_start)/W, the triangle's
  every sample of its span with weight ±1/m, i.e. the difference of two m-sample means of the
  noise, √m times smaller (at 1 kHz and m = 50, seven-fold). Errors in variables attenuate least
  squares by var(noise in Φ)/var(Φ), so that bias falls roughly m-fold or more (the oracle: 7×
  at m = 10, 49× at m = 20, tests/test_triangle_form.py; it does not vanish with more data), to
  below the variance on the realistic IMU with m = 50, and plain RLS needs no instrument. Consecutive points share half their span:
  under white torque errors their residuals correlate at lag 1 only (ρ = 1/4; −1/2 for the gyro
  noise's part), which the ``ci_hac`` interval's Newey–West lag-1 term covers exactly. The
  points lag their window by one window (the point completed at the end of window k spans
  windows k − 1 and k). Streaming: each period adds its increments with weight (u + 1)/m to
  RS_ACC (the rising half of the point that starts with this window) and (m − 1 − u)/m to
  RS_FALL (the falling half of the point that started with the previous one), u the period's
  index in the window.

Both are normalised so y is a torque (N·m) and Φ has units of rad/s² (rate-squared columns in
(rad/s)², the bias column dimensionless).

Torque source: the commanded ``tau_cmd_nm`` held over the period (zero-order hold), or, with
``tau_motor_s``, the commanded torque through a first-order lag T·τ̇ = τ_cmd − τ, integrated
exactly over the held period:

    ∫ τ dt = τ_cmd·dt + (τ_k − τ_cmd)·T·(1 − e^(−dt/T)),   τ_k+1 = τ_cmd + (τ_k − τ_cmd)·e^(−dt/T).

The lag model's state at the first sample is not known (it is taken as settled on the first
command); its error decays as e^(−t/T). ``lag_settle_taus`` k > 0 (RP_SETTLE) lets the periods
within k time constants of the first sample (and of a restart, regression_reset) feed the lag
model but no point (e^(−k) of the start's error is left). Default 0, because it is a trade,
measured on the standard benchmark (RLS on the triangle form, 10 seeds): the benchmark's flights
start with a body-rate kick, and the controller's first command answers it, so the settled-start
guess is wrong by up to the kick's torque. Using those periods leaves Ix 0.03-0.24 % low on the
lag conditions (a bias that grew with the kick and that no interval covers; offline least
squares on the same flights without the first 5 and 10 time constants: 0.001-0.003 % and
< 0.001 %). Dropping 10 time constants removes it, but the kick's periods are also most of the
information a slow path has in its first second: the time to stay within 2 % rose from 0.15 s
to 0.65-2.3 s on the lag20 cases, and the change test, whose books then start later in the
convergence, missed the payload drop on figure8/real-vehicle and circle/payload-drop (3 of 30
cases no longer within 2 %).

``lag_start`` (RP_LAG0) keeps those periods and estimates the start error instead: the lag is
linear, so the rotors' true torque is the modelled one plus δ·e^(−(t − t0)/T), δ the (unknown)
difference of the true and the modelled lag state at the first sample t0. Moved to the left side
it is three more parameters δ = (δx, δy, δz), N·m, each with the column −∫e^(−(t − t0)/T) dt on
its own axis row (PRIM_DECAY), after the inertias, the bias and the CoM; their prior std is
``bias_prior_std_nm``. The columns vanish after a few T, so δ is learnt from the start and then
left alone; the inertia loses none of the start's data. Exact where the lag model is (the
thrust's own start error, which multiplies the CoM, is left out: second order). Offline least
squares on the benchmark's lag20 flights: Ix −0.03 … −0.22 % without it, < 0.0001 % with it.
Not with products and the bias or the CoM together (PMAX), and only with the lag model.

The stage form (quadadapt/jit.py): every formula above is a kernel of this module; the classes
(:class:`TorqueRegression`, and :class:`RegressionEstimator`, the numpy-side bookkeeping of the
estimators not yet in the stage form) hold the arrays and call them. An estimator kernel embeds
the regression: its state row holds a REG_WIDTH block, its parameter row a REG_P block, and it
calls :func:`regression_point` per flight with those row slices and its own scratch arrays.

PMAX = 9 parameters at most: regressor rows are always PMAX wide (columns ≥ p are zero), so
layouts do not depend on the options. Parameter order: Ix, Iy, Iz[, Ixy, Ixz, Iyz][, bx, by, bz]
[, rx, ry] (the bias starts at column 3 without products, at 6 with them; the CoM after both).
The CoM with products *and* bias would need 11: that combination is refused (the bias and the
CoM both model a static torque; choose one of them with the products).

Regression state, one float64 row of REG_WIDTH per flight (``reg_state``):

    RS_HAVE      0      1.0 once the first sample is in (the increments need a previous sample)
    RS_NU_PREV   1:4    rates of the previous sample, rad/s
    RS_TAU_PREV  4:7    torque held over the period that just ended, N·m
    RS_TAU_LAG   7:10   modelled rotor torque at the previous sample (lag option), N·m
    RS_COUNT     10     periods summed in the current window (window form)
    RS_POINTS    11     points completed so far
    RS_ACC       12:27  the 15 primitives being filtered (filter form, normalised) or summed
                        (window form, not yet normalised); layout of PRIM_* below
    RS_SPAN      27     the time the last point summarises, s (the window's length, or dt_s)
    RS_THRUST_PREV 28   collective thrust held over the period that just ended, N
    RS_THRUST_LAG  29   modelled rotor thrust at the previous sample (lag option), N
    RS_FALL      30:45  triangle form: the current window's periods weighted for the point that
                        ends with it (falling weights); RS_ACC holds the rising ones
    RS_RISE_PREV 45:60  triangle form: the previous window's rising sums (the first half of the
                        point completed at the end of this window)
    RS_HAVE_RISE 60     1.0 once RS_RISE_PREV holds a whole window
    RS_SETTLE    61     lag option: s since the first sample, counted up to RP_SETTLE·T
    RS_DECAY     62     lag option: e^(−(t − t0)/T) at the current sample, t0 the first sample's

Regression parameters, one float64 row of REG_P per flight (``reg_params``):

    RP_FORM      0      0.0 filter form, 1.0 window form, 2.0 triangle form
    RP_RATE      1      λ of the filter form, 1/s
    RP_WINDOW    2      window length of the window form, s
    RP_LAG       3      1.0: model the rotor lag with RP_TAU_MOTOR; 0.0: commanded torque as is
    RP_TAU_MOTOR 4      rotor time constant T, s (unused without RP_LAG)
    RP_PRODUCTS  5      1.0: carry the products of inertia
    RP_BIAS      6      1.0: carry a torque bias
    RP_NPAR      7      p, the number of parameters (3, 6, 9 or 6 with bias only; +2 with the CoM)
    RP_COM       8      1.0: carry the CoM offset (rx, ry)
    RP_SETTLE    9      lag option: time constants after the first sample that give no point
                        (LAG_SETTLE_TAUS by default; 0: every period, as before the settling)
    RP_LAG0      10     1.0: carry the lag model's start error δ = (δx, δy, δz), N·m (lag_start)

Primitives (``prim``, 15 per flight, PRIM_*): 0:3 rate increments Δν (normalised: "filtered ν̇",
rad/s²), 3:9 ∫(pp, qq, rr, qr, pr, pq) dt, 9:12 ∫τ dt (normalised: a torque, N·m), 12 ∫1 dt,
13 ∫T dt (normalised: a thrust, N; the signal row's SIG_THRUST, through the lag model as τ),
14 ∫e^(−(t − t0)/T) dt (lag option: the shape of the lag model's start error; 0 without).

Kernels (all callable from other kernels):

    regression_point(rs (REG_WIDTH,), rp (REG_P,), sig_row (SIG_WIDTH,), dt_s,
                     phi (3, PMAX), y (3,), prim (13,), head (3, PMAX)) -> int
        one flight's sample (rates SIG_NU, torque SIG_TAU of base.py's signal row); returns
        NO_POINT (0), POINT (1: phi, y, prim written, rs[RS_SPAN] the point's span) or
        POINT_HEAD (2: also head, Φ of the window without its last period). Outputs are left
        untouched when there is no point.
    regression_point_into(rs, rp, sig_row, dt_s, phi, y, prim, head, inc (13,)) -> int
        the same with the caller's scratch row for the increments (no allocation per flight)
    regression_step(st (N, W), i, s0, pr (N, P), p0, sig (N, SIG_WIDTH), dt_s, phi, y, prim, head,
                    inc) -> int
        the same for flight i of arrays addressed in place (state columns s0:s0 + REG_WIDTH,
        parameter columns p0:p0 + REG_P): no row views, the cheapest from an estimator kernel
    regression_update(reg_state (N, REG_WIDTH), reg_params (N, REG_P), sig (N, SIG_WIDTH), dt_s,
                      active (N,) bool, phi (N, 3, PMAX), y (N, 3), prim (N, 13),
                      head (N, 3, PMAX), ready (N,) int64)
        regression_point for every active flight (ready[i] its answer; 0 when inactive).
    regression_reset(reg_state (N, REG_WIDTH))      the state of a fresh regression
    regressor_row(prim (13,), products, bias, phi (3, PMAX), y (3,))   Φ, y from primitives
    regressor_row_com(prim (14,), products, bias, com, phi, y)          the same with the CoM
    prior_scale_com(scale (PMAX,), products, bias, com_prior_std_m)    σ of the CoM columns (m)
    prior_scale(i0 (3,), prior_rel_std, products_prior_rel_std, bias_prior_std_nm, products,
                bias, scale (PMAX,))                σ of the scaled parameters θ̃ = θ/σ
    whiten(phi (3, ≥p), y (3,), scale (≥p,), row_std_nm, p, phi_out (3, ≥p), y_out (3,))
        (Φ·diag(σ)/σ_y, y/σ_y); with row_std_nm = 1: Φ̃ = Φ·diag(σ) (the scaled regressor);
        phi_out's columns ≥ p are zeroed
    whiten_rows / prior_scale_rows: the same for N flights ((N, ...) arrays)
    eigh_rows(sym (..., p, p)) -> (lam (..., p), q (..., p, p));  eigvalsh_rows(sym) -> lam
        np.linalg.eigh per matrix (ascending), NaN for a non-finite one.

Sources: Ljung, *System Identification* (1999), ch. 7 (prediction-error regressions, filtered
regressors); Slotine & Li, *Applied Nonlinear Control* (1991), §8.8 (filtered torque regression
for composite adaptation); Söderström & Stoica, *System Identification* (1989).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

from .base import SIG_NU, SIG_TAU, SIG_THRUST, SIG_WIDTH, Estimator, RateSignals, Vec3, as_rows, from_rows, w1_from_inertia

PMAX = 9  # most parameters a regression carries (3 inertias, 3 products, 3 bias; or the 2 CoM for one of them)

# Primitives (normalised by the period or window length when they form a point).
N_PRIMITIVES = 15
PRIM_DNU, PRIM_PP, PRIM_QQ, PRIM_RR, PRIM_QR, PRIM_PR, PRIM_PQ, PRIM_TAU, PRIM_ONE = 0, 3, 4, 5, 6, 7, 8, 9, 12
PRIM_THRUST = 13
PRIM_DECAY = 14  # ∫ e^(−(t − t0)/T) dt, the lag model's start error's shape (lag option; 0 without)

# Regression state row (see the module docstring).
RS_HAVE, RS_NU_PREV, RS_TAU_PREV, RS_TAU_LAG, RS_COUNT, RS_POINTS, RS_ACC = 0, 1, 4, 7, 10, 11, 12
RS_SPAN = RS_ACC + N_PRIMITIVES
RS_THRUST_PREV, RS_THRUST_LAG = RS_SPAN + 1, RS_SPAN + 2
RS_FALL = RS_SPAN + 3  # the triangle form's two more sums and their flag
RS_RISE_PREV = RS_FALL + N_PRIMITIVES
RS_HAVE_RISE = RS_RISE_PREV + N_PRIMITIVES
RS_SETTLE = RS_HAVE_RISE + 1  # time since the first sample while the lag model settles, s
RS_DECAY = RS_SETTLE + 1  # e^(−(t − t0)/T) at the current sample (lag option)
REG_WIDTH = RS_DECAY + 1

#: The default of RP_SETTLE: with the lag model, the rotor time constants after the first sample
#: whose periods give no point (module docstring, "Torque source"); 0: every period gives one.
LAG_SETTLE_TAUS = 0.0

# Regression parameter row.
RP_FORM, RP_RATE, RP_WINDOW, RP_LAG, RP_TAU_MOTOR, RP_PRODUCTS, RP_BIAS, RP_NPAR, RP_COM, RP_SETTLE, RP_LAG0 = range(11)
REG_P = 11

COM_PRIOR_STD_M = 0.02  # default prior std of each CoM coordinate, m (a 2 cm offset is a poorly built vehicle)

#: the regression forms, in the order of their RP_FORM codes (module docstring)
FORMS = ("filter", "window", "triangle")

# regression_point's answers.
NO_POINT, POINT, POINT_HEAD = 0, 1, 2


@kernel
def _round_half_even(x: float) -> int:
    """Python's round() of a float (ties to even), the same compiled and interpreted."""
    f = math.floor(x)
    d = x - f
    if d > 0.5 or (d == 0.5 and f % 2.0 != 0.0):
        f += 1.0
    return int(f)


@kernel
def regressor_row(prim: np.ndarray, products: bool, bias: bool, phi: np.ndarray, y: np.ndarray) -> None:
    """Normalised primitives (13,) → Φ (3, PMAX), y (3,) with Φ·θ = y (columns ≥ p zero)."""
    ap, aq, ar = prim[0], prim[1], prim[2]
    pp, qq, rr, qr, pr, pq = prim[3], prim[4], prim[5], prim[6], prim[7], prim[8]
    for a in range(3):
        for j in range(PMAX):
            phi[a, j] = 0.0
    # Diagonal inertias (see the module docstring for the expansion).
    phi[0, 0], phi[0, 1], phi[0, 2] = ap, -qr, qr
    phi[1, 0], phi[1, 1], phi[1, 2] = pr, aq, -pr
    phi[2, 0], phi[2, 1], phi[2, 2] = -pq, pq, ar
    k = 3
    if products:
        phi[0, 3], phi[0, 4], phi[0, 5] = aq - pr, ar + pq, qq - rr
        phi[1, 3], phi[1, 4], phi[1, 5] = ap + qr, rr - pp, ar - pq
        phi[2, 3], phi[2, 4], phi[2, 5] = pp - qq, ap - qr, aq + pr
        k = 6
    if bias:
        # The bias enters the right side; moved to the left it is −b·∫1 dt.
        for a in range(3):
            phi[a, k + a] = -prim[12]
    y[0], y[1], y[2] = prim[9], prim[10], prim[11]


@kernel
def regressor_row_com(prim: np.ndarray, products: bool, bias: bool, com: bool, phi: np.ndarray,
                      y: np.ndarray) -> None:
    """:func:`regressor_row` plus, with ``com``, the CoM columns (rx, ry) after the inertias and
    the bias: the thrust's torque about the CoM (−ry·T, rx·T, 0) moved to the left side
    (prim (14,), PRIM_THRUST a mean thrust, N)."""
    regressor_row(prim, products, bias, phi, y)
    if com:
        k = 3 + (3 if products else 0) + (3 if bias else 0)
        thrust = prim[PRIM_THRUST]
        phi[1, k] = -thrust  # rx enters τ_q as +rx·T
        phi[0, k + 1] = thrust  # ry enters τ_p as −ry·T


@kernel
def regressor_row_full(prim: np.ndarray, products: bool, bias: bool, com: bool, lag0: bool, phi: np.ndarray,
                       y: np.ndarray) -> None:
    """:func:`regressor_row_com` plus, with ``lag0``, the lag start error's columns (δx, δy, δz)
    after the CoM: −∫e^(−(t − t0)/T) dt on each axis' own row (module docstring)."""
    regressor_row_com(prim, products, bias, com, phi, y)
    if lag0:
        k = 3 + (3 if products else 0) + (3 if bias else 0) + (2 if com else 0)
        for a in range(3):
            phi[a, k + a] = -prim[PRIM_DECAY]


@kernel
def regression_point(rs: np.ndarray, rp: np.ndarray, sig_row: np.ndarray, dt_s: float, phi: np.ndarray,
                     y: np.ndarray, prim: np.ndarray, head: np.ndarray) -> int:
    """One flight's sample: the rates at the start of the coming period and the torque held over
    it. Returns NO_POINT, POINT or POINT_HEAD (see the module docstring); updates ``rs``."""
    return regression_point_into(rs, rp, sig_row, dt_s, phi, y, prim, head, stack_zeros(N_PRIMITIVES))


@kernel
def regression_point_into(rs: np.ndarray, rp: np.ndarray, sig_row: np.ndarray, dt_s: float, phi: np.ndarray,
                          y: np.ndarray, prim: np.ndarray, head: np.ndarray, inc: np.ndarray) -> int:
    """:func:`regression_point` with the caller's scratch row ``inc`` (13,) for the increments
    (no allocation per flight: a batch kernel allocates it once per call)."""
    return regression_step(rs[None, :], 0, 0, rp[None, :], 0, sig_row[None, :], dt_s, phi, y, prim, head, inc)


@kernel
def regression_step(st: np.ndarray, i: int, s0: int, pr: np.ndarray, p0: int, sig: np.ndarray, dt_s: float,
                    phi: np.ndarray, y: np.ndarray, prim: np.ndarray, head: np.ndarray, inc: np.ndarray) -> int:
    """:func:`regression_point` of flight i addressed in place: its state is ``st[i, s0:s0 +
    REG_WIDTH]``, its parameters ``pr[i, p0:p0 + REG_P]``, its signal row ``sig[i]`` (an
    estimator passes its own state and parameter arrays with the regression's column offsets).
    Taking no row views keeps the per-flight cost down (a view costs a reference count)."""
    result = NO_POINT
    if st[i, s0 + RS_HAVE] != 0.0:
        # Primitive increments over the period that just ended (trapezoid rule for the products:
        # both end samples are measured rates).
        a0, a1, a2 = st[i, s0 + RS_NU_PREV], st[i, s0 + RS_NU_PREV + 1], st[i, s0 + RS_NU_PREV + 2]
        b0, b1, b2 = sig[i, SIG_NU], sig[i, SIG_NU + 1], sig[i, SIG_NU + 2]
        inc[0], inc[1], inc[2] = b0 - a0, b1 - a1, b2 - a2
        half = 0.5 * dt_s
        inc[PRIM_PP] = half * (a0 * a0 + b0 * b0)
        inc[PRIM_QQ] = half * (a1 * a1 + b1 * b1)
        inc[PRIM_RR] = half * (a2 * a2 + b2 * b2)
        inc[PRIM_QR] = half * (a1 * a2 + b1 * b2)
        inc[PRIM_PR] = half * (a0 * a2 + b0 * b2)
        inc[PRIM_PQ] = half * (a0 * a1 + b0 * b1)
        if pr[i, p0 + RP_LAG] == 0.0:
            for a in range(3):
                inc[PRIM_TAU + a] = st[i, s0 + RS_TAU_PREV + a] * dt_s
            inc[PRIM_DECAY] = 0.0
        else:
            # First-order lag integrated exactly over the held period.
            tm = pr[i, p0 + RP_TAU_MOTOR]
            decay = math.exp(-dt_s / tm)
            inc[PRIM_DECAY] = st[i, s0 + RS_DECAY] * tm * (1.0 - decay)
            st[i, s0 + RS_DECAY] = st[i, s0 + RS_DECAY] * decay
            for a in range(3):
                prev = st[i, s0 + RS_TAU_PREV + a]
                gap = st[i, s0 + RS_TAU_LAG + a] - prev
                inc[PRIM_TAU + a] = prev * dt_s + gap * tm * (1.0 - decay)
                st[i, s0 + RS_TAU_LAG + a] = prev + gap * decay
        # The collective thrust through the same hold (and lag): the CoM's column.
        t_prev = st[i, s0 + RS_THRUST_PREV]
        if pr[i, p0 + RP_LAG] == 0.0:
            inc[PRIM_THRUST] = t_prev * dt_s
        else:
            tm = pr[i, p0 + RP_TAU_MOTOR]
            decay = math.exp(-dt_s / tm)
            t_gap = st[i, s0 + RS_THRUST_LAG] - t_prev
            inc[PRIM_THRUST] = t_prev * dt_s + t_gap * tm * (1.0 - decay)
            st[i, s0 + RS_THRUST_LAG] = t_prev + t_gap * decay
        inc[PRIM_ONE] = dt_s
        products, bias = pr[i, p0 + RP_PRODUCTS] != 0.0, pr[i, p0 + RP_BIAS] != 0.0
        com = pr[i, p0 + RP_COM] != 0.0
        lag0 = pr[i, p0 + RP_LAG0] != 0.0
        settling = False
        if pr[i, p0 + RP_LAG] != 0.0 and st[i, s0 + RS_SETTLE] < pr[i, p0 + RP_SETTLE] * pr[i, p0 + RP_TAU_MOTOR]:
            st[i, s0 + RS_SETTLE] += dt_s
            settling = True
        if settling:
            pass
        elif pr[i, p0 + RP_FORM] == 0.0:
            g = math.exp(-pr[i, p0 + RP_RATE] * dt_s)
            c = (1.0 - g) / dt_s
            for j in range(N_PRIMITIVES):
                st[i, s0 + RS_ACC + j] = g * st[i, s0 + RS_ACC + j] + c * inc[j]
                prim[j] = st[i, s0 + RS_ACC + j]
            regressor_row_full(prim, products, bias, com, lag0, phi, y)
            st[i, s0 + RS_POINTS] += 1.0
            st[i, s0 + RS_SPAN] = dt_s
            result = POINT
        elif pr[i, p0 + RP_FORM] == 2.0:
            periods = max(1, _round_half_even(pr[i, p0 + RP_WINDOW] / dt_s))
            u = st[i, s0 + RS_COUNT]
            rise, fall = (u + 1.0) / periods, (periods - 1.0 - u) / periods
            for j in range(N_PRIMITIVES):
                st[i, s0 + RS_ACC + j] = st[i, s0 + RS_ACC + j] + rise * inc[j]
                st[i, s0 + RS_FALL + j] = st[i, s0 + RS_FALL + j] + fall * inc[j]
            if u + 1.0 >= periods:
                if st[i, s0 + RS_HAVE_RISE] != 0.0:
                    span = st[i, s0 + RS_RISE_PREV + PRIM_ONE] + st[i, s0 + RS_FALL + PRIM_ONE]
                    for j in range(N_PRIMITIVES):
                        prim[j] = (st[i, s0 + RS_RISE_PREV + j] + st[i, s0 + RS_FALL + j]) / span
                    regressor_row_full(prim, products, bias, com, lag0, phi, y)
                    st[i, s0 + RS_POINTS] += 1.0
                    st[i, s0 + RS_SPAN] = span
                    result = POINT
                for j in range(N_PRIMITIVES):
                    st[i, s0 + RS_RISE_PREV + j] = st[i, s0 + RS_ACC + j]
                    st[i, s0 + RS_ACC + j] = 0.0
                    st[i, s0 + RS_FALL + j] = 0.0
                st[i, s0 + RS_HAVE_RISE] = 1.0
                st[i, s0 + RS_COUNT] = 0.0
            else:
                st[i, s0 + RS_COUNT] = u + 1.0
        else:
            count = st[i, s0 + RS_COUNT] + 1.0
            periods = max(1, _round_half_even(pr[i, p0 + RP_WINDOW] / dt_s))
            if count >= periods:
                span = st[i, s0 + RS_ACC + PRIM_ONE] + inc[PRIM_ONE]
                head_span = st[i, s0 + RS_ACC + PRIM_ONE]
                if count >= 2.0:
                    # Φ of the window without its last period (shares no rate sample with the next).
                    for j in range(N_PRIMITIVES):
                        prim[j] = st[i, s0 + RS_ACC + j] / head_span
                    regressor_row_full(prim, products, bias, com, lag0, head, y)
                    result = POINT_HEAD
                else:
                    result = POINT
                for j in range(N_PRIMITIVES):
                    prim[j] = (st[i, s0 + RS_ACC + j] + inc[j]) / span
                    st[i, s0 + RS_ACC + j] = 0.0
                regressor_row_full(prim, products, bias, com, lag0, phi, y)
                st[i, s0 + RS_COUNT] = 0.0
                st[i, s0 + RS_POINTS] += 1.0
                st[i, s0 + RS_SPAN] = span
            else:
                for j in range(N_PRIMITIVES):
                    st[i, s0 + RS_ACC + j] = st[i, s0 + RS_ACC + j] + inc[j]
                st[i, s0 + RS_COUNT] = count
    else:
        st[i, s0 + RS_HAVE] = 1.0
        if pr[i, p0 + RP_LAG] != 0.0:
            # Assume the rotors start settled on the first command (no better knowledge).
            for a in range(3):
                st[i, s0 + RS_TAU_LAG + a] = sig[i, SIG_TAU + a]
            st[i, s0 + RS_THRUST_LAG] = sig[i, SIG_THRUST]
            st[i, s0 + RS_DECAY] = 1.0
    for a in range(3):
        st[i, s0 + RS_NU_PREV + a] = sig[i, SIG_NU + a]
        st[i, s0 + RS_TAU_PREV + a] = sig[i, SIG_TAU + a]
    st[i, s0 + RS_THRUST_PREV] = sig[i, SIG_THRUST]
    return result


@kernel
def regression_update(reg_state: np.ndarray, reg_params: np.ndarray, sig: np.ndarray, dt_s: float,
                      active: np.ndarray, phi: np.ndarray, y: np.ndarray, prim: np.ndarray, head: np.ndarray,
                      ready: np.ndarray) -> None:
    """:func:`regression_point` for each active flight of a batch (``ready[i]`` its answer)."""
    inc = stack_zeros(N_PRIMITIVES)
    l_phi, l_y, l_prim, l_head = stack_zeros((3, PMAX)), stack_zeros(3), stack_zeros(N_PRIMITIVES), stack_zeros((3, PMAX))
    for i in range(reg_state.shape[0]):
        r = NO_POINT
        if active[i]:
            r = regression_step(reg_state, i, 0, reg_params, 0, sig, dt_s, l_phi, l_y, l_prim, l_head, inc)
        ready[i] = r
        if r != NO_POINT:
            for a in range(3):
                y[i, a] = l_y[a]
                for j in range(PMAX):
                    phi[i, a, j] = l_phi[a, j]
                    if r == POINT_HEAD:
                        head[i, a, j] = l_head[a, j]
            for j in range(N_PRIMITIVES):
                prim[i, j] = l_prim[j]


@kernel
def regression_reset(reg_state: np.ndarray) -> None:
    """A fresh regression for every flight (no previous sample, empty window)."""
    for i in range(reg_state.shape[0]):
        for j in range(REG_WIDTH):
            reg_state[i, j] = 0.0


@kernel
def prior_scale(i0: np.ndarray, prior_rel_std: float, products_prior_rel_std: float, bias_prior_std_nm: float,
                products: bool, bias: bool, scale: np.ndarray) -> None:
    """σ (PMAX,) of θ̃ = θ/σ from the initial diagonal inertia i0 (3,), kg·m² (unused columns 1)."""
    for j in range(PMAX):
        scale[j] = 1.0
    for j in range(3):
        scale[j] = prior_rel_std * abs(i0[j])
    k = 3
    if products:
        # np.mean's order: (|I0x| + |I0y|) + |I0z|, then / 3
        mean = (abs(i0[0]) + abs(i0[1]) + abs(i0[2])) / 3.0
        for j in range(3, 6):
            scale[j] = products_prior_rel_std * mean
        k = 6
    if bias:
        for j in range(k, k + 3):
            scale[j] = bias_prior_std_nm


@kernel
def prior_scale_com(scale: np.ndarray, products: bool, bias: bool, com_prior_std_m: float) -> None:
    """σ of the CoM columns (rx, ry), m, into ``scale`` (PMAX,) after :func:`prior_scale`."""
    k = 3 + (3 if products else 0) + (3 if bias else 0)
    scale[k] = com_prior_std_m
    scale[k + 1] = com_prior_std_m


@kernel
def whiten(phi: np.ndarray, y: np.ndarray, scale: np.ndarray, row_std_nm: float, p: int, phi_out: np.ndarray,
           y_out: np.ndarray) -> None:
    """(Φ·diag(σ)/σ_y, y/σ_y) of one point: rows in units of the assumed row error std, so the
    prior (unit std in θ̃) and the data weigh as in a Bayesian LS. row_std_nm = 1 gives the
    scaled regressor Φ̃ = Φ·diag(σ) (and y)."""
    for a in range(3):
        for j in range(p):
            phi_out[a, j] = phi[a, j] * (scale[j] / row_std_nm)
        for j in range(p, phi_out.shape[1]):
            phi_out[a, j] = 0.0
        y_out[a] = y[a] / row_std_nm


@kernel
def whiten_rows(phi: np.ndarray, y: np.ndarray, scale: np.ndarray, row_std_nm: float, p: int, phi_out: np.ndarray,
                y_out: np.ndarray) -> None:
    """:func:`whiten` for N flights: phi (N, 3, ≥p), y (N, 3), scale (N, ≥p)."""
    for i in range(phi.shape[0]):
        whiten(phi[i], y[i], scale[i], row_std_nm, p, phi_out[i], y_out[i])


@kernel
def prior_scale_rows(i0: np.ndarray, prior_rel_std: float, products_prior_rel_std: float, bias_prior_std_nm: float,
                     products: bool, bias: bool, scale: np.ndarray) -> None:
    """:func:`prior_scale` for N flights: i0 (N, 3), scale (N, PMAX)."""
    for i in range(i0.shape[0]):
        prior_scale(i0[i], prior_rel_std, products_prior_rel_std, bias_prior_std_nm, products, bias, scale[i])


@kernel
def _finite(a: np.ndarray) -> bool:
    for v in a.flat:
        if not math.isfinite(v):
            return False
    return True


@kernel
def eigh_rows(sym: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.linalg.eigh`` over stacked symmetric matrices (..., p, p), a non-finite matrix giving
    NaN eigenvalues and vectors instead of LinAlgError: in a batch one flight's lost estimate
    (reported by its guard) must not stop the estimator for the others. Ascending eigenvalues."""
    p = sym.shape[-1]
    flat = np.ascontiguousarray(sym).reshape((-1, p, p))
    n = flat.shape[0]
    lam = np.empty((n, p))
    q = np.empty((n, p, p))
    for i in range(n):
        m = flat[i]
        if _finite(m):
            w, v = np.linalg.eigh(m)
            lam[i] = w
            q[i] = v
        else:
            lam[i] = np.nan
            q[i] = np.nan
    return lam.reshape(sym.shape[:-1]), q.reshape(sym.shape)


@kernel
def eigvalsh_rows(sym: np.ndarray) -> np.ndarray:
    """``np.linalg.eigvalsh`` like :func:`eigh_rows` (NaN for a non-finite matrix)."""
    p = sym.shape[-1]
    flat = np.ascontiguousarray(sym).reshape((-1, p, p))
    n = flat.shape[0]
    lam = np.empty((n, p))
    for i in range(n):
        m = flat[i]
        if _finite(m):
            lam[i] = np.linalg.eigvalsh(m)
        else:
            lam[i] = np.nan
    return lam.reshape(sym.shape[:-1])


@dataclass(frozen=True)
class ParameterLayout:
    """Which parameters the regression carries: 3 diagonal inertias, optionally the 3 products
    (Ixy, Ixz, Iyz), optionally a constant torque bias (bx, by, bz) and optionally the CoM offset
    (rx, ry), m."""

    products: bool = False
    bias: bool = False
    com: bool = False
    lag0: bool = False

    @property
    def com_at(self) -> int:
        """Column of rx (ry follows); meaningful with ``com``."""
        return self.n_inertia + (3 if self.bias else 0)

    @property
    def n_inertia(self) -> int:
        return 6 if self.products else 3

    @property
    def n(self) -> int:
        return self.n_inertia + (3 if self.bias else 0) + (2 if self.com else 0) + (3 if self.lag0 else 0)

    @property
    def names(self) -> tuple[str, ...]:
        names = ["Ix", "Iy", "Iz"] + (["Ixy", "Ixz", "Iyz"] if self.products else [])
        names += ["bx", "by", "bz"] if self.bias else []
        names += ["rx", "ry"] if self.com else []
        return tuple(names + (["dtx", "dty", "dtz"] if self.lag0 else []))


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


def check_regression(form: str, filter_rate_1_s: float, window_s: float, tau_motor_s: float | None,
                     products: bool = False, bias: bool = False, com: bool = False, lag_start: bool = False) -> None:
    """The regression options' one-line errors (ValueError)."""
    if lag_start and tau_motor_s is None:
        raise ValueError("lag_start: the lag model's start error needs the lag model (torque: lagged, or tau_motor_s)")
    if lag_start and ParameterLayout(products=bool(products), bias=bool(bias), com=bool(com), lag0=True).n > PMAX:
        raise ValueError("lag_start: with the products and the bias or the CoM it needs more than 9 parameters: "
                         "drop one of them")
    if com and products and bias:
        raise ValueError("com: the CoM with products and bias needs 11 parameters (at most 9): drop bias "
                         "(the CoM and the bias both model a static torque)")
    if form not in FORMS:
        raise ValueError(f"regression form must be one of {', '.join(map(repr, FORMS))}, not {form!r}")
    if filter_rate_1_s <= 0 or window_s <= 0:
        raise ValueError("filter_rate_1_s and window_s must be positive")
    if tau_motor_s is not None and tau_motor_s <= 0:
        raise ValueError("tau_motor_s must be positive or None")


def regression_params(form: str, filter_rate_1_s: float, window_s: float, tau_motor_s: float | None,
                      products: bool, bias: bool, com: bool = False,
                      lag_settle_taus: float = LAG_SETTLE_TAUS, lag_start: bool = False) -> np.ndarray:
    """The (REG_P,) parameter row of a regression (options checked by :func:`check_regression`)."""
    check_regression(form, filter_rate_1_s, window_s, tau_motor_s, products, bias, com, lag_start)
    row = np.zeros(REG_P)
    row[RP_FORM] = float(FORMS.index(form))
    row[RP_RATE] = filter_rate_1_s
    row[RP_WINDOW] = window_s
    row[RP_LAG] = 0.0 if tau_motor_s is None else 1.0
    row[RP_TAU_MOTOR] = 0.0 if tau_motor_s is None else tau_motor_s
    row[RP_PRODUCTS] = float(bool(products))
    row[RP_BIAS] = float(bool(bias))
    row[RP_NPAR] = ParameterLayout(products=bool(products), bias=bool(bias), com=bool(com), lag0=bool(lag_start)).n
    row[RP_COM] = float(bool(com))
    if not lag_settle_taus >= 0:
        raise ValueError("lag_settle_taus must be ≥ 0")
    row[RP_SETTLE] = float(lag_settle_taus)
    row[RP_LAG0] = float(bool(lag_start))
    return row


class TorqueRegression:
    """Builds regression points from the stream of :class:`RateSignals` (N flights at once); the
    arithmetic is :func:`regression_point`'s, the state ``state`` (N, REG_WIDTH), the parameters
    ``params`` (N, REG_P).

    Parameters
    ----------
    form: ``"filter"`` (one point per period, λ/(s+λ) filtered) or ``"window"`` (one point per
        disjoint window, integrated momentum form).
    filter_rate_1_s: λ of the filter form, 1/s (bandwidth of the regression; higher follows
        faster, passes more noise).
    window_s: window length of the window form, s (rounded to whole control periods, ≥ 1).
    tau_motor_s: nominal rotor time constant T, s; None uses the commanded torque as is.
    products / bias / com: carry the products of inertia / a constant torque bias / the CoM
        offset (rx, ry) (the thrust-proportional torque; module docstring).
    """

    def __init__(
        self,
        form: str = "filter",
        filter_rate_1_s: float = 20.0,
        window_s: float = 0.05,
        tau_motor_s: float | None = None,
        products: bool = False,
        bias: bool = False,
        com: bool = False,
    ) -> None:
        check_regression(form, filter_rate_1_s, window_s, tau_motor_s, products, bias, com)
        self.form = form
        self.filter_rate_1_s = float(filter_rate_1_s)
        self.window_s = float(window_s)
        self.tau_motor_s = tau_motor_s
        self.layout = ParameterLayout(products=products, bias=bias, com=com)
        self.param_row = regression_params(form, self.filter_rate_1_s, self.window_s, tau_motor_s, products, bias,
                                           com)
        self.reset(1)

    def reset(self, n_flights: int) -> None:
        self._n = n_flights
        self.params = np.ascontiguousarray(np.broadcast_to(self.param_row, (n_flights, REG_P)))
        self.state = np.zeros((n_flights, REG_WIDTH))
        self._sig = np.zeros((n_flights, SIG_WIDTH))
        self._phi = np.zeros((n_flights, 3, PMAX))
        self._y = np.zeros((n_flights, 3))
        self._prim = np.zeros((n_flights, N_PRIMITIVES))
        self._head = np.zeros((n_flights, 3, PMAX))
        self._ready = np.zeros(n_flights, dtype=np.int64)
        self._active = np.ones(n_flights, dtype=bool)

    @property
    def n_points(self) -> int:
        """Points completed so far (the same for every flight)."""
        return int(self.state[0, RS_POINTS])

    def update(self, nu_rows: np.ndarray, tau_rows: np.ndarray, dt_s: float,
               thrust_rows: np.ndarray | float = 0.0) -> RegressionPoint | None:
        """Feed one sample: rates at the start of the coming period (N, 3), the torque held over
        it (N, 3) and the collective thrust held over it ((N,) or a float, N; the CoM option's
        input). Returns a point when one is complete (always None on the first sample)."""
        self._sig[:, SIG_NU:SIG_NU + 3] = nu_rows
        self._sig[:, SIG_TAU:SIG_TAU + 3] = tau_rows
        self._sig[:, SIG_THRUST] = thrust_rows
        regression_update(self.state, self.params, self._sig, float(dt_s), self._active, self._phi, self._y,
                          self._prim, self._head, self._ready)
        ready = int(self._ready[0])
        if ready == NO_POINT:
            return None
        p = self.layout.n
        point = RegressionPoint(phi=self._phi[:, :, :p].copy(), y=self._y.copy(), prim=self._prim.copy(),
                                span_s=float(self.state[0, RS_SPAN]))
        if ready == POINT_HEAD:
            point.phi_head = self._head[:, :, :p].copy()
        return point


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
        scale = np.empty((n, PMAX))
        prior_scale_rows(np.ascontiguousarray(i0), self.prior_rel_std, self.products_prior_rel_std,
                         self.bias_prior_std_nm, lay.products, lay.bias, scale)
        if lay.com:
            for i in range(n):
                prior_scale_com(scale[i], lay.products, lay.bias, getattr(self, "com_prior_std_m", COM_PRIOR_STD_M))
        self._scale = np.ascontiguousarray(scale[:, :lay.n])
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
        point = self.regression.update(nu, as_rows(sig.tau_cmd_nm), dt_s, as_rows((sig.thrust_n,))[:, 0])
        self._step(sig, nu, point, dt_s)

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        raise NotImplementedError

    # -- helpers ------------------------------------------------------------------------------
    def scaled(self, point: RegressionPoint) -> np.ndarray:
        """Φ̃ = Φ·diag(σ) (N, 3, p): the regressor of the scaled parameters."""
        return self._whiten(point, 1.0)[0]

    def whitened(self, point: RegressionPoint) -> tuple[np.ndarray, np.ndarray]:
        """(Φ̃/σ_y, y/σ_y): rows in units of the assumed row error std ``row_std_nm``, so that the
        prior (unit std in θ̃) and the data are weighted as a Bayesian LS would (recursive LS)."""
        return self._whiten(point, self.row_std_nm)

    def _whiten(self, point: RegressionPoint, row_std_nm: float) -> tuple[np.ndarray, np.ndarray]:
        phi, y = np.empty(point.phi.shape), np.empty(point.y.shape)
        whiten_rows(np.ascontiguousarray(point.phi), point.y, self._scale, row_std_nm, self.layout.n, phi, y)
        return phi, y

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
        k = self.layout.n_inertia
        return from_rows(self._theta[:, k:k + 3].copy(), self._like)

    def diagnostics(self) -> dict[str, Any]:
        return {"regression_points": self.regression.n_points}


def make_regression(
    form: str,
    filter_rate_1_s: float,
    window_s: float,
    tau_motor_s: float | None,
    products: bool,
    bias: bool,
    com: bool = False,
) -> TorqueRegression:
    """The one place estimators build their regression from their keyword parameters."""
    return TorqueRegression(
        form=form,
        filter_rate_1_s=filter_rate_1_s,
        window_s=window_s,
        tau_motor_s=tau_motor_s,
        products=products,
        bias=bias,
        com=com,
    )
