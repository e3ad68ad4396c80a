"""The same controller as :mod:`quadadapt.controller`, for one vehicle, in plain Python floats.

Why a second implementation: a single flight updates its controller once per control period in
``mjcb_control``, and numpy costs about a microsecond per operation on (1, 3) arrays, so the
batched code spends ~250 µs per update on overhead; in floats the same update costs a few tens of
µs. The batched module stays the reference (and what sweeps run); a test flies both along the
same flight and requires the same numbers to 1e-10. Every formula here mirrors one there; change
both together.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from .controller import ControllerGains, ControlOutput, SecondOrderFilter, euler_zyx_from_quat, j2, wrap_angle
from .mixer import Mixer, MixResult


def _max_scale(base: list[float], delta: list[float], f_min: float, f_max: float) -> float:
    k = math.inf
    for b, d in zip(base, delta):
        if d > 0.0:
            k = min(k, (f_max - b) / d)
        elif d < 0.0:
            k = min(k, (f_min - b) / d)
    return min(max(k, 0.0), 1.0)


class ScalarStep(NamedTuple):
    """One update, in floats (what :class:`ControlOutput` holds, for N = 1)."""

    thrust_n: list[float]
    k_rp: float
    k_yaw: float
    collective_clipped: bool
    saturated: bool
    u_n: float
    tau_nm: list[float]
    eta_d_rad: tuple[float, float, float]
    eta_d_filtered_rad: list[float]
    nu_d_rad_s: list[float]
    nu_d_dot_rad_s2: list[float]
    e_rad_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    adapting: bool


class ScalarAdaptiveController:
    """One vehicle; the interface of :class:`~quadadapt.controller.AdaptiveController` with N = 1
    (its ``update`` returns the same :class:`ControlOutput`, arrays of leading size 1)."""

    def __init__(self, gains: ControllerGains, mixer: Mixer, *, mass_kg: float, drag_kt: float, gravity_m_s2: float,
                 dt_s: float, w1_initial: np.ndarray, w2_initial_kg_m2: np.ndarray) -> None:
        self.gains = gains
        self.mixer = mixer
        self.mass_kg, self.drag_kt, self.gravity, self.dt_s = mass_kg, drag_kt, gravity_m_s2, dt_s
        self._w1 = [float(x) for x in np.reshape(w1_initial, 3)]
        self._w2 = [float(x) for x in np.reshape(w2_initial_kg_m2, 3)]
        g = gains
        self._kp = [float(x) for x in np.broadcast_to(g.kp, (3,))]
        self._kd = [float(x) for x in np.broadcast_to(g.kd, (3,))]
        self._ke = [float(x) for x in np.broadcast_to(g.k_eta, (3,))]
        self._lo = [float(x) for x in np.broadcast_to(g.inertia_min_kg_m2, (3,))]
        self._hi = [float(x) for x in np.broadcast_to(g.inertia_max_kg_m2, (3,))]
        self._af = SecondOrderFilter(g.angle_filter_wn_rad_s, g.angle_filter_zeta, dt_s).coefficients
        self._rf = SecondOrderFilter(g.rate_filter_wn_rad_s, g.rate_filter_zeta, dt_s).coefficients
        self._inv_cols = [[float(x) for x in mixer.inverse[:, j]] for j in range(4)]
        self._matrix = mixer.matrix

    @property
    def w1_hat(self) -> np.ndarray:
        return np.array([self._w1])

    @property
    def w2_hat(self) -> np.ndarray:
        return np.array([self._w2])

    def reset(self, quat_wxyz: np.ndarray, nu_rad_s: np.ndarray, yaw_d_rad: np.ndarray | float = 0.0) -> None:
        euler = euler_zyx_from_quat(np.atleast_2d(quat_wxyz))
        nu = np.atleast_2d(np.asarray(nu_rad_s, dtype=float))
        euler_rate = np.einsum("nij,nj->ni", j2(euler), nu)
        yaw_d = float(np.reshape(yaw_d_rad, -1)[0])
        euler[:, 2] = yaw_d + wrap_angle(euler[:, 2] - yaw_d)
        self._ax, self._axd = [float(v) for v in euler[0]], [float(v) for v in euler_rate[0]]
        self._rx, self._rxd = [float(v) for v in nu[0]], [0.0, 0.0, 0.0]

    def _mix(self, u: float, tp: float, tq: float, tr: float) -> tuple[list[float], float, float, bool, bool]:
        c0, c1, c2, c3 = self._inv_cols
        if not self.mixer.limited:
            thrust = [c0[i] * u + c1[i] * tp + c2[i] * tq + c3[i] * tr for i in range(4)]
            return thrust, 1.0, 1.0, False, False
        f_min, f_max = self.mixer.f_min_n, self.mixer.f_max_n
        u_c = min(max(u, 4.0 * f_min), 4.0 * f_max)
        base = [u_c * c0[i] for i in range(4)]
        d_rp = [tp * c1[i] + tq * c2[i] for i in range(4)]
        k_rp = _max_scale(base, d_rp, f_min, f_max)
        base = [base[i] + k_rp * d_rp[i] for i in range(4)]
        d_y = [tr * c3[i] for i in range(4)]
        k_y = _max_scale(base, d_y, f_min, f_max)
        thrust = [min(max(base[i] + k_y * d_y[i], f_min), f_max) for i in range(4)]
        clipped = u_c != u
        return thrust, k_rp, k_y, clipped, clipped or k_rp < 1.0 or k_y < 1.0

    @property
    def w1_list(self) -> list[float]:
        return self._w1

    @property
    def w2_list(self) -> list[float]:
        return self._w2

    def update(self, pos_m, vel_m_s, quat_wxyz, nu_rad_s, pos_d_m, vel_d_m_s, acc_d_m_s2, yaw_d_rad) -> ControlOutput:
        """The batched controller's interface: (1, ·) arrays in, :class:`ControlOutput` out."""
        flat = [np.reshape(np.asarray(a, dtype=float), -1).tolist() for a in (pos_m, vel_m_s, quat_wxyz, nu_rad_s, pos_d_m, vel_d_m_s, acc_d_m_s2)]
        return self.output(self.step(*flat, float(np.reshape(yaw_d_rad, -1)[0])))

    def output(self, st: ScalarStep) -> ControlOutput:
        thrust = np.array([st.thrust_n])
        mix = MixResult(thrust, thrust @ self._matrix.T, np.array([st.collective_clipped]), np.array([st.k_rp]),
                        np.array([st.k_yaw]), np.array([st.saturated]))
        return ControlOutput(
            thrust, mix, np.array([st.u_n]), np.array([st.tau_nm]), np.array([st.eta_d_rad]), np.array([st.eta_d_filtered_rad]),
            np.array([st.nu_d_rad_s]), np.array([st.nu_d_dot_rad_s2]), np.array([st.e_rad_s]), np.array([st.euler_rad]),
            np.array([st.adapting]),
        )

    def step(self, pos_m: Sequence[float], vel_m_s: Sequence[float], quat_wxyz: Sequence[float], nu_rad_s: Sequence[float],
             pos_d_m: Sequence[float], vel_d_m_s: Sequence[float], acc_d_m_s2: Sequence[float], yaw_d_rad: float) -> ScalarStep:
        """One update from flat sequences of floats (world-frame position/velocity, w-first
        quaternion, body rates; the reference)."""
        g = self.gains
        px, py, pz = pos_m
        vx, vy, vz = vel_m_s
        qw, qx, qy, qz = quat_wxyz
        p, q, r = nu_rad_s
        dx, dy, dz = pos_d_m
        dvx, dvy, dvz = vel_d_m_s
        dax, day, daz = acc_d_m_s2
        yaw_d = yaw_d_rad
        kp, kd = self._kp, self._kd
        drag = self.drag_kt / self.mass_kg
        ax = dax + kd[0] * (dvx - vx) + kp[0] * (dx - px) + drag * vx
        ay = day + kd[1] * (dvy - vy) + kp[1] * (dy - py) + drag * vy
        az = daz + kd[2] * (dvz - vz) + kp[2] * (dz - pz) + drag * vz + self.gravity
        c, s = math.cos(yaw_d), math.sin(yaw_d)
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        theta_d = math.atan2(ax * c + ay * s, az)
        phi_d = math.asin(min(max((ax * s - ay * c) / max(norm, 1e-12), -1.0), 1.0))
        if g.tilt_limit_rad is not None:
            lim = g.tilt_limit_rad
            phi_d, theta_d = min(max(phi_d, -lim), lim), min(max(theta_d, -lim), lim)
        bzx, bzy, bzz = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
        u = self.mass_kg * (ax * bzx + ay * bzy + az * bzz)
        phi = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        theta = math.asin(min(max(2.0 * (qw * qy - qz * qx), -1.0), 1.0))
        psi = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

        ke = self._ke
        ex, exd = self._ax, self._axd
        e0, e1 = ex[0] - phi, ex[1] - theta
        e2 = math.pi - ((math.pi - (ex[2] - psi)) % (2.0 * math.pi))
        w0, w1_, w2_ = exd[0] + ke[0] * e0, exd[1] + ke[1] * e1, exd[2] + ke[2] * e2
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        raw = (w0 - st * w2_, cf * w1_ + sf * ct * w2_, -sf * w1_ + cf * ct * w2_)
        nu_d, nu_d_dot = list(self._rx), list(self._rxd)

        e = (p - nu_d[0], q - nu_d[1], r - nu_d[2])
        f = (q * r, p * r, p * q)
        w1, w2 = self._w1, self._w2
        alpha = g.alpha
        s_vec = [alpha * e[i] + w1[i] * f[i] - nu_d_dot[i] for i in range(3)]
        tau = [-w2[i] * s_vec[i] for i in range(3)]
        thrust, k_rp, k_y, clipped, saturated = self._mix(u, tau[0], tau[1], tau[2])

        adapting = g.adapt and not (g.pause_on_saturation and saturated)
        if adapting:
            dt = self.dt_s
            n2d = nu_d_dot if g.law == "corrected" else nu_d
            new_w2 = [w2[i] + dt * (g.gamma2 * e[i] * (alpha * e[i] + w1[i] * f[i] - n2d[i])) for i in range(3)]
            new_w1 = [w1[i] + dt * (g.gamma1 * f[i] * e[i]) for i in range(3)]
            if g.projection:
                b = g.w1_bound
                new_w1 = [min(max(x, -b), b) for x in new_w1]
                new_w2 = [min(max(x, self._lo[i]), self._hi[i]) for i, x in enumerate(new_w2)]
            self._w1, self._w2 = new_w1, new_w2

        eta_d = (phi_d, theta_d, yaw_d)
        p00, p01, p10, p11, g0, g1 = self._af
        self._ax = [p00 * ex[i] + p01 * exd[i] + g0 * eta_d[i] for i in range(3)]
        self._axd = [p10 * ex[i] + p11 * exd[i] + g1 * eta_d[i] for i in range(3)]
        p00, p01, p10, p11, g0, g1 = self._rf
        rx, rxd = nu_d, nu_d_dot
        self._rx = [p00 * rx[i] + p01 * rxd[i] + g0 * raw[i] for i in range(3)]
        self._rxd = [p10 * rx[i] + p11 * rxd[i] + g1 * raw[i] for i in range(3)]

        return ScalarStep(thrust, k_rp, k_y, clipped, saturated, u, tau, eta_d, ex, nu_d, nu_d_dot, e, (phi, theta, psi), adapting)
