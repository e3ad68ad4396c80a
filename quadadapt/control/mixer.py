"""Control allocation: paper eq. (6), derived from rotor geometry, with a saturation policy.

Wrench vector, body frame: ``w = [u, tau_p, tau_q, tau_r]`` (N, N·m, N·m, N·m).
Rotor thrusts ``f = [f1, f2, f3, f4]`` (N), each along body +z at its rotor site.
Rotor i at ``r_i = (x_i, y_i, 0)`` with spin sign ``s_i`` contributes
``u += f_i``, ``tau += r_i × (0, 0, f_i) + s_i·c·f_i·z``, so its column of (6) is
``[1, y_i, -x_i, s_i·c]``. The matrix is derived here, never typed in.

All functions take a leading batch axis: wrenches ``(N, 4)``, thrusts ``(N, 4)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from quadadapt.control.xp import ARRAY


def rotor_layout(arm_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotor positions (4, 3) in body axes (m) and spin signs (4,) of SPEC §2's X layout.

    Rotor 1 (−a, +a), 2 (−a, −a), 3 (+a, −a), 4 (+a, +a), a = l·√2/2; rotors 1 and 3 have
    spin sign +1 (reaction torque +c·f about body z), 2 and 4 have −1.
    """
    a = arm_length_m * np.sqrt(2.0) / 2.0
    positions_b = np.array([[-a, a, 0.0], [-a, -a, 0.0], [a, -a, 0.0], [a, a, 0.0]])
    spins = np.array([1.0, -1.0, 1.0, -1.0])
    return positions_b, spins


def allocation_matrix(positions_b: np.ndarray, spins: np.ndarray, yaw_coeff_m: float) -> np.ndarray:
    """The 4×4 matrix M with ``w = M·f`` (rows u, τp, τq, τr), from geometry and spin signs."""
    positions_b = np.asarray(positions_b, dtype=float)
    columns = []
    for r_b, s in zip(positions_b, spins):
        torque = np.cross(r_b, [0.0, 0.0, 1.0]) + np.array([0.0, 0.0, s * yaw_coeff_m])
        columns.append(np.concatenate([[1.0], torque]))
    return np.array(columns).T


@dataclass(frozen=True)
class MixResult:
    """What the mixer produced for a batch of requested wrenches.

    thrust_n: (N, 4) rotor thrusts sent to the rotors.
    wrench_achieved: (N, 4) the wrench those thrusts realise, ``M·thrust_n``.
    collective_clipped: (N,) the requested u lay outside ``[4·f_min, 4·f_max]``.
    roll_pitch_scale: (N,) factor in [0, 1] applied to (τp, τq); 1 = untouched.
    yaw_scale: (N,) factor in [0, 1] applied to τr; 1 = untouched.
    saturated: (N,) any of the above clipped anything.
    """

    thrust_n: np.ndarray
    wrench_achieved: np.ndarray
    collective_clipped: np.ndarray
    roll_pitch_scale: np.ndarray
    yaw_scale: np.ndarray
    saturated: np.ndarray


class MixComponents(NamedTuple):
    """The saturation policy's answer, component-wise (floats for one flight, (N,) arrays for
    N): rotor thrusts (4 components, N), the roll/pitch and yaw scale factors, whether the
    collective was clipped, and whether anything was."""

    thrust_n: tuple[Any, Any, Any, Any]
    roll_pitch_scale: Any
    yaw_scale: Any
    collective_clipped: Any
    saturated: Any


