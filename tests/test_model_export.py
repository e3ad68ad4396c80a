"""The run folder's ``model.xml`` is the vehicle at the end of the flight: re-read, it compiles
to the model the flight ended with in every array (after every event type, and with none); and
the model a flight edits is the model MuJoCo would compile for those mass properties."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from quadadapt.config import build
from quadadapt.config.schema import load_scenario, parse_scenario
from quadadapt.events import plant as event_plant
from quadadapt.plant.vehicle import BODY, GroundTruth, Perturbation, build_model
from quadadapt.results.replay import scene_model
from quadadapt.results.run_folder import MODEL, run_scenario
from quadadapt.sim.flight import fly

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
BASE = {"name": "t", "trajectory": {"type": "circle", "radius_m": 0.5, "period_s": 4.0},
        "simulation": {"duration_s": 0.25, "timestep_s": 0.0005, "control_rate_hz": 1000.0},
        "logging": {"rate_hz": 1000.0, "rerun": False}}
OFFSET_PAYLOAD = {"type": "payload", "mass_kg": 0.1, "com_m": [0.02, -0.01, 0.005], "inertia_kg_m2": [1e-4, 2e-4, 3e-4]}
GYRO = {"sensors": {"type": "realistic", "gyro": {"bias_random_walk_rad_s2_sqrt_hz": 0.0}}}

CASES = {
    "no-events": {},
    "payload-attach-offset": {"events": [dict(OFFSET_PAYLOAD, t_s=0.1, action="attach")]},
    "payload-drop-offset": {"events": [dict(OFFSET_PAYLOAD, t_s=0.05, action="attach"),
                                       dict(OFFSET_PAYLOAD, t_s=0.15, action="drop", com_m=[-0.01, 0.02, 0.0])]},
    "payload-at-com": {"events": [{"type": "payload", "t_s": 0.0, "action": "attach", "mass_kg": 0.1,
                                   "com_m": [0, 0, 0], "inertia_kg_m2": [0.0015, 0.0015, 0.0005]},
                                  {"type": "payload", "t_s": 0.1, "action": "drop", "mass_kg": 0.1,
                                   "com_m": [0, 0, 0], "inertia_kg_m2": [0.0015, 0.0015, 0.0005]}]},
    "inertia-step": {"events": [{"type": "inertia_step", "t_s": 0.1, "inertia_scale": [1.2, 0.9, 1.1]}]},
    "rotor-loss": {"events": [{"type": "rotor_loss", "t_s": 0.1, "rotor": "rotor1", "fraction": 0.2}]},
    "gyro-bias-step": {**GYRO, "events": [{"type": "gyro_bias_step", "t_s": 0.1, "bias_rad_s": [0.02, 0.0, -0.01]}]},
    # A start off the body frame (CoM offset, products), ideal rotors, Euler; then every mass event.
    "general-start": {"vehicle": {"perturbation": {"com_offset_m": [0.004, -0.002, 0.001],
                                                   "products_kg_m2": [1e-4, -2e-5, 3e-5]}},
                      "rotors": {"mode": "ideal"}, "simulation": {**BASE["simulation"], "integrator": "euler"},
                      "events": [dict(OFFSET_PAYLOAD, t_s=0.05, action="attach"),
                                 {"type": "inertia_step", "t_s": 0.1, "inertia_scale": [1.1, 1.0, 0.95]},
                                 {"type": "rotor_loss", "t_s": 0.15, "rotor": "rotor4", "fraction": 0.5}]},
}


def _scenario(**changes):
    return parse_scenario({**BASE, **changes})


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {}
    for name in dir(model):
        if name.startswith("__"):
            continue
        a = getattr(model, name, None)
        if isinstance(a, np.ndarray) and a.dtype.kind in "fiub":
            out[name] = a
    return out


def _options(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    opt = model.opt
    return {name: np.asarray(getattr(opt, name)) for name in dir(opt)
            if not name.startswith("_") and np.asarray(getattr(opt, name)).dtype.kind in "fiub"}


def assert_same_model(again: mujoco.MjModel, flown: mujoco.MjModel) -> int:
    """Every numeric array and option of ``again`` equals ``flown``'s: integers exactly,
    floating point to 1e-12 relative (the compiler re-normalises quaternions); returns the count."""
    a, b = _arrays(again), _arrays(flown)
    assert a.keys() == b.keys()
    for source in ((a, b), (_options(again), _options(flown))):
        for name, x in source[0].items():
            y = source[1][name]
            assert x.shape == y.shape, name
            if x.dtype.kind == "f":
                np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-300, err_msg=name)
            else:
                np.testing.assert_array_equal(x, y, err_msg=name)
    return len(a)


@pytest.mark.parametrize("case", CASES)
def test_model_xml_reloads_to_the_model_the_flight_ended_with(case):
    r = fly(_scenario(**CASES[case]))
    assert r.diverged_reason is None
    flown = r.vehicle.model
    again = mujoco.MjModel.from_xml_string(r.vehicle.to_xml())
    assert assert_same_model(again, flown) > 300
    # The end, not the start: the reload's truth is the truth the summary reports.
    truth = GroundTruth.from_model(again)
    assert truth.mass_kg == r.vehicle.truth.mass_kg
    np.testing.assert_allclose(truth.com_m, r.vehicle.truth.com_m, rtol=0, atol=1e-17)
    np.testing.assert_allclose(truth.inertia_kg_m2, r.vehicle.truth.inertia_kg_m2, rtol=1e-12, atol=1e-18)


def test_the_events_reach_the_written_model():
    """The comparison above is not vacuous: the written model differs from the start model in
    what each event edits (mass, CoM and its site, axes, gain)."""
    start = build.build_vehicle(_scenario(**CASES["payload-attach-offset"])).model
    end = mujoco.MjModel.from_xml_string(fly(_scenario(**CASES["payload-attach-offset"])).vehicle.to_xml())
    b, site = end.body(BODY).id, end.site("com").id
    assert end.body_mass[b] == pytest.approx(start.body_mass[b] + 0.1, abs=1e-15)
    assert np.linalg.norm(end.body_ipos[b]) > 2e-3 and np.array_equal(start.body_ipos[b], np.zeros(3))
    assert not np.allclose(end.body_iquat[b], [1, 0, 0, 0], atol=1e-3)
    np.testing.assert_array_equal(end.site_pos[site], end.body_ipos[b])
    rotor = mujoco.MjModel.from_xml_string(fly(_scenario(**CASES["rotor-loss"])).vehicle.to_xml())
    gains = rotor.actuator_gainprm[[rotor.actuator(f"rotor{i}").id for i in range(1, 5)], 0]
    np.testing.assert_array_equal(gains, [0.8, 1.0, 1.0, 1.0])


def test_run_folder_model_xml_is_the_end_model_and_replays(tmp_path):
    """The file the run folder holds (not only Vehicle.to_xml), and replay's scene built on it."""
    s = _scenario(**CASES["payload-drop-offset"])
    run_scenario(s, tmp_path / "run")
    written = mujoco.MjModel.from_xml_path(str(tmp_path / "run" / MODEL))
    r = fly(s)  # the same scenario again: deterministic, so the same end model
    assert_same_model(written, r.vehicle.model)
    scene = scene_model(tmp_path / "run")
    assert scene.body(BODY).mass[0] == r.vehicle.model.body(BODY).mass[0]
    assert scene.camera("chase").id >= 0


