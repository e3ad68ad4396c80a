"""Each trajectory's analytic derivatives against central differences of itself."""

from __future__ import annotations

import numpy as np
import pytest

from quadadapt.control.reference import Trajectory, YawProfile

CASES = {
    "hover": Trajectory(type="hover", center_m=(1.0, -2.0, 3.0)),
    "circle": Trajectory(type="circle", radius_m=1.5, period_s=4.0),
    "helix": Trajectory(type="helix", radius_m=0.7, period_s=3.0, climb_rate_m_s=0.2),
    "lissajous": Trajectory(type="lissajous", amplitude_m=(1.0, 0.6, 0.2), frequency_hz=(0.2, 0.4, 0.3), phase_rad=(0.1, 0.0, 1.0)),
    "figure8": Trajectory(type="figure8", amplitude_m=(1.2, 0.8, 0.1), period_s=6.0),
}
YAWS = [YawProfile(), YawProfile(type="sine", value_rad=0.3, amplitude_rad=1.0, period_s=4.0), YawProfile(type="rate", rate_rad_s=0.7)]


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("yaw", YAWS, ids=["constant", "sine", "rate"])
def test_derivatives_are_consistent(name, yaw):
    traj = Trajectory(**{**CASES[name].__dict__, "yaw": yaw})
    h = 1e-5
    for t in np.linspace(0.0, 7.0, 15):
        r, rp, rm = traj(t), traj(t + h), traj(t - h)
        np.testing.assert_allclose(r.vel_m_s, (rp.pos_m - rm.pos_m) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(r.acc_m_s2, (rp.vel_m_s - rm.vel_m_s) / (2 * h), atol=1e-6)
        assert r.yaw_rate_rad_s == pytest.approx((rp.yaw_rad - rm.yaw_rad) / (2 * h), abs=1e-7)


def test_figure8_crosses_itself_at_the_centre():
    traj = Trajectory(type="figure8", center_m=(0.0, 0.0, 1.0), amplitude_m=(1.0, 0.5, 0.0), period_s=4.0)
    np.testing.assert_allclose(traj(0.0).pos_m, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(traj(2.0).pos_m, [0, 0, 1], atol=1e-12)


def test_step_jumps_at_its_time():
    traj = Trajectory(type="step", center_m=(0.0, 0.0, 1.0), step_m=(1.0, 0.0, 0.5), step_time_s=2.0)
    np.testing.assert_allclose(traj(1.999).pos_m, [0, 0, 1])
    np.testing.assert_allclose(traj(2.0).pos_m, [1, 0, 1.5])


def _closed_form(traj: Trajectory, t: float):
    """The trajectory's formulas as its docstring states them, in numpy (the oracle)."""
    c = np.asarray(traj.center_m, dtype=float)
    zero = np.zeros(3)
    if traj.type == "hover":
        pos, vel, acc = c, zero, zero
    elif traj.type == "step":
        pos, vel, acc = (c + np.asarray(traj.step_m) if t >= traj.step_time_s else c), zero, zero
    elif traj.type in ("circle", "helix"):
        w, r = 2.0 * np.pi / traj.period_s, traj.radius_m
        climb = traj.climb_rate_m_s if traj.type == "helix" else 0.0
        pos = c + np.array([r * np.cos(w * t), r * np.sin(w * t), climb * t])
        vel = np.array([-r * w * np.sin(w * t), r * w * np.cos(w * t), climb])
        acc = np.array([-r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t), 0.0])
    else:
        amp = np.asarray(traj.amplitude_m, dtype=float)
        if traj.type == "figure8":
            w = 2.0 * np.pi / traj.period_s * np.array([1.0, 2.0, 1.0])
            arg = w * t
        else:
            w = 2.0 * np.pi * np.asarray(traj.frequency_hz, dtype=float)
            arg = w * t + np.asarray(traj.phase_rad, dtype=float)
        pos, vel, acc = c + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)
    y = traj.yaw
    if y.type == "sine":
        wy = 2.0 * np.pi / y.period_s
        yaw, rate = y.value_rad + y.amplitude_rad * np.sin(wy * t), y.amplitude_rad * wy * np.cos(wy * t)
    elif y.type == "rate":
        yaw, rate = y.value_rad + y.rate_rad_s * t, y.rate_rad_s
    else:
        yaw, rate = y.value_rad, 0.0
    return pos, vel, acc, yaw, rate


STEP = Trajectory(type="step", center_m=(0.5, 0.0, 1.0), step_m=(1.0, -0.2, 0.5), step_time_s=2.0)


@pytest.mark.parametrize("name", [*sorted(CASES), "step"])
@pytest.mark.parametrize("yaw", YAWS, ids=["constant", "sine", "rate"])
def test_the_kernel_is_the_closed_form_for_one_sample_and_for_rows(name, yaw):
    """reference_rows (the one source of every sample, compiled) against the formulas in numpy,
    at seeded random times and at the step's own instant; a block of rows equals the samples."""
    base = STEP if name == "step" else CASES[name]
    traj = Trajectory(**{**base.__dict__, "yaw": yaw})
    times = np.concatenate([[0.0, 2.0, np.nextafter(2.0, 0.0)], np.random.default_rng(7).uniform(0.0, 40.0, 64)])
    rows = traj.sample_rows(times, yaw_rate=True)
    np.testing.assert_array_equal(traj.sample_rows(times), rows[:, :11])
    for t, row in zip(times, rows):
        pos, vel, acc, yaw_rad, rate = _closed_form(traj, float(t))
        got = traj(float(t))
        for have, want in ((got.pos_m, pos), (got.vel_m_s, vel), (got.acc_m_s2, acc)):
            np.testing.assert_allclose(have, want, rtol=1e-14, atol=1e-14)
        assert got.yaw_rad == pytest.approx(yaw_rad, rel=1e-14, abs=1e-14)
        assert got.yaw_rate_rad_s == pytest.approx(rate, rel=1e-14, abs=1e-14)
        np.testing.assert_array_equal(row, [t, *got.pos_m, *got.vel_m_s, *got.acc_m_s2, got.yaw_rad, got.yaw_rate_rad_s])


def test_unknown_types_are_refused_by_name():
    with pytest.raises(ValueError, match="trajectory.type: unknown 'zigzag'"):
        Trajectory(type="zigzag")(0.0)
    with pytest.raises(ValueError, match="trajectory.yaw.type: unknown 'spin'"):
        Trajectory(yaw=YawProfile(type="spin"))(0.0)


def test_vector_fields_may_be_lists_or_arrays():
    """The Python API takes a trajectory's vectors as tuples, lists or arrays, the same samples."""
    kw = {"type": "lissajous", "frequency_hz": (0.2, 0.4, 0.3), "phase_rad": (0.1, 0.0, 1.0)}
    ref = Trajectory(amplitude_m=(1.0, 0.6, 0.2), **kw).sample_rows(np.linspace(0.0, 3.0, 7))
    for amp in ([1.0, 0.6, 0.2], np.array([1.0, 0.6, 0.2])):
        np.testing.assert_array_equal(Trajectory(amplitude_m=amp, **kw).sample_rows(np.linspace(0.0, 3.0, 7)), ref)