class Mixer:
    """Allocation matrix (6), its inverse, and a prioritised saturation policy.

    With limits, collective thrust comes first (clipped to what four rotors can give), then roll
    and pitch torque (scaled down together, so the torque direction is kept), then yaw torque
    (scaled down with what is left). Without limits (``f_max_n=None``) thrusts of either sign
    are returned exactly.
    """

    def __init__(
        self,
        positions_b: np.ndarray,
        spins: np.ndarray,
        yaw_coeff_m: float,
        f_min_n: float | None = None,
        f_max_n: float | None = None,
    ) -> None:
        self.matrix = allocation_matrix(positions_b, spins, yaw_coeff_m)
        self.inverse = np.linalg.inv(self.matrix)
        if (f_min_n is None) != (f_max_n is None):
            raise ValueError("mixer: give both f_min_n and f_max_n, or neither")
        if f_max_n is not None and not f_max_n > f_min_n:
            raise ValueError(f"mixer: f_max_n must exceed f_min_n, got {f_min_n} .. {f_max_n}")
        self.f_min_n = f_min_n
        self.f_max_n = f_max_n
        # Plain floats for the component-wise policy (no numpy scalars on the hot path).
        self._inverse_columns = [[float(x) for x in self.inverse[:, j]] for j in range(4)]
        self.matrix_rows = [[float(x) for x in row] for row in self.matrix]

    @property
    def limited(self) -> bool:
        return self.f_max_n is not None

    def thrusts_for(self, wrench: np.ndarray) -> np.ndarray:
        """Unconstrained ``f = M⁻¹·w`` for wrenches (N, 4)."""
        return np.asarray(wrench, dtype=float) @ self.inverse.T

    def wrench_of(self, thrust_n: np.ndarray) -> np.ndarray:
        """``w = M·f`` for thrusts (N, 4)."""
        return np.asarray(thrust_n, dtype=float) @ self.matrix.T

    def mix_components(self, xp, u: Any, tau_p: Any, tau_q: Any, tau_r: Any) -> MixComponents:
        """The policy on component-wise requests (``xp``: :mod:`quadadapt.control.xp` namespace):
        collective first, then roll and pitch scaled together, then yaw with what is left."""
        # Written out per rotor (i = 0..3): comprehensions cost more than the arithmetic on floats.
        (a0, a1, a2, a3), (b0, b1, b2, b3), (e0, e1, e2, e3), (g0, g1, g2, g3) = self._inverse_columns
        if not self.limited:
            thrust = (a0 * u + b0 * tau_p + e0 * tau_q + g0 * tau_r, a1 * u + b1 * tau_p + e1 * tau_q + g1 * tau_r,
                      a2 * u + b2 * tau_p + e2 * tau_q + g2 * tau_r, a3 * u + b3 * tau_p + e3 * tau_q + g3 * tau_r)
            no = xp.logical_and(False, u == u)  # False, in the kind of u
            return MixComponents(thrust, 1.0, 1.0, no, no)
        f_min, f_max = self.f_min_n, self.f_max_n
        u_c = xp.clip(u, 4.0 * f_min, 4.0 * f_max)
        base = (u_c * a0, u_c * a1, u_c * a2, u_c * a3)
        d_rp = (tau_p * b0 + tau_q * e0, tau_p * b1 + tau_q * e1, tau_p * b2 + tau_q * e2, tau_p * b3 + tau_q * e3)
        k_rp = xp.max_scale(base, d_rp, f_min, f_max)
        base = (base[0] + k_rp * d_rp[0], base[1] + k_rp * d_rp[1], base[2] + k_rp * d_rp[2], base[3] + k_rp * d_rp[3])
        d_yaw = (tau_r * g0, tau_r * g1, tau_r * g2, tau_r * g3)
        k_yaw = xp.max_scale(base, d_yaw, f_min, f_max)
        # The clip only removes rounding: base + k·delta is inside the box by construction.
        clip = xp.clip
        thrust = (clip(base[0] + k_yaw * d_yaw[0], f_min, f_max), clip(base[1] + k_yaw * d_yaw[1], f_min, f_max),
                  clip(base[2] + k_yaw * d_yaw[2], f_min, f_max), clip(base[3] + k_yaw * d_yaw[3], f_min, f_max))
        clipped = u_c != u
        saturated = xp.logical_or(clipped, xp.logical_or(k_rp < 1.0, k_yaw < 1.0))
        return MixComponents(thrust, k_rp, k_yaw, clipped, saturated)

    def torque_components(self, thrust_n) -> tuple[Any, Any, Any]:
        """Body torque (τp, τq, τr) of four rotor thrusts, rows 2–4 of ``M·f``, component-wise."""
        _, (p0, p1, p2, p3), (q0, q1, q2, q3), (r0, r1, r2, r3) = self.matrix_rows
        f0, f1, f2, f3 = thrust_n
        return (p0 * f0 + p1 * f1 + p2 * f2 + p3 * f3, q0 * f0 + q1 * f1 + q2 * f2 + q3 * f3,
                r0 * f0 + r1 * f1 + r2 * f2 + r3 * f3)

    def mix(self, wrench: np.ndarray) -> MixResult:
        """Rotor thrusts for requested wrenches (N, 4), applying the saturation policy."""
        wrench = np.atleast_2d(np.asarray(wrench, dtype=float))
        n = wrench.shape[0]
        out = self.mix_components(ARRAY, wrench[:, 0], wrench[:, 1], wrench[:, 2], wrench[:, 3])
        thrust = np.stack(out.thrust_n, axis=1)

        def full(x, dtype=float):
            return np.broadcast_to(np.asarray(x, dtype=dtype), (n,)).copy()

        return MixResult(thrust, self.wrench_of(thrust), full(out.collective_clipped, bool), full(out.roll_pitch_scale),
                         full(out.yaw_scale), full(out.saturated, bool))
