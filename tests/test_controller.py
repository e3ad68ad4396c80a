"""Controller math against oracles it does not share code with."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadadapt.control.kinematics import (
    coriolis_regressor,
    euler_zyx_from_quat,
    j2,
    j2_inverse,
    quat_from_euler_zyx,
    wrap_angle,
)
from quadadapt.control.law import SecondOrderFilter, outer_loop
from quadadapt.control.xp import ARRAY
from quadadapt.estimators.paper import PaperLawParams, paper_rates


def _c(a):
    """(N, 3) rows → 3 components."""
    return tuple(a[..., i] for i in range(a.shape[-1]))


def _rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def _mujoco_rot(quat):
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def test_outer_loop_inversion_recomposes_a_through_the_rotation_matrix():
    """Acceptance 4: |A|·Rz(ψd)Ry(θd)Rx(φd)·z = A, for random A with Az > 0 and random ψd."""
    rng = np.random.default_rng(7)
    n = 200
    acc = rng.normal(0, 4, (n, 3))
    vel = rng.normal(0, 2, (n, 3))
    yaw = rng.uniform(-math.pi, math.pi, n)
    m, kt, g = 0.52, 0.95, 9.8
    zero = np.zeros(3)
    a, tilt, norm = outer_loop(ARRAY, _c(vel * 0), _c(vel), _c(vel * 0), _c(vel), _c(acc), yaw, zero, zero, m, kt, g)
    a, tilt = np.stack(a, axis=1), np.stack(tilt, axis=1)
    np.testing.assert_allclose(a, acc + (kt / m) * vel + [0, 0, g], atol=1e-12)
    keep = a[:, 2] > 0
    assert keep.sum() > 150
    for i in np.flatnonzero(keep):
        r = _rz(yaw[i]) @ _ry(tilt[i, 1]) @ _rx(tilt[i, 0])
        np.testing.assert_allclose(norm[i] * r[:, 2], a[i], atol=1e-12)


def test_euler_conventions_match_mujoco():
    rng = np.random.default_rng(3)
    euler = np.column_stack([rng.uniform(-1.4, 1.4, 50), rng.uniform(-1.4, 1.4, 50), rng.uniform(-3.1, 3.1, 50)])
    quat = quat_from_euler_zyx(euler)
    for e, q in zip(euler, quat):
        np.testing.assert_allclose(_mujoco_rot(q), _rz(e[2]) @ _ry(e[1]) @ _rx(e[0]), atol=1e-12)
    np.testing.assert_allclose(euler_zyx_from_quat(quat), euler, atol=1e-12)


def test_j2_maps_body_rates_to_euler_rates():
    """η̇2 = J2·ν2, checked by integrating the quaternion with MuJoCo and differencing angles."""
    rng = np.random.default_rng(5)
    for _ in range(20):
        euler = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)])
        nu = rng.normal(0, 1, 3)
        h = 1e-6
        q0 = quat_from_euler_zyx(euler)
        qp, qm = q0.copy(), q0.copy()
        mujoco.mju_quatIntegrate(qp, nu, h)
        mujoco.mju_quatIntegrate(qm, nu, -h)
        numeric = (euler_zyx_from_quat(qp) - euler_zyx_from_quat(qm)) / (2 * h)
        np.testing.assert_allclose(j2(euler[None])[0] @ nu, numeric, atol=1e-7)
        np.testing.assert_allclose(j2_inverse(euler[None])[0] @ j2(euler[None])[0], np.eye(3), atol=1e-12)


def test_wrap_angle_range():
    angles = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 3 * math.pi + 0.1])
    np.testing.assert_allclose(wrap_angle(angles), [math.pi, math.pi, 0.0, math.pi, -math.pi + 0.1], atol=1e-12)


def test_command_filter_matches_critically_damped_step_response():
    wn, dt = 30.0, 1e-3
    filt = SecondOrderFilter(wn, 1.0, dt)
    filt.reset(np.zeros((1, 1)), np.zeros((1, 1)))
    for k in range(1, 301):
        filt.advance(np.ones((1, 1)))
        t = k * dt
        assert filt.x[0, 0] == pytest.approx(1 - (1 + wn * t) * math.exp(-wn * t), abs=1e-12)
        assert filt.xdot[0, 0] == pytest.approx(wn * wn * t * math.exp(-wn * t), abs=1e-10)


ALPHA = 7.0


def _gains(law):
    return PaperLawParams(gamma1=0.3, gamma2=0.05, law=law)


@pytest.mark.parametrize("law", ["corrected", "printed"])
def test_adaptation_law_against_the_lyapunov_derivative(law):
    """dV/dt along plant (3) + control (25) + law (26), with V from (28), computed term by term.
    The corrected law gives exactly −α|e|²; the printed one leaves a residual."""
    rng = np.random.default_rng(11)
    g = _gains(law)
    inertia = np.array([0.009, 0.008, 0.015])
    w1 = np.array([(inertia[1] - inertia[2]) / inertia[0], (inertia[2] - inertia[0]) / inertia[1],
                   (inertia[0] - inertia[1]) / inertia[2]])
    residuals = []
    for _ in range(50):
        nu, nu_d, nu_d_dot = rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 2, 3)
        w1_hat, w2_hat = w1 + rng.normal(0, 0.3, 3), inertia * rng.uniform(0.5, 1.5, 3)
        e = nu - nu_d
        f = coriolis_regressor(nu)
        tau = -w2_hat * (ALPHA * e + w1_hat * f - nu_d_dot)
        nu_dot = w1 * f + tau / inertia  # the plant, (3)
        e_dot = nu_dot - nu_d_dot
        dw1, dw2 = (np.array(x) for x in paper_rates(g, tuple(e), tuple(f), tuple(ALPHA * e), tuple(w1_hat), tuple(nu_d),
                                                     tuple(nu_d_dot)))
        v_dot = e @ e_dot + np.sum((w1_hat - w1) * dw1) / g.gamma1 + np.sum((w2_hat - inertia) * dw2 / inertia) / g.gamma2
        residuals.append(v_dot + ALPHA * e @ e)
    if law == "corrected":
        np.testing.assert_allclose(residuals, 0.0, atol=1e-12)
    else:
        assert np.max(np.abs(residuals)) > 1e-2
