"""One closed-loop flight: MuJoCo steps the true vehicle while the controller runs in
``mjcb_control`` at its own fixed rate with zero-order hold.

Timing: the stepping loop arms the callback, then calls ``mj_step`` for one control period
(``steps_per_control`` physics steps) in C. The first callback of that call, the first stage of
its first step, sees the true state at the start of the period and runs the one controller
update; every later call in the period (other steps, and RK4's three extra stages per step)
finds the callback disarmed and leaves ``ctrl`` as it is. So there is exactly one update per
control period for every integrator.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import mujoco
import numpy as np

from .controller import AdaptiveController, j2_inverse, outer_loop, quat_from_euler_zyx
from .controller_scalar import ScalarAdaptiveController
from .scenario import Scenario
from .trajectory import Reference
from .vehicle import Vehicle, build_model, nominal_mixer

# Logged per sample: name → width (1 = scalar column).
LOG_COLUMNS: dict[str, int] = {
    "t_s": 1,
    "pos_m": 3,
    "vel_m_s": 3,
    "quat_wxyz": 4,
    "euler_rad": 3,
    "nu_rad_s": 3,
    "pos_d_m": 3,
    "vel_d_m_s": 3,
    "acc_d_m_s2": 3,
    "eta_d_rad": 3,
    "eta_d_filtered_rad": 3,
    "nu_d_rad_s": 3,
    "nu_d_dot_rad_s2": 3,
    "e_rad_s": 3,
    "u_n": 1,
    "tau_cmd_nm": 3,
    "wrench_achieved": 4,
    "thrust_cmd_n": 4,
    "rotor_thrust_n": 4,
    "w1_hat": 3,
    "w2_hat_kg_m2": 3,
    "lyapunov_v": 1,
    "saturated": 1,
    "adapting": 1,
}


@contextlib.contextmanager
def control_callback(callback: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> Iterator[None]:
    """Install a process-global ``mjcb_control`` for the duration of a ``with`` block, and put
    back whatever was there before, even on error."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)


@dataclass
class FlightResult:
    """What a flight produced: its log (numpy columns at the log rate), and the facts a summary
    needs. ``diverged_reason`` is None for a flight that completed."""

    scenario: Scenario
    vehicle: Vehicle
    log: dict[str, np.ndarray]
    sim_time_s: float
    wall_time_s: float
    physics_steps: int
    control_updates: int
    w1_initial: np.ndarray
    w2_initial_kg_m2: np.ndarray
    w1_final: np.ndarray
    w2_final_kg_m2: np.ndarray
    diverged_reason: str | None = None
    diverged_at_s: float | None = None
    stats: dict[str, float] = field(default_factory=dict)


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
    _, tilt, norm = outer_loop(
        pos[None], vel[None], ref.pos_m[None], ref.vel_m_s[None], ref.acc_m_s2[None], np.array([ref.yaw_rad]),
        np.zeros(3), np.zeros(3), nominal.mass_kg, nominal.drag_kt_n_s_m, nominal.gravity_m_s2,
    )
    nu = np.array(init.body_rates_rad_s)
    if init.attitude == "trajectory":
        euler = np.array([tilt[0, 0], tilt[0, 1], ref.yaw_rad])
        # Consistent with the reference: the body rates that turn the heading at ψ̇d(0).
        nu = nu + j2_inverse(euler[None])[0] @ np.array([0.0, 0.0, ref.yaw_rate_rad_s])
    elif init.attitude == "level":
        euler = np.array([0.0, 0.0, ref.yaw_rad])
    else:
        euler = np.array(init.euler_rad)
    if init.random_body_rates_rad_s > 0:
        nu = nu + rng.uniform(-init.random_body_rates_rad_s, init.random_body_rates_rad_s, 3)
    return pos, vel, quat_from_euler_zyx(euler), nu, float(nominal.mass_kg * norm[0])


