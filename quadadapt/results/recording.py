"""Rerun recording of a flight, written from the buffered log as columns (one ``send_columns``
per series; one ``rr.log`` per sample is ~100× slower).

Layout: ``world/`` is the 3D scene (vehicle geometry read from the compiled MJCF, its pose over
time, rotor thrust arrows, desired and flown paths); ``plots/`` holds the time series; the
blueprint embedded in the file opens with the 3D view beside tabs of plots. Rerun quaternions
are xyzw; MuJoCo's are wxyz: converted here and nowhere else.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadadapt.results.analysis import MAX_STD_PCT, excitation_over_time
from quadadapt.sim.flight import FlightResult
from quadadapt.plant.vehicle import BODY, ROTORS

TIMELINE = "sim_time"
THRUST_ARROW_M_PER_N = 0.12
AXES = ("x", "y", "z")
RATES = ("p", "q", "r")
ANGLES = ("phi", "theta", "psi")


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def _rgba(model: mujoco.MjModel, geom: int) -> list[int]:
    return [int(round(255 * c)) for c in model.geom_rgba[geom]]


def _log_geometry(rec: rr.RecordingStream, model: mujoco.MjModel) -> None:
    """Static shapes of every visual geom on the vehicle body, in the body frame."""
    body = model.body(BODY).id
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        size, color = model.geom_size[g], _rgba(model, g)
        path = f"world/vehicle/geometry/{name}"
        rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=wxyz_to_xyzw(model.geom_quat[g])), static=True)
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            rec.log(path, rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid"), static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            # Rerun's capsule runs along +z from its origin; MuJoCo's is centred on its frame.
            rec.log(path, rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=[color]), static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            rec.log(path, rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid"), static=True)
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            rec.log(path, rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode="solid"), static=True)


def _series(rec, path: str, times: rr.TimeColumn, values: np.ndarray, name: str, color=None, width: float = 1.5) -> None:
    style = rr.SeriesLines(names=name, widths=width, colors=color) if color is not None else rr.SeriesLines(names=name, widths=width)
    rec.log(path, style, static=True)
    rec.send_columns(path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _constant(rec, path: str, times: rr.TimeColumn, value: float, n: int, name: str) -> None:
    _series(rec, path, times, np.full(n, value), name, color=[150, 150, 150], width=1.0)


def blueprint() -> rrb.Blueprint:
    def plots(name: str, origin: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=origin)

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="3D replay",
                origin="world",
                # Follow the vehicle, like the MJCF scene's chase camera.
                eye_controls=rrb.EyeControls3D(position=[-1.5, -1.5, 1.6], look_target=[0.0, 0.0, 1.0],
                                               eye_up=[0.0, 0.0, 1.0], tracking_entity="world/vehicle"),
            ),
            rrb.Tabs(
                rrb.Grid(
                    plots("Inertia estimate vs true", "plots/inertia"),
                    plots("Ŵ1 vs true", "plots/w1"),
                    plots("Lyapunov V", "plots/lyapunov"),
                    plots("Rate error e", "plots/rate_error"),
                    plots("Excitation: predicted std of each inertia (%)", "plots/excitation"),
                    name="Identification",
                ),
                rrb.Grid(
                    plots("Position", "plots/position"),
                    plots("Attitude", "plots/attitude"),
                    plots("Body rates", "plots/body_rates"),
                    plots("Position error", "plots/position_error"),
                    name="Tracking",
                ),
                rrb.Grid(
                    plots("Torque", "plots/torque"),
                    plots("Rotor thrust", "plots/rotor_thrust"),
                    name="Actuation",
                ),
            ),
            column_shares=[2, 3],
        ),
        collapse_panels=True,
    )


def write_recording(result: FlightResult, path: str | Path, application_id: str = "quadadapt") -> Path:
    """Write the flight to an ``.rrd`` file with an embedded blueprint; returns the path."""
    path = Path(path)
    scenario = result.scenario
    rec = rr.RecordingStream(application_id, recording_id=f"{scenario.name}-seed{scenario.seed}")
    rec.save(path, default_blueprint=blueprint())
    log = result.log
    n = len(log["t_s"])
    times = rr.TimeColumn(TIMELINE, duration=log["t_s"])
    model = result.vehicle.model
    truth = result.vehicle.truth

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_geometry(rec, model)
    rec.send_columns(
        "world/vehicle",
        indexes=[times],
        columns=rr.Transform3D.columns(translation=log["pos_m"], quaternion=wxyz_to_xyzw(log["quat_wxyz"])),
    )
    rotor_pos = model.site_pos[[model.site(r).id for r in ROTORS]]
    vectors = np.zeros((n * 4, 3))
    vectors[:, 2] = THRUST_ARROW_M_PER_N * log["rotor_thrust_n"].reshape(-1)
    # Static origins and style; the vectors are temporal (a static vectors component would hide them).
    rec.log("world/vehicle/rotor_thrust", rr.Arrows3D.from_fields(origins=rotor_pos, colors=[[255, 200, 0]] * 4, radii=0.006), static=True)
    rec.send_columns(
        "world/vehicle/rotor_thrust",
        indexes=[times],
        columns=rr.Arrows3D.columns(vectors=vectors).partition([4] * n),
    )
    rec.log("world/path/desired", rr.LineStrips3D([log["pos_d_m"]], colors=[[80, 160, 255]], radii=0.004), static=True)
    rec.log("world/path/flown", rr.LineStrips3D([log["pos_m"]], colors=[[255, 90, 60]], radii=0.004), static=True)
    rec.log("world/ground", rr.Boxes3D(half_sizes=[[3, 3, 0.001]], colors=[[60, 70, 80, 120]]), static=True)

    for i, axis in enumerate(AXES):
        _series(rec, f"plots/position/{axis}", times, log["pos_m"][:, i], f"{axis} flown")
        _series(rec, f"plots/position/{axis}_desired", times, log["pos_d_m"][:, i], f"{axis} desired", width=1.0)
        _series(rec, f"plots/position_error/{axis}", times, log["pos_d_m"][:, i] - log["pos_m"][:, i], f"{axis}d − {axis}")
    for i, (angle, rate) in enumerate(zip(ANGLES, RATES)):
        _series(rec, f"plots/attitude/{angle}", times, log["euler_rad"][:, i], f"{angle} (rad)")
        _series(rec, f"plots/attitude/{angle}_desired", times, log["eta_d_filtered_rad"][:, i], f"{angle}d filtered", width=1.0)
        _series(rec, f"plots/body_rates/{rate}", times, log["nu_rad_s"][:, i], f"{rate} (rad/s)")
        _series(rec, f"plots/body_rates/{rate}_desired", times, log["nu_d_rad_s"][:, i], f"{rate}d", width=1.0)
        _series(rec, f"plots/rate_error/{rate}", times, log["e_rad_s"][:, i], f"e_{rate}")
        _series(rec, f"plots/torque/{rate}_commanded", times, log["tau_cmd_nm"][:, i], f"τ{rate} commanded")
        _series(rec, f"plots/torque/{rate}_achieved", times, log["wrench_achieved"][:, i + 1], f"τ{rate} after mixer", width=1.0)
    for i, label in enumerate(("Ix", "Iy", "Iz")):
        _series(rec, f"plots/inertia/{label}/estimate", times, log["w2_hat_kg_m2"][:, i], f"{label} estimate (kg·m²)")
        _constant(rec, f"plots/inertia/{label}/true", times, truth.diag_kg_m2[i], n, f"{label} true")
        _series(rec, f"plots/w1/{AXES[i]}/estimate", times, log["w1_hat"][:, i], f"Ŵ1_{AXES[i]} estimate")
        _constant(rec, f"plots/w1/{AXES[i]}/true", times, truth.w1[i], n, f"W1_{AXES[i]} true")
    for i in range(4):
        _series(rec, f"plots/rotor_thrust/rotor{i + 1}", times, log["rotor_thrust_n"][:, i], f"rotor {i + 1} (N)")
    if result.vehicle.max_thrust_n is not None:
        _constant(rec, "plots/rotor_thrust/limit", times, result.vehicle.max_thrust_n, n, "f_max")
    if "lyapunov_v" in log:  # the paper's law in the control role logs its Lyapunov function
        _series(rec, "plots/lyapunov/V", times, log["lyapunov_v"], "V (28)")
    if n > 2:
        t_ex, std_pct, _ = excitation_over_time(log, model, truth.com_m, np.array(scenario.vehicle.nominal.inertia_kg_m2))
        ex_times = rr.TimeColumn(TIMELINE, duration=t_ex)
        for i, label in enumerate(("Ix", "Iy", "Iz")):
            _series(rec, f"plots/excitation/{label}", ex_times, np.minimum(std_pct[:, i], 100.0), f"{label} predicted std % (capped at 100)")
        _constant(rec, "plots/excitation/limit", ex_times, MAX_STD_PCT, len(t_ex), "identifiable below")
    rec.flush()
    rec.disconnect()
    return path
