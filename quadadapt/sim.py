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
from .scenario import Scenario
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
    a, tilt, norm = outer_loop(
        pos[None], vel[None], ref.pos_m[None], ref.vel_m_s[None], ref.acc_m_s2[None], np.array([ref.yaw_rad]),
        np.zeros(3), np.zeros(3), nominal.mass_kg, nominal.drag_kt_n_s_m, nominal.gravity_m_s2,
    )
    if init.attitude == "trajectory":
        euler = np.array([tilt[0, 0], tilt[0, 1], ref.yaw_rad])
    elif init.attitude == "level":
        euler = np.array([0.0, 0.0, ref.yaw_rad])
    else:
        euler = np.array(init.euler_rad)
    nu = np.array(init.body_rates_rad_s)
    if init.attitude == "trajectory":
        # Consistent with the reference: the body rates that turn the heading at ψ̇d(0).
        nu = nu + j2_inverse(euler[None])[0] @ np.array([0.0, 0.0, ref.yaw_rate_rad_s])
    if init.random_body_rates_rad_s > 0:
        nu = nu + rng.uniform(-init.random_body_rates_rad_s, init.random_body_rates_rad_s, 3)
    return pos, vel, quat_from_euler_zyx(euler), nu, float(nominal.mass_kg * norm[0])