class Recorder:
    """Per-update bookkeeping for N flights flown side by side: the running sums a summary
    needs (at the control rate) and the log (every ``decimation``-th update). A single flight is
    N = 1, a batch is N > 1: the same code, so both give the same numbers."""

    def __init__(self, n: int, n_updates: int, decimation: int, gains, true_w1: np.ndarray, true_diag: np.ndarray,
                 columns: dict[str, int] | None = None) -> None:
        self.n, self.decimation = n, decimation
        self.gains = gains
        self.true_w1, self.true_diag = np.atleast_2d(true_w1), np.atleast_2d(true_diag)
        n_log = n_updates // decimation + 1
        self.columns = LOG_COLUMNS if columns is None else columns
        self.log = {k: np.full((n_log, n, w), np.nan) for k, w in self.columns.items()}
        self.n_logged = np.zeros(n, dtype=int)
        self.updates = np.zeros(n, dtype=int)
        self.pos_err2 = np.zeros(n)
        self.rate_err2 = np.zeros(n)
        self.saturated = np.zeros(n, dtype=int)
        self.max_thrust = np.full(n, -np.inf)

    def record(self, k: int, t: float, pos, vel, quat, nu, ref: Reference, out, w1_used, w2_used, rotor_now,
               active: np.ndarray | None = None) -> None:
        """Update k (0-based) at time t; (N, ·) arrays; ``active`` masks flights still flying."""
        rows = slice(None) if active is None else active
        pos_err = ref.pos_m - pos
        e = out.e_rad_s
        self.pos_err2[rows] += np.einsum("ni,ni->n", pos_err, pos_err)[rows]
        self.rate_err2[rows] += np.einsum("ni,ni->n", e, e)[rows]
        self.saturated[rows] += out.mix.saturated[rows]
        self.max_thrust[rows] = np.maximum(self.max_thrust, rotor_now.max(axis=1))[rows]
        self.updates[rows] += 1
        if k % self.decimation == 0:
            self.log_sample(k, t, pos, vel, quat, nu, ref, out, w1_used, w2_used, rotor_now, active)

    def accumulate_one(self, pos_err2: float, rate_err2: float, saturated: bool, max_thrust: float) -> None:
        """The running sums of :meth:`record` for a single flight (N = 1), in floats."""
        self.pos_err2[0] += pos_err2
        self.rate_err2[0] += rate_err2
        self.saturated[0] += saturated
        if max_thrust > self.max_thrust[0]:
            self.max_thrust[0] = max_thrust
        self.updates[0] += 1

    def log_sample(self, k: int, t: float, pos, vel, quat, nu, ref: Reference, out, w1_used, w2_used, rotor_now,
                   active: np.ndarray | None = None) -> None:
        """Write log row k // decimation (k must be a multiple of the decimation)."""
        rows = slice(None) if active is None else active
        e = out.e_rad_s
        i = k // self.decimation
        g = self.gains
        dw1, dw2 = w1_used - self.true_w1, w2_used - self.true_diag
        values = {
            "t_s": np.full(self.n, t), "pos_m": pos, "vel_m_s": vel, "quat_wxyz": quat, "euler_rad": out.euler_rad,
            "nu_rad_s": nu, "pos_d_m": ref.pos_m, "vel_d_m_s": ref.vel_m_s, "acc_d_m_s2": ref.acc_m_s2,
            "eta_d_rad": out.eta_d_rad, "eta_d_filtered_rad": out.eta_d_filtered_rad, "nu_d_rad_s": out.nu_d_rad_s,
            "nu_d_dot_rad_s2": out.nu_d_dot_rad_s2, "e_rad_s": e, "u_n": out.u_n, "tau_cmd_nm": out.tau_nm,
            "wrench_achieved": out.mix.wrench_achieved, "thrust_cmd_n": out.thrust_n, "rotor_thrust_n": rotor_now,
            "w1_hat": w1_used, "w2_hat_kg_m2": w2_used,
            "lyapunov_v": 0.5 * np.einsum("ni,ni->n", e, e) + np.sum(dw1 * dw1 / (2 * g.gamma1), axis=1)
            + np.sum(dw2**2 / (2 * g.gamma2 * self.true_diag), axis=1),
            "saturated": out.mix.saturated, "adapting": out.adapting,
        }
        for name, width in self.columns.items():
            value = np.broadcast_to(np.asarray(values[name], dtype=float).reshape(-1, width) if width > 1
                                    else np.asarray(values[name], dtype=float).reshape(-1, 1), (self.n, width))
            self.log[name][i, rows] = value[rows]
        self.n_logged[rows] += 1

    def flight_log(self, j: int) -> dict[str, np.ndarray]:
        """The log of flight j, as (samples, width) columns (scalars as (samples,))."""
        n = self.n_logged[j]
        return {k: (v[:n, j, 0].copy() if v.shape[2] == 1 else v[:n, j].copy()) for k, v in self.log.items()}

    def stats(self, j: int, final_position_error_m: float) -> dict[str, float]:
        u = max(int(self.updates[j]), 1)
        return {
            "position_rmse_m": math.sqrt(self.pos_err2[j] / u),
            "rate_error_rms_rad_s": math.sqrt(self.rate_err2[j] / u),
            "saturated_fraction": self.saturated[j] / u,
            "max_rotor_thrust_n": float(self.max_thrust[j]),
            "position_error_final_m": final_position_error_m,
        }


