"""The paper's adaptation law (Theorem 3.1, (26)), corrected, as an estimator.

    dŴ1/dt = γ1 · f(ν2) ⊙ e
    dŴ2/dt = γ2 · e ⊙ (α·e + Ŵ1 ⊙ f(ν2) − N2d)

elementwise, with e = ν2 − ν2d and f = (q·r, p·r, p·q). Ŵ2 estimates diag(Ix, Iy, Iz) (it *is*
the inertia estimate) and Ŵ1 the ratios W1 = ((Iy−Iz)/Ix, (Iz−Ix)/Iy, (Ix−Iy)/Iz). The printed
paper has N2d = diag(ν2d); the Lyapunov proof only closes with N2d = diag(ν̇2d) (``law:
corrected``, the default; ``printed`` is kept so a user can see the difference). With the
Lyapunov function (28),

    V = ½|e|² + Σ (ŵ1ᵢ − w1ᵢ)²/(2γ1) + Σ (ŵ2ᵢ − Iᵢ)²/(2γ2·Iᵢ),

the corrected law gives dV/dt = −α|e|² along the ideal closed loop (tested term by term).

Choices beyond the paper (SPEC §4.3): projection onto a box (Ŵ2 within bounds, |Ŵ1| ≤ bound),
on by default; no adaptation in an update whose torque the rotors could not deliver
(``pause_on_saturation``); ``adapt=False`` freezes the estimates (the fixed baselines).
Component-wise (floats or (N,) arrays); imports neither MuJoCo, YAML nor Rerun.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from quadadapt.control.xp import FLOAT
from quadadapt.estimators.base import Estimator, RateSignals, Vec3
from quadadapt.estimators.robust import dead_zone_gate, e_modification, project_inertia, sigma_modification

LAWS = ("corrected", "printed")


@dataclass(frozen=True)
class PaperLawParams:
    """γ1, γ2 (floats or (N,) arrays), the law's form, and the choices beyond the paper.

    projection: clip Ŵ2 to [inertia_min, inertia_max] (kg·m², per axis) and Ŵ1 to
    [−w1_bound, w1_bound]. pause_on_saturation: skip an update whose torque was clipped.
    """

    gamma1: Any
    gamma2: Any
    law: str = "corrected"
    adapt: bool = True
    projection: bool = True
    inertia_min_kg_m2: Vec3 = (1e-4, 1e-4, 1e-4)
    inertia_max_kg_m2: Vec3 = (1.0, 1.0, 1.0)
    w1_bound: Any = 1.0
    pause_on_saturation: bool = True
    # Robust modifications (off by default: the paper's law as printed, corrected):
    sigma_1_s: float = 0.0  # σ-modification: leakage towards the starting estimates, 1/s
    e_mod_gain: float = 0.0  # e-modification: leakage scaled by |e| (s/rad)
    dead_zone_rad_s: float = 0.0  # no adaptation while |e| is inside this band
    consistent_projection: bool = False  # project Ŵ2 onto physically consistent inertia (triangle inequalities)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"law: must be one of {LAWS}, got {self.law!r}")

    @property
    def robust(self) -> bool:
        return bool(self.sigma_1_s or self.e_mod_gain or self.dead_zone_rad_s)


def paper_rates(params: PaperLawParams, e: Vec3, f: Vec3, alpha_e: Vec3, w1_hat: Vec3, nu_d: Vec3,
                nu_d_dot: Vec3) -> tuple[Vec3, Vec3]:
    """(dŴ1/dt, dŴ2/dt) of (26), component-wise: ``γ1·f⊙e`` and ``γ2·e⊙(α·e + Ŵ1⊙f − N2d)``."""
    n2d = nu_d_dot if params.law == "corrected" else nu_d
    g1, g2 = params.gamma1, params.gamma2
    dw1 = (g1 * f[0] * e[0], g1 * f[1] * e[1], g1 * f[2] * e[2])
    dw2 = (g2 * e[0] * (alpha_e[0] + w1_hat[0] * f[0] - n2d[0]), g2 * e[1] * (alpha_e[1] + w1_hat[1] * f[1] - n2d[1]),
           g2 * e[2] * (alpha_e[2] + w1_hat[2] * f[2] - n2d[2]))
    return dw1, dw2


class PaperLaw(Estimator):
    """Theorem 3.1's gradient law, for one flight (``xp`` = FLOAT) or N (ARRAY)."""

    name = "paper"

    def __init__(self, params: PaperLawParams, xp=FLOAT, name: str = "paper") -> None:
        self.params, self.xp, self.name = params, xp, name
        self.adapting: Any = params.adapt
        self._w1: Vec3 = (0.0, 0.0, 0.0)
        self._w2: Vec3 = (0.0, 0.0, 0.0)

    def reset(self, w1_0: Vec3, inertia_0_kg_m2: Vec3) -> None:
        self._w1, self._w2 = tuple(w1_0), tuple(inertia_0_kg_m2)
        self._w1_star, self._w2_star = self._w1, self._w2  # where σ/e-modification leak towards

    @property
    def w1(self) -> Vec3:
        return self._w1

    @property
    def inertia_kg_m2(self) -> Vec3:
        return self._w2

    def update(self, sig: RateSignals, dt_s: float) -> None:
        prm, xp = self.params, self.xp
        if not prm.adapt:
            self.adapting = xp.logical_and(False, sig.saturated)  # False, in the kind of the signals
            return
        adapting = xp.logical_not(sig.saturated) if prm.pause_on_saturation else xp.logical_or(True, sig.saturated)
        self.adapting = adapting
        if xp is FLOAT and not adapting:
            return
        p, q, r = sig.nu_rad_s
        f = (q * r, p * r, p * q)
        w1, w2 = self._w1, self._w2
        dw1, dw2 = paper_rates(prm, sig.e_rad_s, f, sig.alpha_e, w1, sig.nu_d_rad_s, sig.nu_d_dot_rad_s2)
        if prm.robust:
            dw1, dw2 = self._robust_rates(sig.e_rad_s, w1, w2, dw1, dw2)
        # Floats only get here when adapting; arrays gate each flight by its own flag.
        k = dt_s if xp is FLOAT else adapting * dt_s
        new_w2 = (w2[0] + k * dw2[0], w2[1] + k * dw2[1], w2[2] + k * dw2[2])
        new_w1 = (w1[0] + k * dw1[0], w1[1] + k * dw1[1], w1[2] + k * dw1[2])
        if prm.projection:
            b, lo, hi, clip = prm.w1_bound, prm.inertia_min_kg_m2, prm.inertia_max_kg_m2, xp.clip
            new_w1 = (clip(new_w1[0], -b, b), clip(new_w1[1], -b, b), clip(new_w1[2], -b, b))
            new_w2 = (clip(new_w2[0], lo[0], hi[0]), clip(new_w2[1], lo[1], hi[1]), clip(new_w2[2], lo[2], hi[2]))
            if prm.consistent_projection:
                new_w2 = project_inertia(*new_w2, lower_kg_m2=lo, upper_kg_m2=hi)
        self._w1, self._w2 = new_w1, new_w2

    def _robust_rates(self, e: Vec3, w1: Vec3, w2: Vec3, dw1: Vec3, dw2: Vec3) -> tuple[Vec3, Vec3]:
        """σ-modification, e-modification and the dead-zone (Ioannou & Sun 1996, §8.4) on the
        rates of (26); see :mod:`quadadapt.estimators.robust`."""
        prm = self.params
        e_norm = self.xp.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        new = []
        for rates, theta, star in ((dw1, w1, self._w1_star), (dw2, w2, self._w2_star)):
            out = []
            for i in range(3):
                r = rates[i]
                if prm.sigma_1_s:
                    r = sigma_modification(r, theta[i], star[i], prm.sigma_1_s)
                if prm.e_mod_gain:
                    r = e_modification(r, theta[i], star[i], e_norm, prm.e_mod_gain)
                if prm.dead_zone_rad_s:
                    r = r * dead_zone_gate(e_norm, prm.dead_zone_rad_s)
                out.append(r)
            new.append(tuple(out))
        return new[0], new[1]

    # ------------------------------------------------------------------ logging
    LOG_COLUMNS = {"lyapunov_v": 1}

    def log_values(self, e: Vec3, w1_used: Vec3, w2_used: Vec3, true_w1: Vec3, true_diag_kg_m2: Vec3) -> dict[str, Any]:
        """The Lyapunov function (28) of the estimates the law used with rate error ``e``,
        against the truth (component-wise)."""
        g1, g2 = self.params.gamma1, self.params.gamma2
        v = 0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
        for i in range(3):
            d1, d2 = w1_used[i] - true_w1[i], w2_used[i] - true_diag_kg_m2[i]
            v = v + d1 * d1 / (2 * g1) + d2 * d2 / (2 * g2 * true_diag_kg_m2[i])
        return {"lyapunov_v": v}
