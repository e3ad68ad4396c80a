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

import numpy as np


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


def _max_scale(base: np.ndarray, delta: np.ndarray, f_min: float, f_max: float) -> np.ndarray:
    """Largest k in [0, 1] with ``f_min <= base + k·delta <= f_max`` for every rotor."""
    with np.errstate(divide="ignore", invalid="ignore"):
        upper = np.where(delta > 0.0, (f_max - base) / delta, np.inf)
        lower = np.where(delta < 0.0, (f_min - base) / delta, np.inf)
    k = np.minimum(upper, lower).min(axis=-1)
    return np.minimum(np.maximum(k, 0.0), 1.0)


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

    @property
    def limited(self) -> bool:
        return self.f_max_n is not None

    def thrusts_for(self, wrench: np.ndarray) -> np.ndarray:
        """Unconstrained ``f = M⁻¹·w`` for wrenches (N, 4)."""
        return np.asarray(wrench, dtype=float) @ self.inverse.T

    def wrench_of(self, thrust_n: np.ndarray) -> np.ndarray:
        """``w = M·f`` for thrusts (N, 4)."""
        return np.asarray(thrust_n, dtype=float) @ self.matrix.T

    def mix(self, wrench: np.ndarray) -> MixResult:
        """Rotor thrusts for requested wrenches (N, 4), applying the saturation policy."""
        wrench = np.atleast_2d(np.asarray(wrench, dtype=float))
        n = wrench.shape[0]
        if not self.limited:
            thrust = self.thrusts_for(wrench)
            ones, no = np.ones(n), np.zeros(n, dtype=bool)
            return MixResult(thrust, self.wrench_of(thrust), no, ones, ones.copy(), no.copy())
        f_min, f_max = self.f_min_n, self.f_max_n
        u = wrench[:, 0]
        u_clipped = np.minimum(np.maximum(u, 4.0 * f_min), 4.0 * f_max)
        base = u_clipped[:, None] * self.inverse[:, 0]
        d_rp = wrench[:, 1:2] * self.inverse[:, 1] + wrench[:, 2:3] * self.inverse[:, 2]
        k_rp = _max_scale(base, d_rp, f_min, f_max)
        base = base + k_rp[:, None] * d_rp
        d_yaw = wrench[:, 3:4] * self.inverse[:, 3]
        k_yaw = _max_scale(base, d_yaw, f_min, f_max)
        # The clip only removes rounding: base + k·delta is inside the box by construction.
        thrust = np.minimum(np.maximum(base + k_yaw[:, None] * d_yaw, f_min), f_max)
        collective_clipped = u_clipped != u
        saturated = collective_clipped | (k_rp < 1.0) | (k_yaw < 1.0)
        return MixResult(thrust, self.wrench_of(thrust), collective_clipped, k_rp, k_yaw, saturated)