def test_the_scene_model_exports_too():
    """The viewer's scene (floor, light, chase camera) re-reads equal as well: cameras and lights
    are written from the compiled model like the vehicle."""
    v = build_model(scene=True)
    assert v.model.ncam and v.model.nlight
    assert_same_model(mujoco.MjModel.from_xml_string(v.to_xml()), v.model)


def _qacc(model: mujoco.MjModel, qpos, qvel, ctrl, act) -> np.ndarray:
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, ctrl
    if model.na:
        d.act[:] = act
    mujoco.mj_forward(model, d)
    return d.qacc.copy()


def test_an_event_off_the_body_frame_simulates_what_the_compiler_would_build():
    """Oracle: after a payload at an offset CoM, the edited model's accelerations equal those of
    a vehicle compiled from scratch with the new mass properties. (A body compiled "simple" keeps
    a diagonal mass matrix that mj_setConst cannot widen: its angular acceleration was ~10 % off.)"""
    s = _scenario(events=[dict(OFFSET_PAYLOAD, t_s=0.1, action="attach")])
    assert build.needs_general_inertia([s])
    r = fly(s)
    m = r.vehicle.model
    truth = r.vehicle.truth
    i = truth.inertia_kg_m2
    fresh = build_model(s.nominal(), Perturbation(inertia_kg_m2=tuple(np.diag(i)), products_kg_m2=(i[0, 1], i[0, 2], i[1, 2]),
                                                  com_offset_m=tuple(truth.com_m), mass_kg=truth.mass_kg),
                        s.rotor_params(), timestep_s=s.simulation.timestep_s).model
    rng = np.random.default_rng(3)
    quat = rng.normal(size=4)
    qpos = np.r_[0.1, -0.2, 1.1, quat / np.linalg.norm(quat)]
    qvel = np.r_[0.3, -0.2, 0.1, 1.0, -2.0, 0.5]
    ctrl = np.r_[1.2, 1.5, 1.1, 1.4, 0.0, 0.0, 0.0]
    got, want = _qacc(m, qpos, qvel, ctrl, ctrl[:4]), _qacc(fresh, qpos, qvel, ctrl, ctrl[:4])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)