def divergence_reason(sim, position_error_m: float, body_rate_rad_s: float, quat_wxyz: np.ndarray, finite: bool,
                      bad_qacc: bool) -> str | None:
    """Why a flight counts as diverged at this instant, or None (``sim`` is the scenario's
    simulation section)."""
    if bad_qacc:
        return "MuJoCo reported bad accelerations (mjWARN_BADQACC)"
    if not finite:
        return "state is not finite"
    if position_error_m > sim.max_position_error_m:
        return f"position error {position_error_m:.3g} m exceeds simulation.max_position_error_m = {sim.max_position_error_m:g}"
    if body_rate_rad_s > sim.max_body_rate_rad_s:
        return f"body rate {body_rate_rad_s:.3g} rad/s exceeds simulation.max_body_rate_rad_s = {sim.max_body_rate_rad_s:g}"
    _, x, y, _ = quat_wxyz
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
    if tilt > sim.max_tilt_deg:
        return f"tilt {tilt:.1f} deg exceeds simulation.max_tilt_deg = {sim.max_tilt_deg:g}"
    return None


def starting_estimates(scenario: Scenario, truth) -> tuple[np.ndarray, np.ndarray]:
    """(Ŵ1(0), Ŵ2(0)) for a flight: the scenario's, or the truth for the ``fixed-true`` baseline."""
    if scenario.controller.variant == "fixed-true":
        return truth.w1, truth.diag_kg_m2
    return scenario.initial_estimates()


def make_controller(scenario: Scenario, vehicle: Vehicle, scalar: bool = True):
    """The scenario's controller for its vehicle (``fixed-true`` is given the truth): the
    plain-float implementation for one flight, or the batched reference (``scalar=False``)."""
    nominal = scenario.nominal()
    w1_0, w2_0 = starting_estimates(scenario, vehicle.truth)
    cls = ScalarAdaptiveController if scalar else AdaptiveController
    return cls(
        scenario.gains(),
        nominal_mixer(nominal, scenario.rotor_params()),
        mass_kg=nominal.mass_kg,
        drag_kt=nominal.drag_kt_n_s_m,
        gravity_m_s2=nominal.gravity_m_s2,
        dt_s=scenario.control_dt_s,
        w1_initial=w1_0,
        w2_initial_kg_m2=w2_0,
    )


def build_vehicle(scenario: Scenario) -> Vehicle:
    sim = scenario.simulation
    return build_model(scenario.nominal(), scenario.perturbation(), scenario.rotor_params(),
                       timestep_s=sim.timestep_s, integrator=sim.integrator)


