"""The plant against physics it did not compute itself (issue: the vehicle)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from quadadapt import ParameterError, Perturbation, RotorParams, VehicleParams, build_model
from quadadapt.control.mixer import rotor_layout
from quadadapt.plant.vehicle import DRAG_ACTUATORS, ROTORS, SCENE_XML, VEHICLE_XML, nominal_mixer

IDEAL = RotorParams(mode="ideal")


def _quat_from_axis_angle(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle_rad / 2)], math.sin(angle_rad / 2) * axis])


def _rot(quat_wxyz):
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, float))
    return mat.reshape(3, 3)


@pytest.mark.parametrize("quat", [[1, 0, 0, 0], _quat_from_axis_angle([0.3, -0.5, 0.8], 1.1)])
@pytest.mark.parametrize("rotor", range(4))
def test_each_rotor_wrench_equals_mixer_column(rotor, quat):
    """Acceptance 1: one rotor at 1 N; MuJoCo's generalized actuator force on the free joint is
    [world force, body torque]; compare it to column `rotor` of the SPEC's reading of (6)."""
    p = VehicleParams()
    vehicle = build_model(p, rotors=IDEAL)
    data = vehicle.new_data(keyframe=None)
    data.qpos[3:7] = quat
    data.ctrl[:] = 0.0
    data.ctrl[vehicle.rotor_ids[rotor]] = 1.0
    mujoco.mj_forward(vehicle.model, data)
    force_body = _rot(quat).T @ data.qfrc_actuator[0:3]
    torque_body = data.qfrc_actuator[3:6]
    a = p.arm_length_m * math.sqrt(2) / 2
    c = p.rotor_drag_factor_d / p.thrust_factor_b
    spec_6 = np.array(
        [[1, 1, 1, 1], [a, -a, -a, a], [a, a, -a, -a], [c, -c, c, -c]]
    )  # SPEC §2: the oracle, typed from the text, not derived
    wrench = np.concatenate([[force_body[2]], torque_body])
    np.testing.assert_allclose(force_body[:2], 0.0, atol=1e-9)
    np.testing.assert_allclose(wrench, spec_6[:, rotor], atol=1e-9)
    np.testing.assert_allclose(nominal_mixer(p, IDEAL).matrix[:, rotor], spec_6[:, rotor], atol=1e-12)


def test_mixer_inverse_and_yaw_decoupling():
    p = VehicleParams()
    mixer = nominal_mixer(p, IDEAL)
    np.testing.assert_allclose(mixer.matrix @ mixer.inverse, np.eye(4), atol=1e-12)
    # A pure yaw torque changes neither collective thrust nor roll and pitch torque.
    f = mixer.thrusts_for(np.array([[0.0, 0.0, 0.0, 0.01]]))
    np.testing.assert_allclose(mixer.wrench_of(f)[0, :3], 0.0, atol=1e-15)


def test_hover_keyframe_balances_weight_and_holds():
    """Acceptance 2."""
    vehicle = build_model(rotors=IDEAL, timestep_s=1e-3)
    data = vehicle.new_data("hover")
    assert data.ctrl[vehicle.rotor_ids].sum() == pytest.approx(vehicle.truth.mass_kg * 9.8, rel=1e-12)
    start = data.qpos[:3].copy()
    mujoco.mj_step(vehicle.model, data, nstep=5000)
    assert np.linalg.norm(data.qpos[:3] - start) < 1e-3


def test_hover_keyframe_holds_with_lagged_rotors():
    vehicle = build_model(timestep_s=1e-3)
    data = vehicle.new_data("hover")
    start = data.qpos[:3].copy()
    mujoco.mj_step(vehicle.model, data, nstep=5000)
    np.testing.assert_allclose(vehicle.rotor_forces_n(data).sum(), 0.52 * 9.8, rtol=1e-12)
    assert np.linalg.norm(data.qpos[:3] - start) < 1e-3


def _free_flight(vehicle, qvel0, seconds):
    data = vehicle.new_data(keyframe=None)
    vehicle.model.opt.gravity[:] = 0.0
    data.ctrl[:] = 0.0
    data.qvel[:] = qvel0
    n = int(round(seconds / vehicle.model.opt.timestep))
    return data, n