def test_a_simple_compiled_body_refuses_an_edit_off_its_frame():
    """The guard: without the general mass matrix, the edit is refused, not simulated wrongly."""
    v = build_model()
    d = v.new_data()
    props = event_plant.MassProperties.of(v.truth)
    moved = event_plant.with_payload(props, 0.1, [0.02, 0.0, 0.0], [1e-4, 1e-4, 1e-4], 1)
    with pytest.raises(RuntimeError, match="general_inertia"):
        event_plant.apply_mass_properties(v.model, d, moved)
    at_com = event_plant.with_payload(props, 0.1, [0.0, 0.0, 0.0], [1e-4, 1e-4, 1e-4], 1)
    event_plant.apply_mass_properties(v.model, d, at_com)  # stays in the body frame: allowed
    assert v.model.body_mass[v.model.body(BODY).id] == pytest.approx(0.62, abs=1e-15)


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_scenarios_keep_their_compiled_form(path):
    """No shipped event leaves the body frame, so every shipped model (and its numbers) is as
    it was: the general form is only for the flights that need it."""
    assert not build.needs_general_inertia([load_scenario(path)])


def test_needs_general_inertia_follows_the_events():
    at_com = {"type": "payload", "t_s": 0.1, "action": "attach", "mass_kg": 0.1, "com_m": [0, 0, 0],
              "inertia_kg_m2": [1e-4, 1e-4, 1e-4]}
    assert not build.needs_general_inertia([_scenario(events=[at_com])])
    assert build.needs_general_inertia([_scenario(events=[at_com, dict(OFFSET_PAYLOAD, t_s=0.2, action="attach")])])
    assert not build.needs_general_inertia([_scenario(**CASES["inertia-step"])])
    assert not build.needs_general_inertia([_scenario(**CASES["rotor-loss"])])
    # One flight of a batch is enough to make the batch's model general.
    assert build.needs_general_inertia([_scenario(), _scenario(**CASES["payload-attach-offset"])])


# ---------------------------------------------------------------------------- property-based
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_small = st.floats(-0.03, 0.03, allow_nan=False)


