"""Concurrent learning: gradient adaptation on current and recorded regression data.

Chowdhary & Johnson 2010 (CDC, "Concurrent learning for convergence in adaptive control without
persistency of excitation") and 2011 (ACC, "A singular value maximizing data recording algorithm
for concurrent learning"). The recorded data make the parameter error converge exponentially as
soon as the stack spans the parameter space, with no need for persistent excitation afterwards.

Regression: the filtered torque regression Φ·θ = y of :mod:`.regression` (filter form), scaled
parameters θ̃ = θ/σ, Φ̃ = Φ·diag(σ). A stack holds S points (Φ̃_j, y_j). Update, once per control
period (normalised gradient, Ioannou & Sun 1996 §4.3.4, so that dt·k < 2 is stable):

    ε  = Φ̃·θ̃ − y,   ε_j = Φ̃_j·θ̃ − y_j
    dθ̃/dt = −k · (Φ̃ᵀε + Σ_j Φ̃_jᵀε_j) / (ρ² + |Φ̃|²_F + Σ_j |Φ̃_j|²_F)

Recording (singular value maximisation): every ``record_interval_s`` the current point is a
candidate. While the stack has free slots a candidate with |Φ̃|_F > ρ is added; when full, the
candidate replaces the slot whose replacement gives the largest λ_min(Σ_j Φ̃_jᵀΦ̃_j), and only if
that exceeds the stack's current λ_min (the information matrix's smallest eigenvalue never falls).
Exponential convergence rate ≈ k·λ_min/trace of the normalised information.

Caveat: a recorded point is a valid equation only while θ is constant; after a parameter change
the stack must be cleared (:meth:`ConcurrentLearningEstimator.clear_stack`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import RateSignals, from_rows
from .regression import RegressionEstimator, RegressionPoint, eigvalsh_rows, make_regression


class ConcurrentLearningEstimator(RegressionEstimator):
    """Concurrent learning with a singular-value-maximising data stack.

    Parameters
    ----------
    rate_1_s: k, the normalised gradient's rate, 1/s (dt·k < 2 for stability).
    stack_size: S, the number of recorded regression points (each 3 rows).
    record_interval_s: time between recording candidates, s.
    floor_nm: ρ, normaliser floor and minimum |Φ̃|_F of a recorded point, N·m (scaled units).
    filter_rate_1_s: λ of the filtered torque regression, 1/s.
    tau_motor_s, products, bias: regression options (see :class:`.TorqueRegression`).
    prior_rel_std, products_prior_rel_std, bias_prior_std_nm: the scaling σ (see
        :class:`.RegressionEstimator`).
    """

    name = "concurrent"

    def __init__(
        self,
        rate_1_s: float = 50.0,
        stack_size: int = 20,
        record_interval_s: float = 0.05,
        floor_nm: float = 1e-4,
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
        if rate_1_s < 0 or int(stack_size) < 1 or record_interval_s <= 0 or floor_nm <= 0:
            raise ValueError("rate_1_s ≥ 0, stack_size ≥ 1, record_interval_s > 0 and floor_nm > 0 needed")
        self.rate_1_s = float(rate_1_s)
        self.stack_size = int(stack_size)
        self.record_interval_s = float(record_interval_s)
        self.floor_nm = float(floor_nm)

    def _reset_state(self, n: int) -> None:
        p = self.layout.n
        self._stack_phi = np.zeros((n, self.stack_size, 3, p))
        self._stack_y = np.zeros((n, self.stack_size, 3))
        self._filled = np.zeros(n, dtype=int)
        self._since_record_s = np.inf  # record the first usable point at once
        self.n_replacements = 0

    def clear_stack(self) -> None:
        """Forget the recorded data (after a known change of the vehicle)."""
        self._reset_state(self._theta.shape[0])

    def _info(self, phi: np.ndarray) -> np.ndarray:
        """Σ over the stack axis of Φ̃ᵀΦ̃: (..., S, 3, p) → (..., p, p)."""
        return np.einsum("...saj,...sak->...jk", phi, phi)

    def _record(self, phi_s: np.ndarray, y: np.ndarray) -> None:
        n, size = self._filled.shape[0], self.stack_size
        norm = np.sqrt(np.einsum("naj,naj->n", phi_s, phi_s))
        usable = norm > self.floor_nm
        rows = np.arange(n)
        # Free slots first.
        add = usable & (self._filled < size)
        if np.any(add):
            slot = np.minimum(self._filled, size - 1)
            self._stack_phi[rows[add], slot[add]] = phi_s[add]
            self._stack_y[rows[add], slot[add]] = y[add]
            self._filled = self._filled + add
        full = usable & ~add & (self._filled >= size)
        if not np.any(full):
            return
        info = self._info(self._stack_phi)  # (n, p, p)
        lam_now = eigvalsh_rows(info)[:, 0]
        cand_info = self._info(phi_s[:, None])  # (n, p, p)
        slot_info = np.einsum("nsaj,nsak->nsjk", self._stack_phi, self._stack_phi)
        trial = info[:, None] - slot_info + cand_info[:, None]  # (n, S, p, p)
        lam_trial = eigvalsh_rows(trial)[:, :, 0]
        best = np.argmax(lam_trial, axis=1)
        better = full & (lam_trial[rows, best] > lam_now)
        if np.any(better):
            self._stack_phi[rows[better], best[better]] = phi_s[better]
            self._stack_y[rows[better], best[better]] = y[better]
            self.n_replacements += int(better.sum())

    def _step(self, sig: RateSignals, nu: np.ndarray, point: RegressionPoint | None, dt_s: float) -> None:
        if point is None:
            return
        phi_s = self.scaled(point)
        self._since_record_s += dt_s
        if self._since_record_s >= self.record_interval_s - 1e-12:
            self._record(phi_s, point.y)
            self._since_record_s = 0.0
        theta_s = self._theta / self._scale
        eps = np.einsum("naj,nj->na", phi_s, theta_s) - point.y
        eps_j = np.einsum("nsaj,nj->nsa", self._stack_phi, theta_s) - self._stack_y
        grad = np.einsum("naj,na->nj", phi_s, eps) + np.einsum("nsaj,nsa->nj", self._stack_phi, eps_j)
        m2 = (
            self.floor_nm**2
            + np.einsum("naj,naj->n", phi_s, phi_s)
            + np.einsum("nsaj,nsaj->n", self._stack_phi, self._stack_phi)
        )
        theta_s = theta_s - dt_s * self.rate_1_s * grad / m2[:, None]
        self._theta = theta_s * self._scale

    def stack_min_eig(self) -> Any:
        """λ_min of the stack's information Σ Φ̃_jᵀΦ̃_j (scaled units, N²·m²), per flight."""
        lam = eigvalsh_rows(self._info(self._stack_phi))[:, 0]
        return from_rows(lam[:, None], self._like)[0]

    def diagnostics(self) -> dict[str, Any]:
        out = super().diagnostics()
        out["stack_min_eig"] = self.stack_min_eig()
        out["stack_replacements"] = self.n_replacements
        return out
