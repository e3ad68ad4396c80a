"""Realism in the flight loop (issue 11), each feature against an oracle: actuation and measurement
delays shift by exactly k periods, wind through the drag law, payload events (truth and momentum),
identity realism changes nothing, a batch gives what single flights give. (The sensor models' noise
statistics are tested in test_sensors.py, the Dryden spectra in test_wind.py.)"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadadapt.config.schema import load_scenario, parse_scenario
from quadadapt.errors import ScenarioError
from quadadapt.events import plant as event_plant
from quadadapt.plant.vehicle import BODY, GroundTruth
from quadadapt.results.summary import build_summary
from quadadapt.sim import plant_io
from quadadapt.sim.batch import BatchFlight
from quadadapt.sim.flight import Flight, fly

BASE = {"name": "t", "trajectory": {"type": "circle", "radius_m": 0.5, "period_s": 4.0},
        "simulation": {"duration_s": 0.6, "timestep_s": 0.0005, "control_rate_hz": 1000.0},
        "logging": {"rate_hz": 1000.0, "rerun": False}}


def _scenario(**changes):
    return parse_scenario({**BASE, **changes})


# ---------------------------------------------------------------------------- schema
def test_realism_defaults_are_none_and_identity():
    s = _scenario()
    assert s.sensors.type == "identity" and s.actuation.delay_periods == 0 and s.wind.calm and s.events == ()
    assert not plant_io.wants_plant_io([s])
    assert Flight(s).io is None  # the fast path: no realism object at all


def test_realism_schema_errors_name_the_field():
    with pytest.raises(ScenarioError, match=r"events\[0\]\.type: a gyro bias step needs"):
        _scenario(events=[{"type": "gyro_bias_step", "t_s": 0.1, "bias_rad_s": [0.01, 0, 0]}])
    with pytest.raises(ScenarioError, match=r"events\[1\]\.t_s: events must be in time order"):
        _scenario(events=[{"type": "rotor_loss", "t_s": 0.3, "rotor": "rotor1", "fraction": 0.2}, {"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor1", "fraction": 0.2}])
    with pytest.raises(ScenarioError, match=r"events\[0\]\.rotor"):
        _scenario(events=[{"type": "rotor_loss", "t_s": 0.3, "rotor": "rotor5", "fraction": 0.2}])
    with pytest.raises(ScenarioError, match=r"sensors\.gyro\.noise_densty_rad_s_sqrt_hz: unknown key"):
        _scenario(sensors={"type": "realistic", "gyro": {"noise_densty_rad_s_sqrt_hz": 1}})


def test_identity_realism_changes_nothing():
    """Explicit identity sensors, zero delay, calm wind and no events: the same numbers."""
    plain = fly(_scenario())
    explicit = fly(_scenario(sensors={"type": "identity"}, actuation={"delay_periods": 0},
                             wind={"constant_m_s": [0, 0, 0], "gusts": []}, events=[]))
    assert plain.log.keys() == explicit.log.keys()
    for k in plain.log:
        assert np.array_equal(plain.log[k], explicit.log[k], equal_nan=True), k


# ---------------------------------------------------------------------------- latency
@pytest.mark.parametrize("k", [1, 3])
def test_actuation_delay_is_exactly_k_periods_in_a_flight(k):
    r = fly(_scenario(actuation={"delay_periods": k}))
    cmd, applied = r.log["thrust_cmd_n"], r.log["thrust_applied_n"]
    assert np.array_equal(applied[k:], cmd[:-k])
    assert np.all(applied[:k] == applied[0])  # the start's thrust held before the first command arrives


def test_actuation_delay_shifts_the_plant_response_by_k_periods():
    """Open loop from a hover equilibrium: a thrust step through a k-period delay gives the
    undelayed response k periods later (the plant is time-invariant)."""
    k, periods = 4, 60
    s = _scenario(trajectory={"type": "hover"}, rotors={"mode": "ideal"})

    def response(delay):
        flight = Flight(s)
        m, d, v = flight.model, flight.data, flight.vehicle
        hover = v.truth.mass_kg * s.vehicle.nominal.gravity_m_s2 / 4
        d.qvel[:] = 0.0
        line = plant_io.CommandDelay(delay, (hover,) * 4) if delay else None
        z = []
        for j in range(periods):
            cmd = (hover * (1.2 if j >= 10 else 1.0),) * 4
            d.ctrl[v.rotor_ids] = line.push(cmd) if line else cmd
            mujoco.mj_step(m, d, nstep=s.steps_per_control)
            z.append(d.qpos[2])
        return np.array(z)

    plain, delayed = response(0), response(k)
    np.testing.assert_allclose(delayed[k:], plain[:-k], rtol=0, atol=1e-12)
    assert np.ptp(plain) > 1e-3  # the step did move the vehicle


def test_measurement_delay_is_exactly_k_periods():
    """Exact gyro (no noise, no bias walk) delayed by 3 periods: the controller's rates are the
    true rates of 3 periods earlier."""
    r = fly(_scenario(sensors={"type": "realistic", "gyro": {"noise_density_rad_s_sqrt_hz": 0.0,
                                                             "bias_random_walk_rad_s2_sqrt_hz": 0.0, "delay_steps": 3},
                               "accel": {"enabled": False}, "attitude": {"source": "truth"},
                               "mocap": {"enabled": False}}))
    nu, seen = r.log["nu_rad_s"], r.log["nu_meas_rad_s"]
    assert np.array_equal(seen[3:], nu[:-3])
    assert np.array_equal(r.log["pos_meas_m"], r.log["pos_m"]) and np.array_equal(r.log["quat_meas_wxyz"], r.log["quat_wxyz"])


def test_sensor_noise_is_seeded_from_the_scenario_seed():
    a = fly(_scenario(seed=5, sensors={"type": "realistic"}))
    b = fly(_scenario(seed=5, sensors={"type": "realistic"}))
    c = fly(_scenario(seed=6, sensors={"type": "realistic"}))
    assert np.array_equal(a.log["nu_meas_rad_s"], b.log["nu_meas_rad_s"])
    assert not np.array_equal(a.log["nu_meas_rad_s"], c.log["nu_meas_rad_s"])
    noise = a.log["nu_meas_rad_s"][1:] - a.log["nu_rad_s"][1:]
    sigma = 0.014 * math.pi / 180 / math.sqrt(1e-3)  # BMI088 density at 1 kHz
    assert 0.8 * sigma < noise.std() < 1.2 * sigma  # 1,800 samples: ±20 % is > 8σ of the estimate


# ---------------------------------------------------------------------------- wind
def test_constant_wind_zero_thrust_no_gravity_follows_the_drag_law():
    """v(t) = w·(1 − exp(−kt/m·t)) from rest, with the force kt·w at the CoM from the wind path."""
    w = np.array([2.0, -1.0, 0.5])
    s = _scenario(trajectory={"type": "hover"}, rotors={"mode": "ideal"}, wind={"constant_m_s": w.tolist()})
    flight = Flight(s)
    m, d, v = flight.model, flight.data, flight.vehicle
    m.opt.gravity[:] = 0.0
    d.qvel[:] = 0.0
    d.ctrl[:] = 0.0
    mujoco.mj_forward(m, d)
    io = flight.io
    kt, mass = s.vehicle.nominal.drag_kt_n_s_m, v.truth.mass_kg
    worst = 0.0
    for _ in range(400):
        io.before_period(d.time)
        mujoco.mj_step(m, d, nstep=s.steps_per_control)
        expected = w * (1.0 - math.exp(-kt / mass * d.time))
        worst = max(worst, float(np.max(np.abs(d.qvel[0:3] - expected))))
    assert worst < 1e-9
    assert np.allclose(d.qvel[3:6], 0.0, atol=1e-12)  # at the CoM: no torque
    assert np.linalg.norm(d.qvel[0:3]) > 0.4 * np.linalg.norm(w)


def test_wind_is_logged_and_turbulence_is_seeded():
    wind = {"constant_m_s": [1.0, 0.0, 0.0], "dryden": {"wind_speed_6m_m_s": 5.0, "altitude_m": 2.0},
            "gusts": [{"start_s": 0.2, "rise_s": 0.1, "amplitude_m_s": 2.0, "direction": [0, 1, 0]}]}
    a, b = fly(_scenario(wind=wind, seed=1)), fly(_scenario(wind=wind, seed=1))
    assert np.array_equal(a.log["wind_m_s"], b.log["wind_m_s"])
    assert a.diverged_reason is None and np.ptp(a.log["wind_m_s"][:, 2]) > 0


# ---------------------------------------------------------------------------- events
PAYLOAD = {"type": "payload", "t_s": 0.3, "action": "drop", "mass_kg": 0.08, "inertia_kg_m2": [2e-4, 3e-4, 1e-4],
           "com_m": [0.02, -0.01, -0.05]}


def _point_masses_oracle(mass, com, tensor, p_mass, p_com, p_inertia):
    """The vehicle minus the payload by brute force: both as sums over their own parts."""
    m1 = mass - p_mass
    c1 = (mass * com - p_mass * p_com) / m1

    def about(point, m, c, inertia):
        d = c - point
        return inertia + m * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    return m1, c1, about(c1, mass, com, tensor) - about(c1, p_mass, p_com, np.diag(p_inertia))


def test_payload_event_truth_equals_the_model_and_the_summary():
    s = _scenario(events=[PAYLOAD])
    before = Flight(s).vehicle.truth
    r = fly(s)
    summary = build_summary(r)
    model_truth = GroundTruth.from_model(r.vehicle.model)
    ev = summary["events"][0]
    m1, c1, i1 = _point_masses_oracle(before.mass_kg, before.com_m, before.inertia_kg_m2, PAYLOAD["mass_kg"],
                                      np.array(PAYLOAD["com_m"]), PAYLOAD["inertia_kg_m2"])
    assert ev["mass_true_kg"] == pytest.approx(model_truth.mass_kg, abs=1e-15) == pytest.approx(m1, abs=1e-15)
    np.testing.assert_allclose(ev["com_true_m"], model_truth.com_m, atol=1e-15)
    np.testing.assert_allclose(ev["com_true_m"], c1, atol=1e-15)
    np.testing.assert_allclose(ev["inertia_tensor_true_kg_m2"], model_truth.inertia_kg_m2, atol=1e-15)
    np.testing.assert_allclose(ev["inertia_tensor_true_kg_m2"], i1, atol=1e-15)
    assert summary["mass_true_kg"] == ev["mass_true_kg"]  # top level: the vehicle at the end
    # The logged truth is a time series that steps in the period of the event.
    t, mass = r.log["t_s"], r.log["true_mass_kg"]
    assert np.all(mass[t < 0.3 - 1e-9] == before.mass_kg) and np.all(mass[t >= 0.3 - 1e-9] == m1)
    assert ev["applied_at_s"] == pytest.approx(0.3, abs=1e-9)
    assert "control" in ev["estimators"] and ev["peak_position_error_after_m"] > 0
    from quadadapt.results.summary import format_table

    assert "event payload drop at 0.300 s: " in format_table(summary, None)  # what happened, from the scenario


def _momentum(m, d):
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    b = m.body(BODY).id
    return m.body_subtreemass[b] * d.subtree_linvel[b].copy(), d.subtree_angmom[b].copy(), d.subtree_com[b].copy()


@pytest.mark.parametrize("action", ["drop", "attach"])
def test_payload_event_keeps_momentum_continuous(action):
    """Linear and angular momentum (about the CoM, world frame) of the vehicle plus payload are
    the same just before and just after the event: the payload leaves (or joins) with the
    velocity of the point it was (is) attached at."""
    s = _scenario(events=[dict(PAYLOAD, action=action)])  # the flight is built for the event (a general mass matrix)
    flight = Flight(s)
    m, d, v = flight.model, flight.data, flight.vehicle
    d.qvel[:] = [0.3, -0.2, 0.1, 2.0, -1.5, 3.0]
    p_before, h_before, c_before = _momentum(m, d)
    props = event_plant.MassProperties.of(v.truth)
    sign = -1 if action == "drop" else 1
    new = event_plant.with_payload(props, PAYLOAD["mass_kg"], PAYLOAD["com_m"], PAYLOAD["inertia_kg_m2"], sign)
    qvel = d.qvel.copy()
    event_plant.apply_mass_properties(m, d, new)
    assert np.array_equal(d.qvel, qvel)
    p_after, h_after, c_after = _momentum(m, d)
    # The payload as a rigid part of the vehicle at this instant: its momentum, and its angular
    # momentum about a point (world frame).
    rot = d.xmat[m.body(BODY).id].reshape(3, 3)
    r_p = d.xpos[m.body(BODY).id] + rot @ np.array(PAYLOAD["com_m"])
    omega_w = rot @ qvel[3:6]
    v_p = qvel[0:3] + np.cross(omega_w, r_p - d.xpos[m.body(BODY).id])
    mp = PAYLOAD["mass_kg"]
    i_p = rot @ np.diag(PAYLOAD["inertia_kg_m2"]) @ rot.T

    def payload_h(point):
        return i_p @ omega_w + mp * np.cross(r_p - point, v_p)

    p_total_before = p_before + (mp * v_p if action == "attach" else 0.0)
    p_total_after = p_after + (mp * v_p if action == "drop" else 0.0)
    np.testing.assert_allclose(p_total_after, p_total_before, rtol=0, atol=1e-14)
    # Angular momentum of everything about one fixed point (the CoM of the whole, vehicle + payload).
    whole = c_before if action == "drop" else c_after

    def about(h, p, c):
        return h + np.cross(c - whole, p)

    h_total_before = about(h_before, p_before, c_before) + (payload_h(whole) if action == "attach" else 0.0)
    h_total_after = about(h_after, p_after, c_after) + (payload_h(whole) if action == "drop" else 0.0)
    np.testing.assert_allclose(h_total_after, h_total_before, rtol=0, atol=1e-14)


def test_rotor_loss_and_inertia_step_reach_the_model():
    s = _scenario(events=[{"type": "rotor_loss", "t_s": 0.2, "rotor": "rotor3", "fraction": 0.2},
                          {"type": "inertia_step", "t_s": 0.4, "inertia_scale": [1.2, 1.0, 0.9]}])
    before = Flight(s).vehicle.truth
    r = fly(s)
    m = r.vehicle.model
    assert m.actuator_gainprm[m.actuator("rotor3").id, 0] == pytest.approx(0.8)
    np.testing.assert_allclose(r.vehicle.truth.diag_kg_m2, before.diag_kg_m2 * [1.2, 1.0, 0.9], rtol=1e-14)
    events = build_summary(r)["events"]
    assert [e["type"] for e in events] == ["rotor_loss", "inertia_step"]
    # In the period that contains t_s on the control grid, not one early by the clock's rounding.
    assert [e["applied_at_s"] for e in events] == pytest.approx([0.2, 0.4], abs=1e-9)


def test_gyro_bias_step_shows_in_the_logged_bias():
    r = fly(_scenario(sensors={"type": "realistic", "gyro": {"bias_random_walk_rad_s2_sqrt_hz": 0.0}},
                      events=[{"type": "gyro_bias_step", "t_s": 0.25, "bias_rad_s": [0.02, 0.0, -0.01]}]))
    t, bias = r.log["t_s"], r.log["gyro_bias_rad_s"]
    assert np.all(bias[t < 0.25 - 1e-9] == 0.0)
    np.testing.assert_array_equal(bias[t > 0.26], np.broadcast_to([0.02, 0.0, -0.01], bias[t > 0.26].shape))


# ---------------------------------------------------------------------------- batched
def test_a_batch_with_realism_gives_what_single_flights_give():
    base = dict(sensors={"type": "realistic"}, actuation={"delay_periods": 2})
    flights = [
        _scenario(seed=1, wind={"constant_m_s": [1, 0, 0], "dryden": {}}, events=[dict(PAYLOAD, action="attach")], **base),
        _scenario(seed=2, wind={"gusts": [{"amplitude_m_s": 2.0, "start_s": 0.1}]},
                  events=[{"type": "rotor_loss", "t_s": 0.2, "rotor": "rotor2", "fraction": 0.2},
                          {"type": "inertia_step", "t_s": 0.45, "inertia_scale": [1.1, 1, 1]}], **base),
        _scenario(seed=3, **base),
    ]
    batch = BatchFlight(flights, full_log=True).run()
    for s, rb in zip(flights, batch):
        alone = fly(s)
        assert set(rb.log) - set(alone.log) <= {"wind_m_s"}  # a batch with wind logs it for every flight
        for k in alone.log:
            np.testing.assert_allclose(rb.log[k], alone.log[k], rtol=0, atol=1e-9, err_msg=k)
        assert rb.events == alone.events
        np.testing.assert_array_equal(rb.vehicle.truth.inertia_kg_m2, alone.vehicle.truth.inertia_kg_m2)
    summary = build_summary(BatchFlight(flights).run()[1])  # summary columns only: the report still works
    assert [e["type"] for e in summary["events"]] == ["rotor_loss", "inertia_step"]


# ---------------------------------------------------------------------------- shipped scenarios
REALISM_SCENARIOS = ["identify-realistic", "payload-drop", "gusty", "rotor-loss"]


@pytest.mark.parametrize("name", REALISM_SCENARIOS)
def test_realism_scenarios_are_shipped(name):
    from pathlib import Path

    s = load_scenario(Path(__file__).resolve().parent.parent / "scenarios" / f"{name}.yaml")
    assert plant_io.wants_plant_io([s])


def test_a_sweep_varies_noise_seeds_wind_and_event_times_per_flight(tmp_path):
    from pathlib import Path

    from quadadapt.campaign.sweep import Sweep, run_chunk

    base = Path(__file__).resolve().parent.parent / "scenarios" / "payload-drop.yaml"
    drop = "{type: payload, t_s: %s, action: drop, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005]}"
    attach = "{type: payload, t_s: 0.0, action: attach, mass_kg: 0.1, inertia_kg_m2: [0.0015, 0.0015, 0.0005]}"
    path = tmp_path / "realism.yaml"
    path.write_text(f"""name: realism
base: {base}
overrides:
  simulation: {{duration_s: 0.6}}
  logging: {{rate_hz: 100, rerun: false}}
  sensors: {{type: realistic}}
  wind: {{dryden: {{wind_speed_6m_m_s: 3.0, altitude_m: 2.0}}}}
grid:
  seed: [1, 2]
  wind.constant_m_s: [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
  events: [[{attach}, {drop % 0.2}], [{attach}, {drop % 0.4}]]
chunk_size: 8
""")
    sweep = Sweep(path)
    sweep.check_batchable()
    summaries = run_chunk(sweep.flights)["summaries"]
    assert len(summaries) == 8
    drops = sorted({s["events"][1]["applied_at_s"] for s in summaries})
    assert drops == pytest.approx([0.2, 0.4])
    finals = {tuple(s["inertia_final_estimate_kg_m2"]) for s in summaries}
    assert len(finals) == 8  # every flight its own noise, wind and event time