@pytest.mark.parametrize("integrator,rtol", [("rk4", 1e-6), ("euler", 1e-3), ("implicitfast", 1e-3)])
def test_drag_decays_velocity_exponentially(integrator, rtol):
    """Acceptance 3: rotors off, gravity off, v(t) = v0·exp(-kt/m·t)."""
    vehicle = build_model(rotors=IDEAL, timestep_s=1e-4, integrator=integrator)
    v0 = np.array([2.0, -1.0, 0.5])
    data, n = _free_flight(vehicle, np.concatenate([v0, np.zeros(3)]), 3.0)
    rate = 0.95 / 0.52
    worst = 0.0
    for _ in range(30):
        mujoco.mj_step(vehicle.model, data, nstep=n // 30)
        expected = v0 * math.exp(-rate * data.time)
        worst = max(worst, np.max(np.abs(data.qvel[:3] - expected) / np.abs(expected)))
    assert data.time == pytest.approx(3.0)
    assert worst < rtol


def test_drag_acts_at_the_com_and_only_on_translation():
    vehicle = build_model(rotors=IDEAL, perturbation=Perturbation(com_offset_m=(0.02, -0.01, 0.005)))
    data, _ = _free_flight(vehicle, [1.0, 2.0, 3.0, 0, 0, 0], 0)
    mujoco.mj_forward(vehicle.model, data)
    drag_force = data.actuator_force[[vehicle.model.actuator(n).id for n in DRAG_ACTUATORS]]
    np.testing.assert_allclose(drag_force, -0.95 * np.array([1.0, 2.0, 3.0]), rtol=1e-12)


def test_torque_free_precession_matches_closed_form():
    """Acceptance 4: Ix = Iy; p, q rotate at Ω = (Iz − Ix)/Ix·r0, r constant. Matching this
    also shows qvel's angular part is in body axes (in world axes ω would be constant instead)."""
    vehicle = build_model(rotors=IDEAL, timestep_s=1e-4, integrator="rk4")
    ix, _, iz = vehicle.truth.diag_kg_m2
    p0, q0, r0 = 0.7, -0.4, 3.0
    data, n = _free_flight(vehicle, [0, 0, 0, p0, q0, r0], 2.0)
    omega = (iz - ix) / ix * r0
    worst = 0.0
    for _ in range(40):
        mujoco.mj_step(vehicle.model, data, nstep=n // 40)
        t = data.time
        expected = [p0 * math.cos(omega * t) - q0 * math.sin(omega * t),
                    p0 * math.sin(omega * t) + q0 * math.cos(omega * t), r0]
        worst = max(worst, np.max(np.abs(data.qvel[3:6] - expected)))
    assert data.time == pytest.approx(2.0)
    assert worst < 1e-6


def test_ground_truth_is_read_back_from_the_compiled_model():
    """Acceptance 5 (first half): every perturbed quantity, as MuJoCo compiled it."""
    pert = Perturbation(
        inertia_scale=(1.4, 1.25, 1.2),
        products_kg_m2=(3e-4, -1e-4, 2e-4),
        com_offset_m=(0.01, -0.005, 0.002),
        mass_scale=1.1,
    )
    vehicle = build_model(perturbation=pert)
    model = vehicle.model
    b = model.body("quadrotor").id
    expected = pert.inertia_tensor(VehicleParams())
    np.testing.assert_allclose(vehicle.truth.inertia_kg_m2, expected, atol=1e-15)
    assert vehicle.truth.mass_kg == pytest.approx(0.52 * 1.1, rel=1e-15)
    np.testing.assert_allclose(vehicle.truth.com_m, [0.01, -0.005, 0.002], atol=1e-15)
    # The truth comes from mjModel, not from the request: edit the model and it follows.
    model.body_mass[b] = 0.7
    from quadadapt import GroundTruth

    assert GroundTruth.from_model(model).mass_kg == 0.7


def test_absolute_inertia_overrides_scale():
    vehicle = build_model(perturbation=Perturbation(inertia_scale=(2, 2, 2), inertia_kg_m2=(0.01, 0.011, 0.015)))
    np.testing.assert_allclose(vehicle.truth.diag_kg_m2, [0.01, 0.011, 0.015], rtol=1e-15)


@pytest.mark.parametrize(
    "make,fragment",
    [
        (lambda: Perturbation(mass_kg=-0.1), "vehicle.perturbation.mass_kg: must be a positive number, got -0.1"),
        (lambda: build_model(perturbation=Perturbation(inertia_kg_m2=(0.003, 0.003, 0.0129))),
         "vehicle.perturbation.inertia_kg_m2: breaks the triangle inequality Ix + Iy >= Iz (0.003 + 0.003 < 0.0129"),
        (lambda: build_model(perturbation=Perturbation(products_kg_m2=(0.02, 0.0, 0.0))),
         "vehicle.perturbation.inertia_kg_m2: tensor is not positive definite"),
        (lambda: VehicleParams(mass_kg=0.0), "vehicle.mass_kg: must be a positive number, got 0.0"),
        (lambda: RotorParams(mode="fast"), "rotors.mode: must be 'ideal' or 'limited', got 'fast'"),
    ],
)
def test_impossible_vehicles_are_rejected_with_one_line(make, fragment):
    """Acceptance 5 (second half)."""
    with pytest.raises(ParameterError) as info:
        make()
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message


def test_motor_lag_reaches_63_percent_at_tau():
    """Acceptance 6."""
    tau = 0.02
    vehicle = build_model(rotors=RotorParams(mode="limited", tau_m_s=tau), timestep_s=1e-4)
    data = vehicle.new_data("hover")
    vehicle.model.opt.gravity[:] = 0.0
    mujoco.mj_forward(vehicle.model, data)
    f0 = vehicle.rotor_forces_n(data)[0]
    assert f0 == pytest.approx(0.52 * 9.8 / 4)
    step = 1.5
    clipped = vehicle.set_rotor_thrusts(data, np.full(4, f0 + step))
    assert not clipped.any()
    mujoco.mj_step(vehicle.model, data, nstep=int(round(tau / 1e-4)))
    mujoco.mj_forward(vehicle.model, data)  # actuator_force is evaluated at the start of a step
    fraction = (vehicle.rotor_forces_n(data)[0] - f0) / step
    assert fraction == pytest.approx(1 - math.exp(-1), abs=0.02)


@pytest.mark.parametrize("integrator", ["euler", "rk4", "implicit", "implicitfast"])
def test_motor_lag_is_the_first_order_lag_for_every_integrator(integrator):
    """The motor state follows f + (f0 − f)·exp(−t/τ) for a held command, with the control
    period's step (RK4 once ran τ + h/2 with filterexact: 20.25 ms for 20 ms)."""
    tau, h = 0.02, 5e-4
    vehicle = build_model(rotors=RotorParams(mode="limited", tau_m_s=tau), timestep_s=h, integrator=integrator)
    data = vehicle.new_data("hover")
    vehicle.model.opt.gravity[:] = 0.0
    f0 = float(data.act[vehicle.rotor_act_adr[0]])
    target = f0 + 1.5
    vehicle.set_rotor_thrusts(data, np.full(4, target))
    for k in range(1, 121):
        mujoco.mj_step(vehicle.model, data)
        expected = target + (f0 - target) * math.exp(-k * h / tau)
        assert data.act[vehicle.rotor_act_adr[0]] == pytest.approx(expected, abs=1e-8), k


def test_out_of_range_commands_are_clipped_and_reported():
    vehicle = build_model(rotors=RotorParams(mode="limited", f_max_n=3.0, tau_m_s=0.0))
    data = vehicle.new_data("hover")
    clipped = vehicle.set_rotor_thrusts(data, np.array([-1.0, 1.0, 3.5, 3.0]))
    np.testing.assert_array_equal(clipped, [True, False, True, False])
    mujoco.mj_forward(vehicle.model, data)
    np.testing.assert_allclose(vehicle.rotor_forces_n(data), [0.0, 1.0, 3.0, 3.0])


def test_ideal_rotors_accept_either_sign():
    vehicle = build_model(rotors=IDEAL)
    data = vehicle.new_data("hover")
    assert not vehicle.set_rotor_thrusts(data, np.array([-2.0, 10.0, 0.5, 1.0])).any()
    mujoco.mj_forward(vehicle.model, data)
    np.testing.assert_allclose(vehicle.rotor_forces_n(data), [-2.0, 10.0, 0.5, 1.0])


def _all_names(model):
    kinds = [
        (model.nbody, mujoco.mjtObj.mjOBJ_BODY, 1),  # the world body is named "world"
        (model.njnt, mujoco.mjtObj.mjOBJ_JOINT, 0),
        (model.ngeom, mujoco.mjtObj.mjOBJ_GEOM, 0),
        (model.nsite, mujoco.mjtObj.mjOBJ_SITE, 0),
        (model.nu, mujoco.mjtObj.mjOBJ_ACTUATOR, 0),
        (model.nsensor, mujoco.mjtObj.mjOBJ_SENSOR, 0),
        (model.ncam, mujoco.mjtObj.mjOBJ_CAMERA, 0),
        (model.nlight, mujoco.mjtObj.mjOBJ_LIGHT, 0),
        (model.nkey, mujoco.mjtObj.mjOBJ_KEY, 0),
    ]
    for count, obj, start in kinds:
        for i in range(start, count):
            yield obj, i, mujoco.mj_id2name(model, obj, i)


@pytest.mark.parametrize("path", [VEHICLE_XML, SCENE_XML])
def test_every_element_named_and_random_commands_raise_no_warning(path):
    """Acceptance 7: deterministic random rotor commands for 1 s, then no MuJoCo warning."""
    model = mujoco.MjModel.from_xml_path(str(path))
    unnamed = [(obj, i) for obj, i, name in _all_names(model) if not name]
    assert not unnamed
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    rng = np.random.default_rng(1234)
    rotor_ids = [model.actuator(n).id for n in ROTORS]
    lo, hi = model.actuator_ctrlrange[rotor_ids].T
    steps_per_cmd = int(round(0.01 / model.opt.timestep))
    for _ in range(100):
        data.ctrl[rotor_ids] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, nstep=steps_per_cmd)
    assert data.time == pytest.approx(1.0)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))


