"""The trust gate of certainty equivalence: what inertia the control law uses when an estimator
other than the paper's law holds the control role.

Certainty equivalence hands the law whatever the estimator says. An estimate from the first few
regression windows can be far off (the instrumental-variable forms especially: a near-singular
cross-covariance early in a flight gave −4·10²⁰ kg·m² on one benchmark flight, and the loop
diverged in 0.1-0.2 s). The gate passes an estimate to the law only once it is *trusted*, and
otherwise holds the last trusted one (at the start: the controller's initial estimate, the same
prior the paper's law starts from):

    trusted ⇔ every axis i:  lo_i ≤ Î_i ≤ hi_i  (the paper's law's projection box: controller.projection's
                              inertia_min_scale / inertia_max_scale × the nominal inertia)
              and the triangle inequalities hold (Îx + Îy ≥ Îz, …: a physical body)
              and, where the estimator gives a 95 % interval c_i:  c_i ≤ ci95_rel_max · Î_i

all axes together (W1 and the inertia are passed as one answer, so that W1 stays the one the
estimator derived from the same inertia). An estimator without intervals (DREM, concurrent
learning, composite adaptation) is gated by the box and the triangle inequalities only. A
non-finite estimate is not the gate's business: the loop ends the flight on it as before.

Stage form (:mod:`quadadapt.jit`): :func:`gate_update` over (N, ·) rows, called by the Python
loop (:mod:`quadadapt.sim.loop`) and by the compiled period update alike.

State row (N, G_WIDTH): G_W1 0:3 and G_INERTIA 3:6, the last trusted answer (kg·m²); G_OPEN_T 6,
the time of the first trusted update (NaN: never); G_HELD 7, updates on which the law got a held
answer. Parameter row (N, GP_WIDTH): GP_LO 0:3, GP_HI 3:6 (kg·m²), GP_CI_REL 6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import ANS_CI95, ANS_INERTIA, ANS_W1
from quadadapt.jit import kernel

G_W1, G_INERTIA, G_OPEN_T, G_HELD, G_WIDTH = 0, 3, 6, 7, 8
GP_LO, GP_HI, GP_CI_REL, GP_WIDTH = 0, 3, 6, 7


@dataclass(frozen=True)
class TrustGateParams:
    """The gate's options (controller.trust_gate): ``enabled``; ``ci95_rel_max``, the widest 95 %
    interval, relative to the estimate, that the law takes (0.1: ±10 %)."""

    enabled: bool = True
    ci95_rel_max: float = 0.1


@kernel
def gate_update(gst: np.ndarray, gprm: np.ndarray, t: np.ndarray, ans: np.ndarray, w1: np.ndarray, w2: np.ndarray,
                active: np.ndarray) -> None:
    """For every active flight i: the estimator's answer ``ans[i]`` (W1, inertia, 95 % interval)
    when trusted (it becomes the held one), else the held answer, into ``w1[i]``, ``w2[i]``."""
    for i in range(ans.shape[0]):
        if not active[i]:
            continue
        ix, iy, iz = ans[i, ANS_INERTIA], ans[i, ANS_INERTIA + 1], ans[i, ANS_INERTIA + 2]
        ok = ix + iy >= iz and iy + iz >= ix and iz + ix >= iy
        rel = gprm[i, GP_CI_REL]
        for a in range(3):
            v = ans[i, ANS_INERTIA + a]
            ok = ok and gprm[i, GP_LO + a] <= v <= gprm[i, GP_HI + a]
            c = ans[i, ANS_CI95 + a]
            if not math.isnan(c):
                ok = ok and c <= rel * v
        if ok:
            if math.isnan(gst[i, G_OPEN_T]):
                gst[i, G_OPEN_T] = t[i]
            for a in range(3):
                gst[i, G_W1 + a] = ans[i, ANS_W1 + a]
                gst[i, G_INERTIA + a] = ans[i, ANS_INERTIA + a]
        else:
            gst[i, G_HELD] += 1.0
        for a in range(3):
            w1[i, a] = gst[i, G_W1 + a]
            w2[i, a] = gst[i, G_INERTIA + a]


class TrustGate:
    """The gate's arrays for N flights, reset to the controller's initial estimates."""

    def __init__(self, n: int, params: TrustGateParams, w1_0: np.ndarray, inertia_0_kg_m2: np.ndarray,
                 lower_kg_m2: np.ndarray, upper_kg_m2: np.ndarray) -> None:
        """(N, 3) rows (or one row for all): the starting answer (W1, inertia) and the box."""
        self.state = np.zeros((n, G_WIDTH))
        self.state[:, G_W1:G_W1 + 3] = np.broadcast_to(np.asarray(w1_0, dtype=float), (n, 3))
        self.state[:, G_INERTIA:G_INERTIA + 3] = np.broadcast_to(np.asarray(inertia_0_kg_m2, dtype=float), (n, 3))
        self.state[:, G_OPEN_T] = np.nan
        self.params = np.zeros((n, GP_WIDTH))
        self.params[:, GP_LO:GP_LO + 3] = np.broadcast_to(np.asarray(lower_kg_m2, dtype=float), (n, 3))
        self.params[:, GP_HI:GP_HI + 3] = np.broadcast_to(np.asarray(upper_kg_m2, dtype=float), (n, 3))
        self.params[:, GP_CI_REL] = params.ci95_rel_max
        self._t = np.zeros(n)
        self._all = np.ones(n, dtype=bool)

    def apply(self, t: float, ans: np.ndarray, active: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(W1, inertia) (N, 3) for the law at ``t`` from the estimator's answer rows ``ans``."""
        n = self.state.shape[0]
        self._t[:] = t
        w1, w2 = np.empty((n, 3)), np.empty((n, 3))
        gate_update(self.state, self.params, self._t, ans, w1, w2, self._all if active is None else active)
        return w1, w2

    def summary(self, j: int = 0) -> dict[str, Any]:
        """Flight j: when the law first took the estimator's answer (s; None: never) and on how
        many updates it flew a held one."""
        t = float(self.state[j, G_OPEN_T])
        return {"first_trusted_s": None if math.isnan(t) else t, "held_updates": int(self.state[j, G_HELD])}
