"""Composite adaptation: the paper's tracking-error law plus a prediction-error term.

Tracking part (the paper's law, SPEC §4.3, with the corrected diag(ν̇2d) form of s):

    s      = α·e + Ŵ1⊙f(ν2) − ν̇2d          (formed from THIS estimator's own Ŵ1; f = (qr, pr, pq))
    dŴ1/dt = γ1·f⊙e
    dŴ2/dt = γ2·e⊙s                         (Ŵ2 = diag(Ix, Iy, Iz), the inertia estimate)

Prediction-error part (Slotine & Li 1989; Slotine & Li 1991, §8.8 "composite adaptation"): the
filtered torque regression Φ·θ = y of :mod:`.regression` (filter form, λ/(s+λ)), with its
prediction error ε = Φ·θ̂ − y, adds a normalised gradient (Ioannou & Sun 1996, §4.3.4) on the
scaled parameters θ̃ = θ/σ:

    dθ̃/dt ∋ −k_pe · Φ̃ᵀε / (ρ² + |Φ̃|²_F)       (θ = Ŵ2 [, products][, bias])

and, for Ŵ1, the same idea on the per-axis rate form of the filtered equation,
F[ν̇]_i = W1_i·F[f_i] + (F[τ_i] + b_i·F[1]) / I_i:

    ε1_i = F[ν̇]_i − Ŵ1_i·F[f_i] − (F[τ_i] + b̂_i·F[1]) / Ŵ2_i
    dŴ1_i/dt ∋ k_pe1 · ε1_i·F[f_i] / (ρ1² + F[f_i]²)

At the truth both prediction errors vanish (exactly, up to the regression's quadrature), and the
tracking part's Lyapunov function (SPEC (28)) gains the non-positive term −Σ k·ε²/m², so the
combination keeps the paper's stability argument while using the torque data the tracking law
ignores. Discrete time: forward Euler once per control period (the normalised terms are stable for
dt·k_pe < 2). Options: freeze the tracking part while the mixer saturates (the regression stays
valid: tau_cmd_nm is the realised torque); projection of Ŵ2 onto consistent inertia within a box
around the initial estimate (:func:`.robust.project_inertia`) and of Ŵ1 onto [−1, 1].

Stage form (:mod:`quadadapt.jit`, KIND_COMPOSITE): ``composite_reset``, ``composite_update``,
``composite_answer``. State row (N, COMPOSITE_WIDTH): the shared head of :mod:`.stage` (θ, σ,
θ(0), the regression), then

    M_W1      53:56   Ŵ1 (this estimator's own)
    M_LO      56:59   the projection box's lower corner, box_rel[0]·I0, kg·m²
    M_HI      59:62   its upper corner, box_rel[1]·I0, kg·m²

Parameter row (N, COMPOSITE_P): the head of :mod:`.stage`, then M_GAMMA1, M_GAMMA2, M_PE_RATE
(k_pe, 1/s), M_PE_RATE_W1 (k_pe1, 1/s), M_PE_FLOOR (ρ, N·m), M_PE_FLOOR_W1 (ρ1, (rad/s)²),
M_FREEZE (1.0: freeze the tracking part while saturated), M_PROJECT (1.0: project), M_BOX_LO,
M_BOX_HI (box_rel).
Call the update kernel with the whole batch's arrays, not one flight's slice: the consistent
projection sums one 3-term product in the order the numpy code used, which depended on whether
the batch held one flight (``paired`` of :func:`.robust.project_consistent`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadadapt.jit import kernel, stack_zeros

from .base import ANS_W1, KIND_COMPOSITE, SIG_ALPHA_E, SIG_E, SIG_NU, SIG_NU_D_DOT, SIG_SAT, Vec3
from .regression import N_PRIMITIVES, PMAX, RP_BIAS, RP_NPAR, RP_PRODUCTS
from .robust import project_consistent, project_inertia_rows
from .stage import Q_END, Q_REG, Z_END, Z_SCALE, Z_THETA, ZooKernelEstimator, zoo_answer_row, zoo_point, zoo_reset_row

M_W1, M_LO, M_HI = Z_END, Z_END + 3, Z_END + 6
COMPOSITE_WIDTH = Z_END + 9
(M_GAMMA1, M_GAMMA2, M_PE_RATE, M_PE_RATE_W1, M_PE_FLOOR, M_PE_FLOOR_W1, M_FREEZE, M_PROJECT, M_BOX_LO,
 M_BOX_HI) = range(Q_END, Q_END + 10)
COMPOSITE_P = Q_END + 10


@kernel
def composite_reset(state: np.ndarray, params: np.ndarray, w1_0: np.ndarray, inertia_0: np.ndarray) -> None:
    """θ = I0, Ŵ1 = Ŵ1(0), the projection box around I0, a fresh regression for every flight."""
    for i in range(state.shape[0]):
        row = state[i]
        zoo_reset_row(row, params[i], inertia_0[i])
        for j in range(3):
            row[M_W1 + j] = w1_0[i, j]
            row[M_LO + j] = params[i, M_BOX_LO] * inertia_0[i, j]
            row[M_HI + j] = params[i, M_BOX_HI] * inertia_0[i, j]


@kernel
def composite_step(row: np.ndarray, prm: np.ndarray, sig_row: np.ndarray, dt_s: float, have_point: bool,
                   phi_s: np.ndarray, y: np.ndarray, prim: np.ndarray, paired: bool) -> None:
    """The tracking part (every period) and, with a point, the prediction-error part for one
    flight; forward Euler over the period, then the projections."""
    p = int(prm[Q_REG + RP_NPAR])
    p0, p1, p2 = sig_row[SIG_NU], sig_row[SIG_NU + 1], sig_row[SIG_NU + 2]
    f = (p1 * p2, p0 * p2, p0 * p1)
    d_w1 = stack_zeros(3)
    d_theta = stack_zeros(PMAX)
    # Tracking part, with s from this estimator's own Ŵ1 (see RateSignals.s).
    gate = 1.0 - sig_row[SIG_SAT] if prm[M_FREEZE] != 0.0 else 1.0
    g1, g2 = prm[M_GAMMA1], prm[M_GAMMA2]
    for j in range(3):
        e = sig_row[SIG_E + j]
        s = sig_row[SIG_ALPHA_E + j] + row[M_W1 + j] * f[j] - sig_row[SIG_NU_D_DOT + j]
        d_w1[j] += gate * g1 * f[j] * e
        d_theta[j] += gate * g2 * e * s
    if have_point:
        # Torque prediction error, normalised gradient in scaled parameters.
        theta_s = stack_zeros(PMAX)
        for j in range(p):
            theta_s[j] = row[Z_THETA + j] / row[Z_SCALE + j]
        eps = stack_zeros(3)
        m2 = 0.0
        for a in range(3):
            acc = 0.0
            for j in range(p):
                acc += phi_s[a, j] * theta_s[j]
                m2 += phi_s[a, j] * phi_s[a, j]
            eps[a] = acc - y[a]
        m2 = prm[M_PE_FLOOR] ** 2 + m2
        k_pe = prm[M_PE_RATE]
        for j in range(p):
            acc = 0.0
            for a in range(3):
                acc += phi_s[a, j] * eps[a]
            d_theta[j] -= k_pe * (acc / m2) * row[Z_SCALE + j]
        # Rate-form prediction error for Ŵ1 (per axis): filtered ν̇, (qr, pr, pq) and τ.
        n_inertia = 6 if prm[Q_REG + RP_PRODUCTS] != 0.0 else 3
        k1, floor1 = prm[M_PE_RATE_W1], prm[M_PE_FLOOR_W1]
        for j in range(3):
            ff = prim[6 + j]
            torque = prim[9 + j]
            if prm[Q_REG + RP_BIAS] != 0.0:
                torque = torque + row[Z_THETA + n_inertia + j] * prim[12]
            eps1 = prim[j] - row[M_W1 + j] * ff - torque / row[Z_THETA + j]
            d_w1[j] += k1 * eps1 * ff / (floor1**2 + ff * ff)
    for j in range(3):
        row[M_W1 + j] = row[M_W1 + j] + dt_s * d_w1[j]
    for j in range(p):
        row[Z_THETA + j] = row[Z_THETA + j] + dt_s * d_theta[j]
    if prm[M_PROJECT] != 0.0:
        for j in range(3):
            x = row[M_W1 + j]
            if -1.0 > x:
                x = -1.0
            if 1.0 < x:
                x = 1.0
            row[M_W1 + j] = x
        ix, iy, iz = row[Z_THETA], row[Z_THETA + 1], row[Z_THETA + 2]
        ok = ix + iy >= iz and iy + iz >= ix and iz + ix >= iy
        for j in range(3):
            v = row[Z_THETA + j]
            ok = ok and row[M_LO + j] <= v <= row[M_HI + j]
        # The exact projection only where a constraint is violated (the check is cheap).
        if not ok:
            project_consistent(row[Z_THETA:Z_THETA + 3], row[M_LO:M_LO + 3], row[M_HI:M_HI + 3], 0.0, paired)


@kernel
def composite_update(state: np.ndarray, params: np.ndarray, sig: np.ndarray, dt_s: float,
                     active: np.ndarray) -> None:
    """One control period for the active flights: the regression and the composite step."""
    phi = stack_zeros((3, PMAX))
    phi_s = stack_zeros((3, PMAX))
    head = stack_zeros((3, PMAX))
    y = stack_zeros(3)
    prim = stack_zeros(N_PRIMITIVES)
    paired = state.shape[0] == 1
    for i in range(state.shape[0]):
        if active[i]:
            point = zoo_point(state[i], params[i], sig[i], dt_s, phi, y, prim, head, phi_s)
            composite_step(state[i], params[i], sig[i], dt_s, point, phi_s, y, prim, paired)


@kernel
def composite_answer(state: np.ndarray, params: np.ndarray, out: np.ndarray) -> None:
    """Its own Ŵ1, the inertia, products and bias where carried."""
    for i in range(state.shape[0]):
        row = state[i]
        zoo_answer_row(row, params[i], out[i], False)
        for j in range(3):
            out[i, ANS_W1 + j] = row[M_W1 + j]


class CompositeEstimator(ZooKernelEstimator):
    """Composite adaptation (tracking + prediction error). Estimates Ŵ1 itself.

    Parameters
    ----------
    gamma1: γ1 of the tracking law for Ŵ1 (SPEC §4.3), s·(rad/s)⁻²·… as in the scenarios.
    gamma2: γ2 of the tracking law for Ŵ2 (kg·m²·s³/rad² per unit of e·s).
    pe_rate_1_s: k_pe, the rate of the normalised prediction-error gradient on θ, 1/s (0: off).
    pe_rate_w1_1_s: k_pe1 for Ŵ1, 1/s; None: same as pe_rate_1_s (0: off).
    pe_floor_nm: ρ, the normaliser's floor in scaled units (N·m): below it the term fades out.
    pe_floor_w1_rad2_s2: ρ1 for Ŵ1, (rad/s)².
    filter_rate_1_s: λ of the filtered torque regression, 1/s.
    tau_motor_s, products, bias: regression options (see :class:`.TorqueRegression`).
    freeze_tracking_when_saturated: skip the tracking part on updates where the mixer clipped.
    project: project Ŵ2 onto consistent inertia in [box_rel[0], box_rel[1]] × initial estimate,
        and Ŵ1 onto [−1, 1].
    box_rel: (low, high) factors of the projection box.
    prior_rel_std, products_prior_rel_std, bias_prior_std_nm: the scaling σ of θ̃ (see
        :class:`.RegressionEstimator`).
    """

    name = "composite"
    KIND = KIND_COMPOSITE
    WIDTH = COMPOSITE_WIDTH
    P_WIDTH = COMPOSITE_P
    reset_kernel = staticmethod(composite_reset)
    update_kernel = staticmethod(composite_update)
    answer_kernel = staticmethod(composite_answer)

    def __init__(
        self,
        gamma1: float = 30.0,
        gamma2: float = 0.1,
        pe_rate_1_s: float = 20.0,
        pe_rate_w1_1_s: float | None = None,
        pe_floor_nm: float = 1e-4,
        pe_floor_w1_rad2_s2: float = 0.05,
        filter_rate_1_s: float = 20.0,
        tau_motor_s: float | None = None,
        products: bool = False,
        bias: bool = False,
        freeze_tracking_when_saturated: bool = True,
        project: bool = True,
        box_rel: tuple[float, float] = (0.2, 5.0),
        prior_rel_std: float = 0.5,
        products_prior_rel_std: float = 0.1,
        bias_prior_std_nm: float = 0.02,
    ) -> None:
        super().__init__(filter_rate_1_s, tau_motor_s, products, bias, prior_rel_std, products_prior_rel_std,
                         bias_prior_std_nm)
        if min(gamma1, gamma2, pe_rate_1_s) < 0 or (pe_rate_w1_1_s is not None and pe_rate_w1_1_s < 0):
            raise ValueError("gains must be ≥ 0")
        if pe_floor_nm <= 0 or pe_floor_w1_rad2_s2 <= 0:
            raise ValueError("normaliser floors must be positive")
        if not 0 < box_rel[0] < 1 < box_rel[1]:
            raise ValueError("box_rel must be (low < 1, high > 1), positive")
        self.gamma1 = float(gamma1)
        self.gamma2 = float(gamma2)
        self.pe_rate_1_s = float(pe_rate_1_s)
        self.pe_rate_w1_1_s = float(pe_rate_1_s if pe_rate_w1_1_s is None else pe_rate_w1_1_s)
        self.pe_floor_nm = float(pe_floor_nm)
        self.pe_floor_w1_rad2_s2 = float(pe_floor_w1_rad2_s2)
        self.freeze_tracking_when_saturated = bool(freeze_tracking_when_saturated)
        self.project = bool(project)
        self.box_rel = (float(box_rel[0]), float(box_rel[1]))
        self.reset((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))

    def own_params(self, row: np.ndarray) -> None:
        row[M_GAMMA1], row[M_GAMMA2] = self.gamma1, self.gamma2
        row[M_PE_RATE], row[M_PE_RATE_W1] = self.pe_rate_1_s, self.pe_rate_w1_1_s
        row[M_PE_FLOOR], row[M_PE_FLOOR_W1] = self.pe_floor_nm, self.pe_floor_w1_rad2_s2
        row[M_FREEZE], row[M_PROJECT] = self.freeze_tracking_when_saturated, self.project
        row[M_BOX_LO], row[M_BOX_HI] = self.box_rel

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        super().reset(w1_0, inertia_0_kg_m2)
        if self.project:
            lo = np.ascontiguousarray(self.state[:, M_LO:M_LO + 3])
            hi = np.ascontiguousarray(self.state[:, M_HI:M_HI + 3])
            if np.any(lo <= 0):
                raise ValueError("lower_kg_m2 must be positive (inertia is positive)")
            if not project_inertia_rows(lo.copy(), lo, hi, 0.0):
                raise ValueError("the consistent-inertia set is empty for these bounds")

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["w1"] = self.w1
        return out