def test_shipped_xml_is_the_nominal_vehicle():
    """The file a viewer opens and the builder's nominal model are the same vehicle."""
    shipped = mujoco.MjModel.from_xml_path(str(VEHICLE_XML))
    built = build_model().model
    for name in ("body_mass", "body_inertia", "body_ipos", "site_pos", "actuator_gear", "actuator_dynprm",
                 "actuator_ctrlrange", "actuator_biasprm", "key_ctrl", "key_act", "key_qpos"):
        np.testing.assert_allclose(getattr(shipped, name), getattr(built, name), atol=1e-12, err_msg=name)
    positions, _ = rotor_layout(0.205)
    np.testing.assert_allclose(shipped.site_pos[[shipped.site(n).id for n in ROTORS]], positions, atol=1e-15)


def test_model_xml_is_the_model_that_flew():
    """model.xml re-read compiles to the same model, to 1e-12 in every floating-point field."""
    vehicle = build_model(None, Perturbation(inertia_scale=(1.4, 1.3, 0.7), products_kg_m2=(1e-4, 2e-5, -3e-5),
                                             com_offset_m=(0.01, -0.003, 0.002), mass_scale=1.1),
                          RotorParams(tau_m_s=0.023), timestep_s=3e-4)
    again = mujoco.MjModel.from_xml_string(vehicle.to_xml())
    compared = 0
    for name in dir(vehicle.model):
        a = getattr(vehicle.model, name, None)
        if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.size:
            np.testing.assert_allclose(getattr(again, name), a, rtol=0, atol=1e-12, err_msg=name)
            compared += 1
    assert compared > 50
    assert again.opt.timestep == vehicle.model.opt.timestep
