"""The one bridge from a scenario (configuration) to the objects a flight is made of: the
compiled vehicle, the control law, the estimators, the starting state, the sensor stage and the
wind. Single flights get float components; a batch of N gets (N,) arrays where its flights differ.
Below config/, the stages are built from here and never read a Scenario themselves.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from quadadapt.control.kinematics import j2_inverse, quat_from_euler_zyx
from quadadapt.control.law import ControlLaw, ControlLawGains, DelayCompensation, outer_loop
from quadadapt.control.mixer import Mixer
from quadadapt.control.xp import ARRAY, FLOAT
from quadadapt.disturbances.wind import ConstantWind, DiscreteGust, DrydenTurbulence, WindField
from quadadapt.estimators.base import Estimator
from quadadapt.estimators.gate import TrustGate, TrustGateParams
from quadadapt.estimators.guard import unguarded
from quadadapt.estimators.paper import PaperLaw, PaperLawParams
from quadadapt.estimators.zoo import ZOO
from quadadapt.events import plant as event_plant
from quadadapt.plant.vehicle import GroundTruth, Vehicle, build_model, nominal_mixer
from quadadapt.sensors.attitude import MahonyFilter, NoisyOrientation
from quadadapt.sensors.imu import Accelerometer, Gyro
from quadadapt.sensors.mocap import Mocap
from quadadapt.sensors.stage import RealisticSensors
from quadadapt.config.schema import CONTROL_ROLE
from quadadapt.config import Scenario, to_plain


def needs_general_inertia(scenarios: Sequence[Scenario]) -> bool:
    """Whether any scenario's events move the CoM off the body origin or turn the principal
    axes (the model must then be compiled with a general mass matrix: build_model's
    ``general_inertia``)."""
    for s in scenarios:
        nominal, p = s.nominal(), s.perturbation()
        start = event_plant.MassProperties(p.mass(nominal), np.array(p.com_offset_m, dtype=float), p.inertia_tensor(nominal))
        if event_plant.moves_inertial_frame(start, s.events):
            return True
    return False


def build_vehicle(scenario: Scenario, general_inertia: bool | None = None) -> Vehicle:
    """The true vehicle the scenario describes, compiled; ``general_inertia`` (None: what this
    scenario's events need, :func:`needs_general_inertia`) as in build_model."""
    sim = scenario.simulation
    if general_inertia is None:
        general_inertia = needs_general_inertia([scenario])
    return build_model(scenario.nominal(), scenario.perturbation(), scenario.rotor_params(),
                       timestep_s=sim.timestep_s, integrator=sim.integrator, general_inertia=general_inertia)


def controller_mixer(scenario: Scenario) -> Mixer:
    """The mixer the controller uses: nominal geometry, the rotors' thrust range."""
    return nominal_mixer(scenario.nominal(), scenario.rotor_params())


def _stack(values: Sequence, xp):
    """One component: a float for one flight, an (N,) array for a batch (a float if all equal)."""
    if xp is FLOAT:
        return float(values[0])
    arr = np.asarray(values, dtype=float)
    return float(arr[0]) if np.all(arr == arr[0]) else arr


def _vec(rows: Sequence[Sequence[float]], xp) -> tuple:
    return tuple(_stack([r[i] for r in rows], xp) for i in range(3))


def _per_flight(rows: Sequence[Sequence[float]], xp) -> tuple:
    """Like :func:`_vec`, but for a batch one (N,) array per component even when every flight
    holds the same value: an estimator sizes its per-flight state from what it is reset with."""
    if xp is FLOAT:
        return _vec(rows, xp)
    return tuple(np.array([r[i] for r in rows], dtype=float) for i in range(3))


def law_gains(scenarios: Sequence[Scenario], xp=FLOAT) -> ControlLawGains:
    """The control law's gains of one scenario (FLOAT) or stacked for a batch (ARRAY)."""
    c = [s.controller for s in scenarios]
    first = c[0]
    return ControlLawGains(
        kp=_vec([x.kp for x in c], xp), kd=_vec([x.kd for x in c], xp), k_eta=_vec([x.k_eta for x in c], xp),
        angle_filter_wn_rad_s=first.angle_filter.wn_rad_s, angle_filter_zeta=first.angle_filter.zeta,
        rate_filter_wn_rad_s=first.rate_filter.wn_rad_s, rate_filter_zeta=first.rate_filter.zeta,
        alpha=_stack([x.alpha for x in c], xp),
        tilt_limit_rad=None if first.tilt_limit_deg is None else math.radians(first.tilt_limit_deg),
    )


def projection_box(scenarios: Sequence[Scenario], sections: Sequence) -> tuple[list, list]:
    """Per flight, the paper's law's projection box (kg·m², (3,) each): ``sections``'
    projection scales × the nominal inertia (the paper's law and the trust gate both use it)."""
    nominal = [np.array(s.vehicle.nominal.inertia_kg_m2) for s in scenarios]
    return ([n * x.projection.inertia_min_scale for n, x in zip(nominal, sections)],
            [n * x.projection.inertia_max_scale for n, x in zip(nominal, sections)])


def paper_params(scenarios: Sequence[Scenario], xp=FLOAT, sections: Sequence | None = None) -> PaperLawParams:
    """The paper's law as the controller section configures it (the control-role estimator), or
    as ``sections`` (one PaperEstimatorSection per flight) configure a shadow copy."""
    c = [s.controller for s in scenarios] if sections is None else list(sections)
    lower, upper = projection_box(scenarios, c)
    first = c[0]
    adapt = scenarios[0].controller.variant == "adaptive" if sections is None else True
    return PaperLawParams(
        gamma1=_stack([x.gamma1 for x in c], xp), gamma2=_stack([x.gamma2 for x in c], xp), law=first.law,
        adapt=adapt, projection=first.projection.enabled,
        inertia_min_kg_m2=_vec(lower, xp), inertia_max_kg_m2=_vec(upper, xp),
        w1_bound=_stack([x.projection.w1_bound for x in c], xp), pause_on_saturation=first.pause_on_saturation,
        sigma_1_s=first.robust.sigma_1_s, e_mod_gain=first.robust.e_mod_gain,
        dead_zone_rad_s=first.robust.dead_zone_rad_s, consistent_projection=first.projection.consistent,
    )


# Schema fields of a zoo section that are not constructor arguments of its estimator.
_NOT_ARGUMENTS = {"type", "name", "torque", "expect_error_pct"}


def _zoo_estimator(section, scenario: Scenario) -> Estimator:
    """A zoo estimator from its scenario section; ``torque: lagged`` models the rotors' lag with
    the nominal motor time constant (unless tau_motor_s is given)."""
    kwargs = {k: v for k, v in to_plain(section).items() if k not in _NOT_ARGUMENTS}
    if section.torque == "lagged":
        rotors = scenario.rotors
        nominal_tau = rotors.tau_m_s if rotors.mode == "limited" and rotors.tau_m_s > 0 else None
        kwargs["tau_motor_s"] = section.tau_motor_s if section.tau_motor_s is not None else nominal_tau
    else:
        kwargs["tau_motor_s"] = None
    if kwargs.get("lag_start") and kwargs["tau_motor_s"] is None:
        kwargs["lag_start"] = False  # torque: lagged on ideal rotors: no lag, so no lag start to estimate
    est = ZOO[section.type](**kwargs)
    est.name = section.name
    return est


def custom_estimator(section, index: int | None = None) -> Estimator:
    """A user's estimator class (``type: custom``) built with its params, behind a guard
    (estimators/guard.py): its failures are one line naming ``estimators[index]``."""
    from quadadapt.estimators.zoo import build_user_estimator

    return build_user_estimator(section.class_path, section.params, section.name, index)


def estimators(scenarios: Sequence[Scenario], truths: Sequence[GroundTruth], xp=FLOAT) -> tuple[Estimator, list[Estimator]]:
    """(the control-role estimator, the shadow estimators), each reset to its starting
    estimates. Every flight of a batch shares the estimators section (checked by the batch)."""
    first = scenarios[0]
    starts = [starting_estimates(s, t) for s, t in zip(scenarios, truths)]
    plain = [scenario.initial_estimates() for scenario in scenarios]
    built: dict[str, Estimator] = {}
    for i, section in enumerate(first.estimators):
        if section.type == "paper":
            est = PaperLaw(paper_params(scenarios, xp, [s.estimators[i] for s in scenarios]), xp, name=section.name)
        elif section.type == "custom":
            est = custom_estimator(section, i)
        else:
            est = _zoo_estimator(section, first)
        est.reset(_per_flight([w1 for w1, _ in plain], xp), _per_flight([w2 for _, w2 in plain], xp))
        built[section.name] = est
    # The control role by the rule, never by a name: controller.estimator is either the
    # controller section's own law (CONTROL_ROLE) or the name of a shadow it promotes. (The schema
    # refuses a shadow named CONTROL_ROLE; a record built around it still flies the section's law.)
    chosen = first.controller.estimator
    if chosen == CONTROL_ROLE:
        control = PaperLaw(paper_params(scenarios, xp), xp, name=CONTROL_ROLE)
        control.reset(_vec([w1 for w1, _ in starts], xp), _vec([w2 for _, w2 in starts], xp))
    else:
        control = built.pop(chosen)
    return control, list(built.values())


def delay_compensation(scenario: Scenario) -> DelayCompensation | None:
    """The law's forward model through the actuation delay (None: off): ``periods`` null takes
    actuation.delay_periods; the model's inertia is the nominal vehicle's, its motor lag the
    nominal rotors' time constant (limited rotors with ``motor_lag``)."""
    dc = scenario.controller.delay_compensation
    if dc is None:
        return None
    rotors = scenario.rotors
    tau = rotors.tau_m_s if dc.motor_lag and rotors.mode == "limited" else 0.0
    periods = dc.periods if dc.periods is not None else scenario.actuation.delay_periods
    return DelayCompensation(periods=int(periods), inertia_kg_m2=tuple(scenario.nominal().inertia_kg_m2),
                             motor_tau_s=float(tau), attitude=dc.attitude, use_estimate=dc.model == "estimate")


def control_law(scenarios: Sequence[Scenario], xp=FLOAT) -> ControlLaw:
    nominal = scenarios[0].nominal()
    return ControlLaw(law_gains(scenarios, xp), controller_mixer(scenarios[0]), mass_kg=nominal.mass_kg,
                      drag_kt=nominal.drag_kt_n_s_m, gravity_m_s2=nominal.gravity_m_s2,
                      dt_s=scenarios[0].control_dt_s, xp=xp, delay=delay_compensation(scenarios[0]))


def trust_gate(scenarios: Sequence[Scenario], control: Estimator) -> TrustGate | None:
    """The gate between a control-role estimator other than the paper's law and the control law
    (estimators/gate.py), or None (the paper's law, or controller.trust_gate.enabled false)."""
    first = scenarios[0]
    section = first.controller.trust_gate
    if isinstance(unguarded(control), PaperLaw) or not section.enabled:
        return None
    starts = [s.initial_estimates() for s in scenarios]
    lower, upper = projection_box(scenarios, [s.controller for s in scenarios])
    params = TrustGateParams(enabled=True, ci95_rel_max=section.ci95_rel_max)
    return TrustGate(len(scenarios), params, np.stack([w for w, _ in starts]), np.stack([i for _, i in starts]),
                     np.stack(lower), np.stack(upper))


def starting_estimates(scenario: Scenario, truth: GroundTruth) -> tuple[np.ndarray, np.ndarray]:
    """(Ŵ1(0), Ŵ2(0)) for a flight: the scenario's, or the truth for the ``fixed-true`` baseline."""
    if scenario.controller.variant == "fixed-true":
        return truth.w1, truth.diag_kg_m2
    return scenario.initial_estimates()


def initial_state(scenario: Scenario, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """(position, velocity (world), quaternion wxyz, body rates, initial collective thrust N).

    With ``attitude: trajectory`` the start is consistent with the reference: the attitude the
    outer loop asks for at t = 0 and the body rates of the desired yaw rate (plus any rates the
    scenario adds)."""
    init = scenario.initial_state
    ref = scenario.trajectory_fn()(0.0)
    nominal = scenario.nominal()
    pos = np.array(init.position_m) if init.position_m is not None else ref.pos_m.copy()
    vel = np.array(init.velocity_m_s) if init.velocity_m_s is not None else ref.vel_m_s.copy()
    zero = (0.0, 0.0, 0.0)

    def one(v):
        return tuple(np.array([x]) for x in v)

    _, (phi_d, theta_d), norm = outer_loop(ARRAY, one(pos), one(vel), one(ref.pos_m), one(ref.vel_m_s),
                                           one(ref.acc_m_s2), np.array([ref.yaw_rad]), zero, zero, nominal.mass_kg,
                                           nominal.drag_kt_n_s_m, nominal.gravity_m_s2)
    nu = np.array(init.body_rates_rad_s)
    if init.attitude == "trajectory":
        euler = np.array([phi_d[0], theta_d[0], ref.yaw_rad])
        # Consistent with the reference: the body rates that turn the heading at ψ̇d(0).
        nu = nu + j2_inverse(euler[None])[0] @ np.array([0.0, 0.0, ref.yaw_rate_rad_s])
    elif init.attitude == "level":
        euler = np.array([0.0, 0.0, ref.yaw_rad])
    else:
        euler = np.array(init.euler_rad)
    if init.random_body_rates_rad_s > 0:
        nu = nu + rng.uniform(-init.random_body_rates_rad_s, init.random_body_rates_rad_s, 3)
    return pos, vel, quat_from_euler_zyx(euler), nu, float(nominal.mass_kg * norm[0])


def initial_rotor_thrust(u0_n: float, max_thrust_n: float | None) -> float:
    """Per-rotor thrust for a start at collective thrust u0 (N), within the rotors' range."""
    per_rotor = u0_n / 4.0
    if max_thrust_n is not None:
        per_rotor = min(max(per_rotor, 0.0), max_thrust_n)
    return per_rotor


# ---------------------------------------------------------------------------- realism (issue 11)
def build_sensors(scenario: Scenario) -> RealisticSensors | None:
    """The sensor stage a scenario describes (None for identity sensors)."""
    s = scenario.sensors
    if s.type == "identity":
        return None
    g, a, att, mc = s.gyro, s.accel, s.attitude, s.mocap
    gyro = Gyro(noise_density_rad_s_sqrt_hz=g.noise_density_rad_s_sqrt_hz,
                bias_random_walk_rad_s2_sqrt_hz=g.bias_random_walk_rad_s2_sqrt_hz,
                initial_bias_rad_s=g.initial_bias_rad_s, initial_bias_std_rad_s=g.initial_bias_std_rad_s,
                scale_factor_error=g.scale_factor_error) if g.enabled else None
    accel = Accelerometer(noise_density_m_s2_sqrt_hz=a.noise_density_m_s2_sqrt_hz,
                          bias_random_walk_m_s3_sqrt_hz=a.bias_random_walk_m_s3_sqrt_hz,
                          initial_bias_m_s2=a.initial_bias_m_s2, initial_bias_std_m_s2=a.initial_bias_std_m_s2,
                          scale_factor_error=a.scale_factor_error) if a.enabled else None
    mocap = Mocap(rate_hz=mc.rate_hz, noise_std_m=mc.noise_std_m, latency_s=mc.latency_s,
                  velocity_cutoff_hz=mc.velocity_cutoff_hz) if mc.enabled else None
    return RealisticSensors(
        gyro=gyro, accel=accel, attitude=att.source,
        mahony=MahonyFilter(kp_rad_s=att.kp_rad_s, ki_rad_s2=att.ki_rad_s2, kp_heading_rad_s=att.kp_heading_rad_s,
                            gravity_m_s2=scenario.vehicle.nominal.gravity_m_s2),
        orientation=NoisyOrientation(std_rad=att.orientation_std_rad), mahony_heading=att.heading,
        mahony_accel_compensation=att.accel_compensation, mahony_accel_cutoff_hz=att.accel_cutoff_hz, mocap=mocap,
        delay_steps={"nu_rad_s": g.delay_steps, "quat_wxyz": att.delay_steps, "pos_m": mc.delay_steps,
                     "vel_m_s": mc.delay_steps})


def build_wind(scenario: Scenario) -> WindField | None:
    """The wind a scenario describes (None for still air)."""
    w = scenario.wind
    if w.calm:
        return None
    parts: list = [ConstantWind(velocity_m_s=w.constant_m_s)]
    if w.dryden is not None:
        d = w.dryden
        parts.append(DrydenTurbulence(wind_speed_6m_m_s=d.wind_speed_6m_m_s, altitude_m=d.altitude_m,
                                      direction_rad=d.direction_rad, airspeed_m_s=d.airspeed_m_s))
    for gust in w.gusts:
        parts.append(DiscreteGust(start_s=gust.start_s, amplitude_m_s=gust.amplitude_m_s, direction=gust.direction,
                                  rise_s=gust.rise_s, shape=gust.shape))
    return WindField(parts)
