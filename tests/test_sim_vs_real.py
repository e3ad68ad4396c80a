"""Sim against real, against a log whose vehicle is known: the simulated Crazyflie flight of
tests/test_identify_log.py (Euler's equations, RK4, the exact lag of the held command, the
Crazyflie's thrust curve and mixer; inertia TRUE_KG_M2), read back as a log.

- Noise-free, the true inertia predicts the logged rates to the replay's own error (resampling the
  jittered records, the trapezoid of the held thrust): far below any gyro noise.
- With white gyro noise σ (seeded) on the records, an exact model leaves the noise's own
  difference: the RMS over the same starts of n(t_k + h) − n(t_k), n the noise as the replay
  resamples it onto its grid (computed without any model: noisy minus noise-free replay). That is
  the noise floor; it is below √2·σ because the linear resampling between jittered records averages
  neighbouring samples (and at one step two grid samples share a record). A wrong inertia leaves
  more, and the more the longer the horizon; predicting no change (``hold``) leaves much more.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadadapt.logs.replay import FlightLog, prepare
from quadadapt.results import sim_vs_real as svr
from test_identify_log import TRUE_KG_M2, VEHICLE, simulate

NOISE_RAD_S = 0.01
FOERSTER_KG_M2 = VEHICLE.references["literature"]


@pytest.fixture(scope="module")
def flight():
    return simulate()


def _replay(flight, noise: float = 0.0, seed: int = 3):
    t, omega, u = flight
    gyro = omega + np.random.default_rng(seed).normal(0.0, noise, omega.shape) if noise else omega
    return prepare(FlightLog("simulated", t, gyro, u, "command"), VEHICLE)


@pytest.fixture(scope="module")
def clean(flight):
    sets = {"true": (tuple(TRUE_KG_M2), "simulated"), "foerster2015": (FOERSTER_KG_M2, "literature")}
    return svr.compare(_replay(flight), sets)


@pytest.fixture(scope="module")
def noisy(flight):
    sets = {"true": (tuple(TRUE_KG_M2), "simulated"), "foerster2015": (FOERSTER_KG_M2, "literature"),
            "true-10pct": (tuple(TRUE_KG_M2 * 0.9), "10 % low")}
    return svr.compare(_replay(flight, NOISE_RAD_S), sets)


@pytest.fixture(scope="module")
def floor(flight, noisy):
    """(horizons, 3): the noise floor of the module docstring, over the comparison's own starts."""
    noise = _replay(flight, NOISE_RAD_S).columns()["nu_rad_s"] - _replay(flight).columns()["nu_rad_s"]
    k = noisy.start_index
    return np.stack([np.sqrt(np.mean((noise[k + s] - noise[k]) ** 2, axis=0)) for s in noisy.horizon_steps])


def _by_name(result):
    return {p.name: p for p in result.predictions}


def test_the_simulated_inertia_is_the_one_asked_for(clean):
    """The moments MuJoCo simulates, read back from the compiled model after mj_setConst."""
    for p in clean.predictions:
        np.testing.assert_allclose(p.simulated_kg_m2, p.inertia_kg_m2, rtol=1e-12)


def test_noise_free_the_true_inertia_predicts_the_log(clean):
    """Over 100 ms the rates reach ~1 rad/s; the exact model's residual stays below 1e-4 rad/s."""
    true = _by_name(clean)["true"]
    assert len(clean.start_t_s) > 400
    assert np.all(true.rms_rad_s < 1e-4), true.rms_rad_s
    assert np.all(clean.hold_rms_rad_s[1:] > 100 * true.rms_rad_s[1:])


def test_noise_free_a_wrong_inertia_is_seen_at_every_horizon(clean):
    pred = _by_name(clean)
    assert np.all(pred["foerster2015"].rms_rad_s > 10 * pred["true"].rms_rad_s)
    # and its error grows with the horizon (the wrong response to the torque accumulates)
    assert np.all(np.diff(pred["foerster2015"].rms_rad_s, axis=0) > 0)


def test_with_gyro_noise_the_true_inertia_sits_at_the_noise_floor(noisy, floor):
    """At 1 step and 10 ms within 2 % (the model's own error, < 1e-4 rad/s, adds in quadrature to
    a ~1e-2 floor). Longer, the start's noise itself goes through the dynamics: this flight rolls
    and pitches at ~14 rad/s RMS, and ω × Iω turns a yaw-rate error δr into roll/pitch
    acceleration (Iz − Iy)/Ix·q·δr, ~0.7·14·δr, so by 50-100 ms the start's z noise has grown into
    x and y: there the exact model may be up to 30 % above the resampled noise (z: 2 %)."""
    true = _by_name(noisy)["true"].rms_rad_s
    short = noisy.nominal_horizons_s <= 0.01
    np.testing.assert_allclose(true[short], floor[short], rtol=0.02)
    np.testing.assert_allclose(true[:, 2], floor[:, 2], rtol=0.02)
    assert np.all(true >= 0.98 * floor) and np.all(true[~short] <= 1.3 * floor[~short])
    assert np.all(floor < math.sqrt(2.0) * NOISE_RAD_S) and np.all(floor > 0.5 * NOISE_RAD_S)


