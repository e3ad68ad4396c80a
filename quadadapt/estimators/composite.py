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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import RateSignals, Vec3, as_rows, from_rows
from .regression import RegressionEstimator, RegressionPoint, make_regression
from .robust import project_inertia


class CompositeEstimator(RegressionEstimator):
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
        super().__init__(
            make_regression("filter", filter_rate_1_s, 1.0, tau_motor_s, products, bias),
            prior_rel_std=prior_rel_std,
            products_prior_rel_std=products_prior_rel_std,
            bias_prior_std_nm=bias_prior_std_nm,
        )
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

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        super().reset(w1_0, inertia_0_kg_m2)
        self._w1 = as_rows(w1_0) * np.ones((self._theta.shape[0], 1))
        i0 = self._theta0[:, :3]
        self._box = (self.box_rel[0] * i0, self.box_rel[1] * i0)

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        n = nu.shape[0]
        lay = self.layout
        f = np.column_stack([nu[:, 1] * nu[:, 2], nu[:, 0] * nu[:, 2], nu[:, 0] * nu[:, 1]])
        d_w1 = np.zeros((n, 3))
        d_theta = np.zeros((n, lay.n))
        # Tracking part, with s from this estimator's own Ŵ1 (see RateSignals.s).
        e = as_rows(sig.e_rad_s)
        s = as_rows(sig.alpha_e) + self._w1 * f - as_rows(sig.nu_d_dot_rad_s2)
        gate = np.ones(n)
        if self.freeze_tracking_when_saturated:
            gate = 1.0 - np.broadcast_to(np.asarray(sig.saturated, dtype=float), (n,))
        d_w1 += gate[:, None] * self.gamma1 * f * e
        d_theta[:, :3] += gate[:, None] * self.gamma2 * e * s
        if point is not None:
            # Torque prediction error, normalised gradient in scaled parameters.
            phi_s = self.scaled(point)
            theta_s = self._theta / self._scale
            eps = np.einsum("naj,nj->na", phi_s, theta_s) - point.y
            m2 = self.pe_floor_nm**2 + np.einsum("naj,naj->n", phi_s, phi_s)
            grad_s = np.einsum("naj,na->nj", phi_s, eps) / m2[:, None]
            d_theta -= self.pe_rate_1_s * grad_s * self._scale
            # Rate-form prediction error for Ŵ1 (per axis).
            prim = point.prim
            a = prim[:, 0:3]
            ff = prim[:, [6, 7, 8]]  # filtered (qr, pr, pq)
            torque = prim[:, 9:12]
            if lay.bias:
                torque = torque + self._theta[:, lay.n_inertia:] * prim[:, 12:13]
            eps1 = a - self._w1 * ff - torque / self._theta[:, :3]
            d_w1 += self.pe_rate_w1_1_s * eps1 * ff / (self.pe_floor_w1_rad2_s2**2 + ff * ff)
        self._w1 = self._w1 + dt_s * d_w1
        self._theta = self._theta + dt_s * d_theta
        if self.project:
            self._w1 = np.clip(self._w1, -1.0, 1.0)
            self._theta[:, :3] = self._project(self._theta[:, :3])

    def _project(self, inertia: np.ndarray) -> np.ndarray:
        """Consistent inertia in the box; the exact projection only runs when a constraint is
        violated (checking is a few array operations, the projection ~1 ms)."""
        lo, hi = self._box
        ix, iy, iz = inertia[:, 0], inertia[:, 1], inertia[:, 2]
        ok = np.all((inertia >= lo) & (inertia <= hi), axis=1)
        ok &= (ix + iy >= iz) & (iy + iz >= ix) & (iz + ix >= iy)
        if np.all(ok):
            return inertia
        proj = project_inertia(
            ix, iy, iz,
            lower_kg_m2=tuple(lo[:, j] for j in range(3)),
            upper_kg_m2=tuple(hi[:, j] for j in range(3)),
        )
        return np.column_stack(proj)

    @property
    def w1(self) -> Vec3:
        return from_rows(self._w1.copy(), self._like)

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["w1"] = self.w1
        return out