@st.composite
def _moments(draw, low: float = 5e-5, high: float = 2e-3) -> tuple[float, float, float]:
    """Principal moments of a physical body (each at most the sum of the other two)."""
    a, b = draw(st.floats(low, high)), draw(st.floats(low, high))
    return a, b, draw(st.floats(max(abs(a - b), low), a + b))


_event = st.one_of(
    st.builds(lambda m, c, i, attach: ("payload", m, c, i, 1 if attach else -1),
              st.floats(0.005, 0.15), st.tuples(_small, _small, _small), _moments(), st.booleans()),
    st.builds(lambda s: ("inertia_step", s), st.tuples(*[st.floats(0.8, 1.25)] * 3)),
    st.builds(lambda r, f: ("rotor_loss", r, f), st.sampled_from(["rotor1", "rotor2", "rotor3", "rotor4"]),
              st.floats(0.0, 0.9)),
)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(com=st.tuples(*[st.sampled_from([0.0, 0.004, -0.01])] * 3),
       products=st.sampled_from([(0.0, 0.0, 0.0), (1e-4, -2e-5, 3e-5)]),
       mode=st.sampled_from(["ideal", "limited"]), integrator=st.sampled_from(["euler", "rk4", "implicitfast"]),
       events=st.lists(_event, min_size=1, max_size=3))
def test_any_sequence_of_events_exports_and_simulates_as_compiled(com, products, mode, integrator, events):
    """Any start and any sequence of mass and rotor events, applied as a flight applies them: the
    exported model re-reads to the edited one, and the edited one accelerates as a vehicle
    compiled from scratch with the final mass properties and gains."""
    from quadadapt.plant.vehicle import RotorParams

    perturbation = Perturbation(com_offset_m=com, products_kg_m2=products, inertia_scale=(1.2, 1.1, 0.9))
    rotors = RotorParams(mode=mode)
    start = build_model(None, perturbation, rotors, integrator=integrator)
    props = [event_plant.MassProperties.of(start.truth)]
    try:
        for e in events:
            if e[0] == "payload":
                props.append(event_plant.with_payload(props[-1], e[1], e[2], e[3], e[4]))
            elif e[0] == "inertia_step":
                props.append(event_plant.with_inertia_scale(props[-1], e[1]))
    except ValueError:  # an unphysical result (a heavier drop, a broken triangle): refused, not exported
        assume(False)
    general = any(not event_plant.in_body_frame(p) for p in props[1:])
    v = build_model(None, perturbation, rotors, integrator=integrator, general_inertia=general)
    d = v.new_data()
    k = 1
    for e in events:
        if e[0] == "rotor_loss":
            event_plant.scale_rotor(v.model, e[1], 1.0 - e[2])
        else:
            event_plant.apply_mass_properties(v.model, d, props[k])
            k += 1
    again = mujoco.MjModel.from_xml_string(v.to_xml())
    assert_same_model(again, v.model)
    # The physics oracle: the same vehicle compiled from scratch.
    end = props[-1]
    i = end.inertia_kg_m2
    fresh = build_model(None, Perturbation(inertia_kg_m2=tuple(np.diag(i)), products_kg_m2=(i[0, 1], i[0, 2], i[1, 2]),
                                           com_offset_m=tuple(end.com_m), mass_kg=end.mass_kg),
                        rotors, integrator=integrator).model
    fresh.actuator_gainprm[:] = v.model.actuator_gainprm
    qpos = np.r_[0.1, -0.2, 1.1, 0.9, 0.1, -0.3, 0.2]
    qpos[3:] /= np.linalg.norm(qpos[3:])
    qvel = np.r_[0.3, -0.2, 0.1, 1.0, -2.0, 0.5]
    ctrl = np.r_[1.2, 1.5, 1.1, 1.4, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(_qacc(v.model, qpos, qvel, ctrl, ctrl[:4]), _qacc(fresh, qpos, qvel, ctrl, ctrl[:4]),
                               rtol=1e-9, atol=1e-10)