def test_with_gyro_noise_a_wrong_inertia_is_above_the_floor(noisy, floor):
    floor = floor[list(noisy.nominal_horizons_s).index(0.1)]
    pred = _by_name(noisy)
    h100 = list(noisy.nominal_horizons_s).index(0.1)
    for name in ("foerster2015", "true-10pct"):
        assert np.all(pred[name].rms_rad_s[h100] > 1.5 * floor), (name, pred[name].rms_rad_s[h100])
        assert np.all(pred[name].rms_rad_s[h100] > pred["true"].rms_rad_s[h100])
    # the larger error (Förster: +33 to +44 %) is the larger residual
    assert np.all(pred["foerster2015"].rms_rad_s[h100] > pred["true-10pct"].rms_rad_s[h100])


def test_the_summary_block_and_its_table(noisy):
    block = svr.summary_block(noisy, {"iv": "not a positive inertia"})
    assert [h["label"] for h in block["horizons"]] == ["1 step", "10 ms", "50 ms", "100 ms"]
    assert block["best_per_axis"]["100 ms"] == ["true", "true", "true"]
    lines = svr.format_lines(block)
    assert any(line.startswith("true ") for line in lines) and any("hold (no model)" in line for line in lines)
    assert any("iv" in line and "not simulated" in line for line in lines)


def test_parameter_sets_fill_a_missing_moment_and_refuse_a_bad_estimate():
    sets, skipped = svr.parameter_sets((np.array([1e-5, -1e-6, 2e-5]), "iv"),
                                       {"eschmann2024": ((1.0e-5, 1.1e-5, None), "paper")}, (1.0, 2.0, 3.0))
    assert "identified" not in sets and "identified" in skipped
    assert sets["eschmann2024"][0] == (1.0e-5, 1.1e-5, 3.0) and "the model's" in sets["eschmann2024"][1]


def test_a_segment_shorter_than_the_longest_horizon_has_no_starts(flight):
    t, omega, u = flight
    short = prepare(FlightLog("short", t[:80], omega[:80], u[:80], "command"), VEHICLE)
    result = svr.compare(short, {"true": (tuple(TRUE_KG_M2), "")})
    assert len(result.start_t_s) == 0 and np.all(np.isnan(result.predictions[0].rms_rad_s))
    block = svr.summary_block(result, {})
    assert block["starts"] == 0


def test_the_attitude_the_predictions_start_from_does_not_matter(flight):
    """Why the predictions start level: gravity acts at the CoM and there is no drag, so a start
    tilted 35 deg about a skew axis predicts the same body rates (to rounding)."""
    rep = _replay(flight)
    sets = {"true": (tuple(TRUE_KG_M2), "simulated")}
    axis = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    half = np.radians(35.0) / 2
    tilted = (math.cos(half), *(math.sin(half) * axis))
    a = svr.compare(rep, sets, start_every_s=0.2)
    b = svr.compare(rep, sets, start_every_s=0.2, start_quat=tilted)
    np.testing.assert_allclose(b.predictions[0].predicted_rad_s, a.predictions[0].predicted_rad_s, rtol=0, atol=1e-9)


def test_a_log_too_slow_for_the_simulator_is_reported_not_fatal(flight, monkeypatch):
    """A 50 Hz log is refused when it is read (every format, as PX4's ULog reader did: the
    estimators' 50 ms windows need several samples); should one get past that bound, the
    scenario schema refuses a 20 ms physics step and identify-log says so in the block and
    carries on."""
    from quadadapt.logs import replay as replay_mod
    from quadadapt.results import identify_log as il

    t, omega, u = flight
    with pytest.raises(replay_mod.LogInputError, match="logged at 50.5 Hz; the estimators need at least 100 Hz"):
        FlightLog("slow", t[::20], omega[::20], u[::20], "command")
    monkeypatch.setattr(replay_mod, "MIN_RATE_HZ", 10.0)
    slow = prepare(FlightLog("slow", t[::20], omega[::20], u[::20], "command"), VEHICLE)
    summary = {"references": {}, "recommended_estimator": None,
               "offline_fit": {"inertia_kg_m2": list(TRUE_KG_M2), "window_s": 0.05}}
    result, block = il.sim_vs_real_block(slow, summary)
    assert result is None and "timestep_s" in block["not_run"]
    assert svr.format_lines(block)[0].startswith("sim vs real: not run:")