class Flight:
    """Build everything a scenario describes; :meth:`run` flies it once."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator | None = None, scalar_controller: bool = True) -> None:
        """``scalar_controller=False`` runs the batched reference controller (same numbers, slower)."""
        self.scenario = scenario
        self.rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        self.vehicle = build_vehicle(scenario)
        self.model = self.vehicle.model
        self.data = self.vehicle.new_data(keyframe=None)
        self.trajectory = scenario.trajectory_fn()
        self.dt_s = scenario.control_dt_s
        self.steps_per_control = scenario.steps_per_control
        self.n_updates = int(round(scenario.simulation.duration_s / self.dt_s))
        self.controller = make_controller(scenario, self.vehicle, scalar_controller)
        self._scalar = scalar_controller
        self._ref_t, self._ref = math.nan, None
        self._w1_0, self._w2_0 = self.controller.w1_hat[0].copy(), self.controller.w2_hat[0].copy()
        truth = self.vehicle.truth
        self._lagged = self.model.na > 0
        self.recorder = Recorder(1, self.n_updates, scenario.controls_per_log, self.controller.gains, truth.w1, truth.diag_kg_m2)
        self._update_index = 0
        self._armed = False
        self._progress_every = max(1, int(round(1.0 / self.dt_s)))
        self._set_initial_state()

    # ------------------------------------------------------------------ set-up
    def _set_initial_state(self) -> None:
        pos, vel, quat, nu, u0 = initial_state(self.scenario, self.rng)
        d = self.data
        d.qpos[0:3], d.qpos[3:7] = pos, quat
        d.qvel[0:3], d.qvel[3:6] = vel, nu
        per_rotor = initial_rotor_thrust(u0, self.vehicle.max_thrust_n)
        d.ctrl[self.vehicle.rotor_ids] = per_rotor
        if self._lagged:
            d.act[:] = per_rotor  # the motors spin at the thrust the start asks for
        mujoco.mj_forward(self.model, d)
        self.controller.reset(quat[None], nu[None], self.trajectory(0.0).yaw_rad)

    # ------------------------------------------------------------------ the callback
    def __call__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        if not self._armed or data is not self.data:
            return
        self._armed = False
        self._control_update(data)

    def _reference(self, t: float) -> Reference:
        # The divergence test at a period's end and the next update share one time: one sample.
        if t != self._ref_t:
            self._ref_t, self._ref = t, self.trajectory(t)
        return self._ref

    def _control_update(self, d: mujoco.MjData) -> None:
        t = d.time
        if self._scalar:
            self._update_in_floats(d, t, self._reference(t))
        else:
            self._update_in_arrays(d, t, self._reference(t))
        self._update_index += 1

    def _rotor_thrust_now(self, d: mujoco.MjData) -> np.ndarray:
        # With motor lag the thrust is the actuator state; without, the command itself.
        return d.act[:4] if self._lagged else d.ctrl[self.vehicle.rotor_ids]

    def _update_in_arrays(self, d: mujoco.MjData, t: float, ref: Reference) -> None:
        """The batched reference controller with N = 1."""
        ctl = self.controller
        pos, quat = d.qpos[0:3][None], d.qpos[3:7][None]
        vel, nu = d.qvel[0:3][None], d.qvel[3:6][None]
        w1_used, w2_used = ctl.w1_hat, ctl.w2_hat
        out = ctl.update(pos, vel, quat, nu, ref.pos_m, ref.vel_m_s, ref.acc_m_s2, np.array([ref.yaw_rad]))
        self.vehicle.set_rotor_thrusts(d, out.thrust_n[0])
        rotor_now = self._rotor_thrust_now(d)[None]
        self.recorder.record(self._update_index, t, pos, vel, quat, nu, ref, out, w1_used, w2_used, rotor_now)

    def _update_in_floats(self, d: mujoco.MjData, t: float, ref: Reference) -> None:
        """The plain-float controller; arrays are built only for the samples that are logged."""
        ctl = self.controller
        k = self._update_index
        qpos, qvel = d.qpos.tolist(), d.qvel.tolist()
        pos_d = ref.pos_m.tolist()
        w1_used, w2_used = ctl.w1_list, ctl.w2_list
        step = ctl.step(qpos[0:3], qvel[0:3], qpos[3:7], qvel[3:6], pos_d, ref.vel_m_s.tolist(), ref.acc_m_s2.tolist(), ref.yaw_rad)
        self.vehicle.set_rotor_thrusts(d, step.thrust_n)
        rotor_now = self._rotor_thrust_now(d).tolist()
        ex, ey, ez = pos_d[0] - qpos[0], pos_d[1] - qpos[1], pos_d[2] - qpos[2]
        e = step.e_rad_s
        self.recorder.accumulate_one(ex * ex + ey * ey + ez * ez, e[0] * e[0] + e[1] * e[1] + e[2] * e[2], step.saturated, max(rotor_now))
        if k % self.recorder.decimation == 0:
            out = ctl.output(step)
            self.recorder.log_sample(
                k, t, np.array([qpos[0:3]]), np.array([qvel[0:3]]), np.array([qpos[3:7]]), np.array([qvel[3:6]]), ref, out,
                np.array([w1_used]), np.array([w2_used]), np.array([rotor_now]),
            )

    # ------------------------------------------------------------------ the loop
    def _divergence(self) -> str | None:
        d = self.data
        qpos, qvel = d.qpos.tolist(), d.qvel.tolist()
        pos_d = self._reference(d.time).pos_m.tolist()
        ex, ey, ez = pos_d[0] - qpos[0], pos_d[1] - qpos[1], pos_d[2] - qpos[2]
        p, q, r = qvel[3:6]
        return divergence_reason(
            self.scenario.simulation,
            math.sqrt(ex * ex + ey * ey + ez * ez),
            math.sqrt(p * p + q * q + r * r),
            qpos[3:7],
            math.isfinite(sum(qpos) + sum(qvel)),
            d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0,
        )

    def run(self, progress: Callable[[float], None] | None = None) -> FlightResult:
        """Fly the scenario to its duration or until it diverges."""
        model, data = self.model, self.data
        reason, at = None, None
        start = time.perf_counter()
        with control_callback(self):
            for k in range(self.n_updates):
                self._armed = True
                mujoco.mj_step(model, data, nstep=self.steps_per_control)
                if self._armed:
                    raise RuntimeError("the control callback did not run during mj_step")
                reason = self._divergence()
                if reason is not None:
                    at = data.time
                    break
                if progress is not None and k % self._progress_every == 0:
                    progress(data.time)
        wall = time.perf_counter() - start
        final_error = float(np.linalg.norm(self.trajectory(data.time).pos_m - data.qpos[0:3]))
        ctl = self.controller
        return FlightResult(
            scenario=self.scenario,
            vehicle=self.vehicle,
            log=self.recorder.flight_log(0),
            sim_time_s=float(data.time),
            wall_time_s=wall,
            physics_steps=self._update_index * self.steps_per_control,
            control_updates=self._update_index,
            w1_initial=self._w1_0,
            w2_initial_kg_m2=self._w2_0,
            w1_final=ctl.w1_hat[0].copy(),
            w2_final_kg_m2=ctl.w2_hat[0].copy(),
            diverged_reason=reason,
            diverged_at_s=at,
            stats=self.recorder.stats(0, final_error),
        )


def initial_rotor_thrust(u0_n: float, max_thrust_n: float | None) -> float:
    """Per-rotor thrust for a start at collective thrust u0 (N), within the rotors' range."""
    per_rotor = u0_n / 4.0
    if max_thrust_n is not None:
        per_rotor = min(max(per_rotor, 0.0), max_thrust_n)
    return per_rotor


def fly(scenario: Scenario, rng: np.random.Generator | None = None) -> FlightResult:
    """Build and fly a scenario once."""
    return Flight(scenario, rng).run()
