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