class Flight:
    """Build everything a scenario describes; :meth:`run` flies it once."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator | None = None) -> None:
        self.scenario = scenario
        self.rng = rng if rng is not None else np.random.default_rng(scenario.seed)
        sim = scenario.simulation
        nominal = scenario.nominal()
        rotors = scenario.rotor_params()
        self.vehicle = build_model(
            nominal, scenario.perturbation(), rotors, timestep_s=sim.timestep_s, integrator=sim.integrator
        )
        self.model = self.vehicle.model
        self.data = self.vehicle.new_data(keyframe=None)
        self.trajectory = scenario.trajectory_fn()
        self.dt_s = scenario.control_dt_s
        self.steps_per_control = scenario.steps_per_control
        self.n_updates = int(round(sim.duration_s / self.dt_s))
        w1_0, w2_0 = scenario.initial_estimates()
        if scenario.controller.variant == "fixed-true":
            w1_0, w2_0 = self.vehicle.truth.w1, self.vehicle.truth.diag_kg_m2
        self.controller = AdaptiveController(
            scenario.gains(),
            nominal_mixer(nominal, rotors),
            mass_kg=nominal.mass_kg,
            drag_kt=nominal.drag_kt_n_s_m,
            gravity_m_s2=nominal.gravity_m_s2,
            dt_s=self.dt_s,
            w1_initial=w1_0,
            w2_initial_kg_m2=w2_0,
        )
        self._w1_0, self._w2_0 = w1_0.copy(), w2_0.copy()
        truth = self.vehicle.truth
        self._true_w1, self._true_diag = truth.w1, truth.diag_kg_m2
        self._lagged = self.model.na > 0
        self._decimation = scenario.controls_per_log
        n_log = self.n_updates // self._decimation + 1
        self.log = {k: np.full((n_log, w) if w > 1 else n_log, np.nan) for k, w in LOG_COLUMNS.items()}
        self._n_logged = 0
        self._update_index = 0
        self._armed = False
        self._sums = {"pos_err2": 0.0, "rate_err2": 0.0, "saturated": 0, "max_thrust": -math.inf}
        self._set_initial_state()

    # ------------------------------------------------------------------ set-up
    def _set_initial_state(self) -> None:
        pos, vel, quat, nu, u0 = initial_state(self.scenario, self.rng)
        d = self.data
        d.qpos[0:3], d.qpos[3:7] = pos, quat
        d.qvel[0:3], d.qvel[3:6] = vel, nu
        per_rotor = u0 / 4.0
        if self.vehicle.max_thrust_n is not None:
            per_rotor = min(max(per_rotor, 0.0), self.vehicle.max_thrust_n)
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

    def _control_update(self, d: mujoco.MjData) -> None:
        t = d.time
        ref = self.trajectory(t)
        pos, quat = d.qpos[0:3][None], d.qpos[3:7][None]
        vel, nu = d.qvel[0:3][None], d.qvel[3:6][None]
        ctl = self.controller
        w1_used, w2_used = ctl.w1_hat, ctl.w2_hat
        out = ctl.update(pos, vel, quat, nu, ref.pos_m, ref.vel_m_s, ref.acc_m_s2, np.array([ref.yaw_rad]))
        self.vehicle.set_rotor_thrusts(d, out.thrust_n[0])
        rotor_now = d.act[:4] if self._lagged else d.ctrl[self.vehicle.rotor_ids]

        pos_err = ref.pos_m - pos[0]
        sums = self._sums
        sums["pos_err2"] += float(pos_err @ pos_err)
        sums["rate_err2"] += float(out.e_rad_s[0] @ out.e_rad_s[0])
        sums["saturated"] += int(out.mix.saturated[0])
        sums["max_thrust"] = max(sums["max_thrust"], float(rotor_now.max()))

        if self._update_index % self._decimation == 0:
            i = self._n_logged
            log = self.log
            g = ctl.gains
            e = out.e_rad_s[0]
            dw1, dw2 = w1_used[0] - self._true_w1, w2_used[0] - self._true_diag
            log["t_s"][i] = t
            log["pos_m"][i], log["vel_m_s"][i], log["quat_wxyz"][i] = pos[0], vel[0], quat[0]
            log["euler_rad"][i], log["nu_rad_s"][i] = out.euler_rad[0], nu[0]
            log["pos_d_m"][i], log["vel_d_m_s"][i], log["acc_d_m_s2"][i] = ref.pos_m, ref.vel_m_s, ref.acc_m_s2
            log["eta_d_rad"][i], log["eta_d_filtered_rad"][i] = out.eta_d_rad[0], out.eta_d_filtered_rad[0]
            log["nu_d_rad_s"][i], log["nu_d_dot_rad_s2"][i] = out.nu_d_rad_s[0], out.nu_d_dot_rad_s2[0]
            log["e_rad_s"][i], log["u_n"][i], log["tau_cmd_nm"][i] = e, out.u_n[0], out.tau_nm[0]
            log["wrench_achieved"][i], log["thrust_cmd_n"][i] = out.mix.wrench_achieved[0], out.thrust_n[0]
            log["rotor_thrust_n"][i] = rotor_now
            log["w1_hat"][i], log["w2_hat_kg_m2"][i] = w1_used[0], w2_used[0]
            log["lyapunov_v"][i] = 0.5 * e @ e + (dw1 @ dw1) / (2 * g.gamma1) + np.sum(dw2**2 / (2 * g.gamma2 * self._true_diag))
            log["saturated"][i], log["adapting"][i] = out.mix.saturated[0], out.adapting[0]
            self._n_logged += 1
        self._update_index += 1

    # ------------------------------------------------------------------ the loop
    def _divergence(self) -> str | None:
        d, sim = self.data, self.scenario.simulation
        if d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number > 0:
            return "MuJoCo reported bad accelerations (mjWARN_BADQACC)"
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return "state is not finite"
        err = float(np.linalg.norm(self.trajectory(d.time).pos_m - d.qpos[0:3]))
        if err > sim.max_position_error_m:
            return f"position error {err:.3g} m exceeds simulation.max_position_error_m = {sim.max_position_error_m:g}"
        rate = float(np.linalg.norm(d.qvel[3:6]))
        if rate > sim.max_body_rate_rad_s:
            return f"body rate {rate:.3g} rad/s exceeds simulation.max_body_rate_rad_s = {sim.max_body_rate_rad_s:g}"
        w, x, y, _ = d.qpos[3:7]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
        if tilt > sim.max_tilt_deg:
            return f"tilt {tilt:.1f} deg exceeds simulation.max_tilt_deg = {sim.max_tilt_deg:g}"
        return None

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
                if progress is not None and k % 1000 == 0:
                    progress(data.time)
        wall = time.perf_counter() - start
        n = self._n_logged
        log = {k: v[:n].copy() for k, v in self.log.items()}
        updates = self._update_index
        sums = self._sums
        stats = {
            "position_rmse_m": math.sqrt(sums["pos_err2"] / max(updates, 1)),
            "rate_error_rms_rad_s": math.sqrt(sums["rate_err2"] / max(updates, 1)),
            "saturated_fraction": sums["saturated"] / max(updates, 1),
            "max_rotor_thrust_n": sums["max_thrust"],
            "position_error_final_m": float(np.linalg.norm(self.trajectory(data.time).pos_m - data.qpos[0:3])),
        }
        ctl = self.controller
        return FlightResult(
            scenario=self.scenario,
            vehicle=self.vehicle,
            log=log,
            sim_time_s=float(data.time),
            wall_time_s=wall,
            physics_steps=updates * self.steps_per_control,
            control_updates=updates,
            w1_initial=self._w1_0,
            w2_initial_kg_m2=self._w2_0,
            w1_final=ctl.w1_hat[0].copy(),
            w2_final_kg_m2=ctl.w2_hat[0].copy(),
            diverged_reason=reason,
            diverged_at_s=at,
            stats=stats,
        )


def fly(scenario: Scenario, rng: np.random.Generator | None = None) -> FlightResult:
    """Build and fly a scenario once."""
    return Flight(scenario, rng).run()
