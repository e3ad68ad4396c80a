"""Between the plant and the controller (issue 11): the truth read from MuJoCo, the sensor stage,
the actuation delay, wind and mid-flight events, for N ≥ 1 flights.

Built only when a scenario asks for realism (:func:`quadadapt.config.realism.has_realism`);
otherwise the flight loop never touches this module, so every result without it is unchanged
and the fast path costs nothing.

Per control period, in this order:

1. :meth:`PlantIO.before_period` (between steps, outside ``mjcb_control``): the events whose time
   falls in the period [t_k, t_k + Δt) are applied to the compiled model (plant side, never the
   controller), and the wind is sampled at t_k and held for the period (zero-order hold) as the
   force ``kt·w`` at the CoM through ``xfrc_applied`` (world frame). With the MJCF's drag
   actuators (−kt·v) the vehicle feels −kt·(v − w): one drag law on the air-relative velocity.
2. :meth:`PlantIO.sense` (inside the control update): truth (qpos/qvel, and the accelerometer at
   the ``imu`` site from ``sensordata``) → the sensor stage → the measurement that the control law
   and every estimator see. The accelerometer reading is MuJoCo's from the last acceleration
   evaluation (the start of the previous physics step): one physics step old.
3. :meth:`PlantIO.actuate`: the rotor commands through a delay of k control periods.

Random streams: each flight's generator is ``default_rng(scenario.seed)``, split into fixed
children [sensors, wind] (quadadapt.seeding), so a flight gives the same numbers alone and in a
batch, and the initial-state draws (the parent stream) are untouched.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from quadadapt.config.build import build_sensors, build_wind
from quadadapt.config.realism import has_realism
from quadadapt.disturbances.wind import WindBatch
from quadadapt.events import plant as event_plant
from quadadapt.jit import kernel
from quadadapt.plant.vehicle import BODY, DRAG_ACTUATORS, GroundTruth
from quadadapt.config import Scenario
from quadadapt.seeding import child_generators
from quadadapt.sensors.base import PlantTruth
from quadadapt.sensors.quat import attitude_error_rad

SLOTS = 2  # children of each flight's generator: [sensors, wind]


def wants_plant_io(scenarios: Sequence[Scenario]) -> bool:
    return any(has_realism(s) for s in scenarios)


@kernel
def delay_push(buf, head, cmd, out):
    """The rotor commands ``cmd`` (N, 4) in, the commands of k periods ago out (N, 4): ``buf``
    (N, k, 4) is a ring whose oldest row is at ``head[0]`` (one index for all flights)."""
    j = head[0]
    for i in range(cmd.shape[0]):
        for r in range(4):
            out[i, r] = buf[i, j, r]
            buf[i, j, r] = cmd[i, r]
    head[0] = (j + 1) % buf.shape[1]


class CommandDelay:
    """The rotor commands k ≥ 1 control periods late, component-wise (floats or (N,) arrays):
    before k pushes the initial command (the motors held the start's thrust before the flight).
    The ring (``buf``, ``head``) is :func:`delay_push`'s, which the compiled driver calls too."""

    def __init__(self, k: int, initial: tuple) -> None:
        self.k = int(k)
        rows = [np.atleast_1d(np.asarray(x, dtype=float)) for x in initial]
        self.n = max(len(r) for r in rows)
        self.scalar = all(np.ndim(x) == 0 for x in initial)
        first = np.stack([np.broadcast_to(r, (self.n,)) for r in rows], axis=1)  # (N, 4)
        self.buf = np.ascontiguousarray(np.repeat(first[:, None, :], self.k, axis=1))
        self.head = np.zeros(1, dtype=np.int64)
        self._cmd, self._out = np.empty((self.n, 4)), np.empty((self.n, 4))

    def push(self, thrust: tuple) -> tuple:
        cmd = self._cmd
        for r in range(4):
            cmd[:, r] = thrust[r]
        delay_push(self.buf, self.head, cmd, self._out)
        if self.scalar:
            return tuple(float(x) for x in self._out[0])
        return tuple(self._out[:, r].copy() for r in range(4))


# ---------------------------------------------------------------------------- plant access
class SinglePlant:
    """One ``MjData``."""

    def __init__(self, vehicle, data) -> None:
        self.vehicle, self.model, self.data = vehicle, vehicle.model, data
        m = self.model
        self.body_id = m.body(BODY).id
        s = m.sensor("imu_accel")
        self._acc = slice(int(s.adr[0]), int(s.adr[0]) + 3)

    def specific_force(self) -> np.ndarray:
        return self.data.sensordata[self._acc][None].copy()

    def set_force(self, force_n: np.ndarray) -> None:
        self.data.xfrc_applied[self.body_id, 0:3] = force_n[0]

    def set_mass_properties(self, i: int, props) -> None:
        event_plant.apply_mass_properties(self.model, self.data, props)

    def scale_rotor(self, i: int, rotor: str, factor: float) -> None:
        event_plant.scale_rotor(self.model, rotor, factor)

    def truth(self, i: int) -> GroundTruth:
        return GroundTruth.from_model(self.model)

    def drag_kt(self) -> float:
        return float(-self.model.actuator_biasprm[self.model.actuator(DRAG_ACTUATORS[0]).id, 2])


class BatchPlant:
    """A ``mujoco.batch.Batch``: per-simulation model fields and ``set_const`` for events."""

    def __init__(self, batch, base_vehicle) -> None:
        self.batch, self.model = batch, base_vehicle.model
        self.body_id = self.model.body(BODY).id
        s = self.model.sensor("imu_accel")
        self._acc = slice(int(s.adr[0]), int(s.adr[0]) + 3)
        self._xfrc = batch.bind("xfrc_applied")
        self._sensordata = batch.bind("sensordata")

    def specific_force(self) -> np.ndarray:
        return np.array(self._sensordata[:, self._acc])

    def set_force(self, force_n: np.ndarray) -> None:
        self._xfrc[:, self.body_id, 0:3] = force_n

    def set_mass_properties(self, i: int, props) -> None:
        event_plant.check_storage(self.model, props)
        b = self.batch
        body, f = b.body(BODY), event_plant.model_fields(props)
        for name in ("mass", "ipos", "inertia", "iquat"):
            values = np.array(getattr(body, name), dtype=float)
            values[i] = f[name]
            setattr(body, name, values)
        for name in ("simple", "sameframe"):  # the general path, as events.plant explains
            flags = np.array(getattr(body, name))
            flags[i] = 0
            setattr(body, name, flags)
        site = b.site("com")
        pos = np.array(site.pos, dtype=float)
        pos[i] = f["ipos"]
        site.pos = pos
        b.set_const([i])

    def scale_rotor(self, i: int, rotor: str, factor: float) -> None:
        act = self.batch.actuator(rotor)
        gain = np.array(act.gainprm, dtype=float)
        gain[i, 0] *= factor
        act.gainprm = gain

    def truth(self, i: int) -> GroundTruth:
        return GroundTruth.from_model(self.batch.get_model(i))

    def drag_kt(self) -> float:
        return float(-self.model.actuator_biasprm[self.model.actuator(DRAG_ACTUATORS[0]).id, 2])


# ---------------------------------------------------------------------------- the stage
class PlantIO:
    """Sensors, actuation delay, wind and events for N flights (``scalar``: one flight, floats)."""

    def __init__(self, scenarios: Sequence[Scenario], plant, truths: Sequence[GroundTruth], scalar: bool) -> None:
        self.scenarios, self.plant, self.scalar = list(scenarios), plant, scalar
        n = self.n = len(scenarios)
        base = scenarios[0]
        self.dt_s = base.control_dt_s
        rngs = [np.random.default_rng(s.seed) for s in scenarios]
        g_sensors, g_wind = child_generators(rngs, SLOTS)
        self._g_sensors = g_sensors
        # Sensors: one batched stage (its parameters are shared by a batch), per-flight streams.
        self.sensors = build_sensors(base)
        self._delay = base.actuation.delay_periods
        self.actuation: CommandDelay | None = None
        # Wind: one field per flight (each flight may have its own wind), evaluated together.
        winds = [build_wind(s) for s in scenarios]
        self.winds: WindBatch | None = None
        if any(w is not None for w in winds):
            self.winds = WindBatch(winds)  # still air where a flight has none: its stream is still split
            self.winds.reset_flights(g_wind, self.dt_s)
        self.kt = plant.drag_kt()
        self.wind_m_s = np.zeros((n, 3))
        # Events: per flight, in time order; the truth after each is read back from the model.
        self.pending = [list(s.events) for s in scenarios]
        self.props = [event_plant.MassProperties.of(t) for t in truths]
        self.applied: list[list[dict[str, Any]]] = [[] for _ in range(n)]
        self._next_t = np.array([p[0].t_s if p else math.inf for p in self.pending])
        self.true_mass = np.array([t.mass_kg for t in truths], dtype=float)
        self.true_diag = np.array([t.diag_kg_m2 for t in truths], dtype=float)
        self.true_com = np.array([t.com_m for t in truths], dtype=float)
        self.thrust_applied: tuple = ()

    # ------------------------------------------------------------------ set-up
    def reset(self, pos, vel, quat, nu, initial_thrust: tuple) -> None:
        """The sensors start aligned with the true state at t = 0, the delayed commands at the
        start's rotor thrust (called once, before flying)."""
        self.thrust_applied = tuple(initial_thrust)
        if self._delay > 0:
            self.actuation = CommandDelay(self._delay, initial_thrust)
        if self.sensors is not None:
            truth = self._truth(pos, vel, quat, nu)
            self.sensors.reset_flights(self._g_sensors, truth, self.dt_s, 0.0)

    def log_columns(self) -> dict[str, int]:
        cols = {"true_mass_kg": 1, "true_inertia_kg_m2": 3, "true_com_m": 3}
        if self.sensors is not None:
            cols.update({"pos_meas_m": 3, "vel_meas_m_s": 3, "quat_meas_wxyz": 4, "nu_meas_rad_s": 3,
                         "attitude_error_rad": 1})
            if self.sensors.gyro is not None:
                cols["gyro_bias_rad_s"] = 3
        if self.winds is not None:
            cols["wind_m_s"] = 3
        if self._delay > 0:
            cols["thrust_applied_n"] = 4
        return cols

    # ------------------------------------------------------------------ per period
    def before_period(self, t: float, active: np.ndarray | None = None) -> None:
        """Events due in [t, t + Δt), then the wind held over the period (outside the callback)."""
        self.apply_events(t, active)
        if self.winds is not None:
            w = self.winds.velocity_m_s(t)
            self.wind_m_s = w
            self.plant.set_force(self.kt * w)

    def _period_end(self, k: int) -> float:
        # Period k's start on the control grid (the integrator's clock drifts by ~1e-12 s: an
        # event at t_s = k·Δt falls in period k, not k − 1), and the bound events are due before.
        return k * self.dt_s + self.dt_s * (1.0 - 1e-9)

    def apply_events(self, t: float, active: np.ndarray | None = None) -> bool:
        """The events due in the period that starts at ``t`` ([t, t + Δt)), applied to the plant;
        True when one was (the truth changed)."""
        end = self._period_end(round(t / self.dt_s))
        if not self._next_t.min(initial=math.inf) < end:  # nothing due (every period of a batch asks)
            return False
        applied = False
        for i in np.flatnonzero(self._next_t < end):
            if active is not None and not active[i]:
                continue
            while self.pending[i] and self.pending[i][0].t_s < end:
                self._apply(i, self.pending[i].pop(0), t)
                applied = True
            self._next_t[i] = self.pending[i][0].t_s if self.pending[i] else math.inf
        return applied

    def next_event_period(self, k: int, active: np.ndarray | None = None) -> int | None:
        """The first period after ``k`` in which an event of a flight still flying falls due
        (None: no more events)."""
        times = self._next_t if active is None else self._next_t[active]
        if times.size == 0 or not np.isfinite(times).any():
            return None
        first = float(np.min(times))
        j = max(k + 1, int(math.floor(first / self.dt_s)) - 1)
        while not first < self._period_end(j):
            j += 1
        return j

    def _apply(self, i: int, event, t: float) -> None:
        kind = event.type
        if kind == "payload":
            sign = 1 if event.action == "attach" else -1
            self.props[i] = event_plant.with_payload(self.props[i], event.mass_kg, event.com_m, event.inertia_kg_m2, sign)
            self.plant.set_mass_properties(i, self.props[i])
        elif kind == "inertia_step":
            self.props[i] = event_plant.with_inertia_scale(self.props[i], event.inertia_scale)
            self.plant.set_mass_properties(i, self.props[i])
        elif kind == "rotor_loss":
            self.plant.scale_rotor(i, event.rotor, 1.0 - event.fraction)
        elif kind == "gyro_bias_step":
            self.sensors.gyro.bias[i] += np.asarray(event.bias_rad_s)
        truth = self.plant.truth(i)
        self.true_mass[i], self.true_diag[i], self.true_com[i] = truth.mass_kg, truth.diag_kg_m2, truth.com_m
        self.applied[i].append({"type": kind, "t_s": float(event.t_s), "applied_at_s": float(t),
                                "mass_true_kg": float(truth.mass_kg), "com_true_m": [float(x) for x in truth.com_m],
                                "inertia_true_kg_m2": [float(x) for x in truth.diag_kg_m2],
                                "inertia_tensor_true_kg_m2": [[float(x) for x in r] for r in truth.inertia_kg_m2]})

    def _truth(self, pos, vel, quat, nu) -> PlantTruth:
        if self.scalar:
            arrays = [np.array([x], dtype=float) for x in (pos, vel, quat, nu)]
        else:
            arrays = [np.stack(np.broadcast_arrays(*x, np.zeros(self.n))[:len(x)], axis=1) for x in (pos, vel, quat, nu)]
        return PlantTruth(*arrays, self.plant.specific_force())

    def sense(self, t: float, pos, vel, quat, nu) -> tuple:
        """The measurement the controller and estimators see, in the caller's component form."""
        if self.sensors is None:
            return pos, vel, quat, nu
        m = self.sensors.measure(t, self._truth(pos, vel, quat, nu))
        if self.scalar:
            return m.pos_m[0].tolist(), m.vel_m_s[0].tolist(), m.quat_wxyz[0].tolist(), m.nu_rad_s[0].tolist()
        return tuple(tuple(a[:, i] for i in range(a.shape[1])) for a in m)

    def actuate(self, thrust: tuple) -> tuple:
        out = thrust if self.actuation is None else self.actuation.push(thrust)
        self.thrust_applied = out
        return out

    # ------------------------------------------------------------------ the log
    def log_values(self) -> dict[str, Any]:
        """Name → value of one sample: floats (one flight) or (N,) component tuples (a batch)."""
        def cols(a: np.ndarray):
            if self.scalar:
                return a[0].tolist() if a.shape[1] > 1 else float(a[0, 0])
            return tuple(a[:, i] for i in range(a.shape[1])) if a.shape[1] > 1 else a[:, 0]

        out: dict[str, Any] = {"true_mass_kg": cols(self.true_mass[:, None]), "true_inertia_kg_m2": cols(self.true_diag),
                               "true_com_m": cols(self.true_com)}
        if self.sensors is not None:
            s = self.sensors
            m = s.measurement
            out.update({"pos_meas_m": cols(m.pos_m), "vel_meas_m_s": cols(m.vel_m_s), "quat_meas_wxyz": cols(m.quat_wxyz),
                        "nu_meas_rad_s": cols(m.nu_rad_s)})
            out["attitude_error_rad"] = cols(attitude_error_rad(np.asarray(m.quat_wxyz), np.asarray(s.truth.quat_wxyz))[:, None])
            if s.gyro is not None:
                out["gyro_bias_rad_s"] = cols(s.gyro.bias)
        if self.winds is not None:
            out["wind_m_s"] = cols(self.wind_m_s)
        if self.actuation is not None:
            if self.scalar:
                out["thrust_applied_n"] = list(self.thrust_applied)
            else:
                out["thrust_applied_n"] = tuple(np.broadcast_to(np.asarray(x, dtype=float), (self.n,)) for x in self.thrust_applied)
        return out
