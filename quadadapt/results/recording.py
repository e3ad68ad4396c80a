"""Rerun recording of a flight, written from the buffered log as columns (one ``send_columns``
per series; one ``rr.log`` per sample is ~100× slower).

Identity: every recording has the application id :data:`APPLICATION_ID`, a recording id derived
from its run folder and resolved scenario (:func:`recording_id`: the same folder and scenario
give the same id, two folders never share one, so two runs opened together never merge), and a
name that says scenario, variant and seed.

Layout: ``world/`` is the 3D scene (vehicle geometry read from the compiled MJCF, its pose over
time, rotor thrust arrows scaled to the arm length, the flown and desired trails up to now, the
current setpoint, a ground grid); ``plots/`` holds the time series (style: :mod:`style`);
``run/`` the resolved scenario, the summary with its verdict and the legend, as text documents.
The blueprint embedded in the file opens with a chase view and a top view beside tabs of plots.
Rerun quaternions are xyzw; MuJoCo's are wxyz: converted here and nowhere else.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from quadadapt.plant.vehicle import BODY, ROTORS
from quadadapt.results import style
from quadadapt.results.analysis import MAX_STD_PCT, excitation_over_time
from quadadapt.sim.flight import FlightResult

TIMELINE = "sim_time"
APPLICATION_ID = "quadadapt"
COMPARISON_APPLICATION_ID = "quadadapt-compare"
_NAMESPACE = uuid.UUID("5f0c2a3e-6a55-4c1e-9d0b-7a1f3c9e2b10")  # fixed: ids are stable across machines
AXES = ("x", "y", "z")
RATES = ("p", "q", "r")
ANGLES = ("φ", "θ", "ψ")
INERTIA = ("Ix", "Iy", "Iz")
TRAIL_HZ = 10.0  # a new trail segment list every 0.1 s of flight
TRAIL_POINT_HZ = 25.0


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(quat_wxyz)[..., [1, 2, 3, 0]]


def recording_id(run_dir: str | Path, scenario_text: str) -> str:
    """A UUID from the run folder's resolved path and its resolved scenario: deterministic, and
    different for two folders (or two scenarios) so that their recordings never merge."""
    return str(uuid.uuid5(_NAMESPACE, f"{Path(run_dir).resolve()}\n{scenario_text}"))


def recording_name(scenario: str, variant: str, seed: int, run_dir: str | Path | None = None) -> str:
    name = f"{scenario} · {variant} · seed {seed}"
    return f"{name} ({Path(run_dir).name})" if run_dir is not None and Path(run_dir).name != scenario else name


# --------------------------------------------------------------------------- series (data)
@dataclass
class Series:
    """One line of a plot: entity path, values over the log's time, name with unit, colour."""

    path: str
    values: np.ndarray
    name: str
    rgb: tuple[int, int, int]
    reference: bool = False  # truth, desired or limit: lighter, thinner

    @property
    def width(self) -> float:
        return 1.0 if self.reference else 2.0

    @property
    def color(self) -> tuple[int, int, int]:
        return style.lighter(self.rgb, 0.35) if self.reference else self.rgb


@dataclass
class Plot:
    origin: str
    title: str
    series: list[Series]
    t: np.ndarray | None = None  # its own time base, when not the log's


def plots_of_log(log: dict[str, np.ndarray], true_inertia: np.ndarray, true_w1: np.ndarray,
                 max_thrust_n: float | None) -> dict[str, list[Plot]]:
    """Every plot of a run, grouped by tab, as data (the recording logs it, the blueprint ranges
    its axes from it)."""
    n = len(log["t_s"])
    full = lambda v: np.full(n, float(v))  # noqa: E731
    inertia, w1, pos, att, rates, pos_err, rate_err, torque, thrust = ([] for _ in range(9))
    for i, (a, r, ang, ix) in enumerate(zip(AXES, RATES, ANGLES, INERTIA)):
        c = style.AXIS_RGB[i]
        inertia.append(Series(f"plots/inertia/{ix}/estimate", log["w2_hat_kg_m2"][:, i], f"{ix} estimate (kg·m²)", c))
        inertia.append(Series(f"plots/inertia/{ix}/true", full(true_inertia[i]), f"{ix} true (kg·m²)", c, True))
        w1.append(Series(f"plots/w1/{a}/estimate", log["w1_hat"][:, i], f"Ŵ1_{a} estimate (1)", c))
        w1.append(Series(f"plots/w1/{a}/true", full(true_w1[i]), f"W1_{a} true (1)", c, True))
        pos.append(Series(f"plots/position/{a}", log["pos_m"][:, i], f"{a} flown (m)", c))
        pos.append(Series(f"plots/position/{a}_desired", log["pos_d_m"][:, i], f"{a} desired (m)", c, True))
        att.append(Series(f"plots/attitude/{a}", log["euler_rad"][:, i], f"{ang} flown (rad)", c))
        att.append(Series(f"plots/attitude/{a}_desired", log["eta_d_filtered_rad"][:, i], f"{ang} desired, filtered (rad)", c, True))
        rates.append(Series(f"plots/body_rates/{r}", log["nu_rad_s"][:, i], f"{r} flown (rad/s)", c))
        rates.append(Series(f"plots/body_rates/{r}_desired", log["nu_d_rad_s"][:, i], f"{r} desired (rad/s)", c, True))
        pos_err.append(Series(f"plots/position_error/{a}", log["pos_d_m"][:, i] - log["pos_m"][:, i], f"{a}d − {a} (m)", c))
        rate_err.append(Series(f"plots/rate_error/{r}", log["e_rad_s"][:, i], f"e_{r} (rad/s)", c))
        torque.append(Series(f"plots/torque/{r}_commanded", log["tau_cmd_nm"][:, i], f"τ{r} commanded (N·m)", c))
        torque.append(Series(f"plots/torque/{r}_achieved", log["wrench_achieved"][:, i + 1], f"τ{r} after mixer (N·m)", c, True))
    err_pct = 100.0 * (log["w2_hat_kg_m2"] - true_inertia) / true_inertia
    inertia_err = [Series(f"plots/inertia_error/{ix}", err_pct[:, i], f"{ix} error (%)", style.AXIS_RGB[i]) for i, ix in enumerate(INERTIA)]
    for i in range(4):
        thrust.append(Series(f"plots/rotor_thrust/rotor{i + 1}", log["rotor_thrust_n"][:, i], f"rotor {i + 1} (N)", style.ROTOR_RGB[i]))
    if max_thrust_n is not None:
        thrust.append(Series("plots/rotor_thrust/limit", full(max_thrust_n), "f_max (N)", style.NEUTRAL_RGB, True))
    identification = [
        Plot("plots/inertia", "Inertia: estimate and true (kg·m²)", inertia),
        Plot("plots/inertia_error", "Inertia error of the estimate (%)", inertia_err),
        Plot("plots/w1", "Ŵ1: estimate and true (1)", w1),
        Plot("plots/rate_error", "Rate error e (rad/s)", rate_err),
    ]
    if "lyapunov_v" in log:  # the paper's law in the control role logs its Lyapunov function (28)
        lyap = [Series("plots/lyapunov/V", log["lyapunov_v"], "V, eq. (28) (rad²/s²)", style.NEUTRAL_RGB)]
        identification.append(Plot("plots/lyapunov", "Lyapunov function V (rad²/s²)", lyap))
    # Shadow estimators (est_<name>_kg_m2 columns) beside the control-role one, one plot per axis.
    shadows = [k for k in log if k.startswith("est_") and k.endswith("_kg_m2")]
    estimator_plots = []
    if shadows:
        for i, ix in enumerate(INERTIA):
            series = [Series(f"plots/estimators/{ix}/control", err_pct[:, i], f"control-role estimator, {ix} error (%)",
                             style.AXIS_RGB[i])]
            for j, column in enumerate(shadows):
                name = column[len("est_"):-len("_kg_m2")]
                error = 100.0 * (log[column][:, i] - true_inertia[i]) / true_inertia[i]
                series.append(Series(f"plots/estimators/{ix}/{name}", error, f"{name}, {ix} error (%)",
                                     style.ESTIMATOR_RGB[j % len(style.ESTIMATOR_RGB)]))
            estimator_plots.append(Plot(f"plots/estimators/{ix}", f"{ix} error by estimator (%)", series))
    tabs = {
        "Identification": identification,
        "Tracking": [
            Plot("plots/position", "Position: flown and desired (m)", pos),
            Plot("plots/position_error", "Position error (m)", pos_err),
            Plot("plots/attitude", "Attitude: flown and desired (rad)", att),
            Plot("plots/body_rates", "Body rates: flown and desired (rad/s)", rates),
        ],
        "Actuation": [
            Plot("plots/torque", "Torque: commanded and after the mixer (N·m)", torque),
            Plot("plots/rotor_thrust", "Rotor thrust (N)", thrust),
        ],
    }
    if estimator_plots:
        tabs["Estimators"] = estimator_plots
    realism = _realism_plots(log)
    if realism:
        tabs["Realism"] = realism
    return tabs


def _realism_plots(log: dict[str, np.ndarray]) -> list[Plot]:
    """What the controller saw beside the truth, and the plant's changing truth (the columns the
    realism stage logs when a scenario has sensors, wind, events or an actuation delay)."""
    plots = []
    if "nu_meas_rad_s" in log:
        series = []
        for i, r in enumerate(RATES):
            series.append(Series(f"plots/sensed_rates/{r}_true", log["nu_rad_s"][:, i], f"{r} true (rad/s)", style.AXIS_RGB[i], True))
            series.append(Series(f"plots/sensed_rates/{r}", log["nu_meas_rad_s"][:, i], f"{r} measured (rad/s)", style.AXIS_RGB[i]))
        plots.append(Plot("plots/sensed_rates", "Body rates: measured and true (rad/s)", series))
    if "pos_meas_m" in log:
        err = log["pos_meas_m"] - log["pos_m"]
        plots.append(Plot("plots/mocap_error", "Position measurement error (m)",
                          [Series(f"plots/mocap_error/{a}", err[:, i], f"{a} measured − true (m)", style.AXIS_RGB[i])
                           for i, a in enumerate(AXES)]))
    if "attitude_error_rad" in log:
        plots.append(Plot("plots/attitude_error", "Attitude estimate error (rad)",
                          [Series("plots/attitude_error/angle", log["attitude_error_rad"], "angle of the error rotation (rad)",
                                  style.NEUTRAL_RGB)]))
    if "gyro_bias_rad_s" in log:
        plots.append(Plot("plots/gyro_bias", "Gyro bias, true (rad/s)",
                          [Series(f"plots/gyro_bias/{r}", log["gyro_bias_rad_s"][:, i], f"{r} bias (rad/s)", style.AXIS_RGB[i])
                           for i, r in enumerate(RATES)]))
    if "wind_m_s" in log:
        plots.append(Plot("plots/wind", "Wind velocity, world frame (m/s)",
                          [Series(f"plots/wind/{a}", log["wind_m_s"][:, i], f"w_{a} (m/s)", style.AXIS_RGB[i])
                           for i, a in enumerate(AXES)]))
    if "true_inertia_kg_m2" in log and np.ptp(log["true_inertia_kg_m2"], axis=0).max(initial=0.0) > 0:
        plots.append(Plot("plots/true_inertia", "True inertia over the flight (kg·m²)",
                          [Series(f"plots/true_inertia/{ix}", log["true_inertia_kg_m2"][:, i], f"{ix} true (kg·m²)",
                                  style.AXIS_RGB[i]) for i, ix in enumerate(INERTIA)]))
    return plots


def time_series_view(plot: Plot, t: np.ndarray, include_transient: bool, plot_px: float = 280.0) -> rrb.TimeSeriesView:
    """A plot with its y range on the steady part and its legend in the emptiest corner."""
    # References without a transient of their own (desired, true, limit) are ranged whole.
    whole = [s.values for s in plot.series if s.path.endswith(("_desired", "/true", "/limit"))]
    values = [s.values for s in plot.series if not s.path.endswith(("_desired", "/true", "/limit"))]
    t = plot.t if plot.t is not None else t
    y = style.steady_range(t, values, include_transient, whole=whole)
    corner = "RightTop"
    # Room above the data on the right for the legend, so that it covers none of it.
    y = style.room_for_legend(y, [(t, s.values) for s in plot.series], len(plot.series), plot_px=plot_px)
    return rrb.TimeSeriesView(
        name=plot.title,
        origin=plot.origin,
        axis_y=rrb.ScalarAxis(range=y, zoom_lock=False) if y is not None else None,
        plot_legend=rrb.PlotLegend(corner=getattr(rrb.components.Corner2D, corner), visible=True),
    )


def _log_series(rec: rr.RecordingStream, times: rr.TimeColumn, s: Series) -> None:
    rec.log(s.path, rr.SeriesLines(names=s.name, widths=s.width, colors=[s.color]), static=True)
    rec.send_columns(s.path, indexes=[times], columns=rr.Scalars.columns(scalars=np.asarray(s.values, dtype=float)))


# --------------------------------------------------------------------------- 3D scene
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


MAX_GROUND_M = 1e4  # the ground and its grid cover at most this far from the origin (a diverged log can hold any value)
MAX_GRID_LINES = 400  # per direction: the grid's spacing doubles from 0.5 m until it fits


def path_bounds(*paths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) corners of the finite points of ``paths`` (m); the origin where none is finite."""
    pts = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 3) for p in paths])
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        return np.zeros(3), np.zeros(3)
    return pts.min(axis=0), pts.max(axis=0)


def log_ground(rec: rr.RecordingStream, lo: np.ndarray, hi: np.ndarray, path: str = "world/ground") -> None:
    """An opaque ground plate at z = 0 with a 0.5 m grid, covering the flown area plus 3 m."""
    lo, hi = np.clip(lo, -MAX_GROUND_M, MAX_GROUND_M), np.clip(hi, -MAX_GROUND_M, MAX_GROUND_M)
    step = 0.5
    while max(hi[:2] - lo[:2]) + 6.0 > MAX_GRID_LINES * step:
        step *= 2.0
    x0, y0 = np.floor((lo[:2] - 3.0) / step) * step
    x1, y1 = np.ceil((hi[:2] + 3.0) / step) * step
    rec.log(f"{path}/plate", rr.Boxes3D(centers=[[(x0 + x1) / 2, (y0 + y1) / 2, -0.003]], half_sizes=[[(x1 - x0) / 2, (y1 - y0) / 2, 0.002]],
                                       colors=[[58, 66, 78]], fill_mode="solid"), static=True)
    lines = [[[x, y0, 0.0], [x, y1, 0.0]] for x in np.arange(x0, x1 + 1e-9, step)]
    lines += [[[x0, y, 0.0], [x1, y, 0.0]] for y in np.arange(y0, y1 + 1e-9, step)]
    rec.log(f"{path}/grid", rr.LineStrips3D(lines, colors=[[120, 132, 148]], radii=rr.Radius.ui_points(1.0)), static=True)


def log_trail(rec: rr.RecordingStream, path: str, t: np.ndarray, pos: np.ndarray, rgb, radius_ui_points: float) -> None:
    """The path from t = 0 up to now: one line strip per 1/TRAIL_HZ s of flight, each ending at
    the position of that instant (decimated to TRAIL_POINT_HZ), so the viewer's latest-at shows
    the trail flown so far and nothing ahead."""
    if len(t) < 2:
        return
    dt = float(np.median(np.diff(t)))
    every = max(1, int(round(1.0 / (TRAIL_POINT_HZ * dt))))
    key_every = max(1, int(round(1.0 / (TRAIL_HZ * dt))))
    keys = np.arange(0, len(t), key_every)
    strips, lengths = [], []
    for k in keys:
        idx = np.arange(0, k + 1, every)
        if idx[-1] != k:
            idx = np.append(idx, k)
        pts = pos[idx] if len(idx) > 1 else pos[[k, k]]
        strips.append(pts)
        lengths.append(len(pts))
    rec.log(path, rr.LineStrips3D.from_fields(colors=[rgb], radii=rr.Radius.ui_points(radius_ui_points)), static=True)
    rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=t[keys])],
                     columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)))


def thrust_arrow_scale(arm_length_m: float, max_thrust_n: float | None, thrust_n: np.ndarray, hover_n: float) -> tuple[float, float]:
    """(metres per newton, the thrust drawn one arm long): an arrow one arm long is the rotor
    limit, or for ideal rotors the larger of 2.5× hover and the flight's peak."""
    ref = max_thrust_n if max_thrust_n is not None else max(2.5 * hover_n, float(np.max(thrust_n, initial=0.0)))
    return arm_length_m / ref, ref


def _legend_markdown(arm_m: float, ref_n: float) -> str:
    return "\n".join([
        "### 3D legend",
        "- **orange/red line**: flown path, from t = 0 up to now",
        "- **thin blue line**: desired path up to now; **cyan dot**: the current setpoint",
        f"- **yellow arrows**: rotor thrusts; one arm ({arm_m:.3f} m) long = {ref_n:.2f} N",
        "- **grid**: the ground (z = 0), 0.5 m squares",
        "- *Chase*: follows the vehicle (no rotation); *Top*: the whole area from above",
        "",
        "### Plot colours",
        "- one hue per axis: **red** x · p · φ · Ix, **green** y · q · θ · Iy, **blue** z · r · ψ · Iz",
        "- the lighter, thinner line of a hue is its reference (true, desired, after the mixer)",
        f"- y ranges leave out the first {style.TRANSIENT_S:g} s (the transient); "
        "`quadadapt view RUN --include-transient` includes it",
    ])


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as a short markdown document: verdict first, then the numbers."""
    verdict = "PASS: all expectations hold" if summary.get("expectations_passed") else "FAIL: expectations do not hold"
    lines = [f"# {summary['scenario']} · {summary['variant']} · seed {summary.get('seed', '?')}",
             f"**{verdict}** (status `{summary['status']}`)", ""]
    if summary.get("diverged_reason"):
        lines += [f"Diverged at t = {summary['diverged_at_s']:.3f} s: {summary['diverged_reason']}", ""]
    lines += ["| axis | true (kg·m²) | initial | final | error % | offline | error % |", "|---|---|---|---|---|---|---|"]
    def num(key: str, i: int | None = None, spec: str = ".6f") -> str:
        value = summary.get(key)
        value = value[i] if i is not None and value is not None else value
        return "n/a" if value is None else format(value, spec)

    for i, a in enumerate(INERTIA):
        lines.append(f"| {a} | {num('inertia_true_kg_m2', i)} | {num('inertia_initial_estimate_kg_m2', i)} | "
                     f"{num('inertia_final_estimate_kg_m2', i)} | {num('inertia_error_pct', i, '+.2f')} | "
                     f"{num('offline_inertia_kg_m2', i)} | {num('offline_inertia_error_pct', i, '+.2f')} |")
    lines += ["", f"position RMSE {num('position_rmse_m', None, '.4f')} m; rate error RMS {num('rate_error_rms_rad_s', None, '.4f')} rad/s", "",
              "| expectation | value | verdict |", "|---|---|---|"]
    for e in summary.get("expectations", []):
        value = e.get("value")
        value = f"{value:.4g}" if isinstance(value, float) else str(value)
        name = e["name"].replace("|", "\\|")  # a table cell: the bars of |x| escaped
        lines.append(f"| {name} | {value} | {'pass' if e['passed'] else '**FAIL**'} |")
    for w in summary.get("warnings", []):
        lines.append(f"- warning: {w}")
    return "\n".join(lines)


def blueprint(log: dict[str, np.ndarray] | None = None, plots: dict[str, list[Plot]] | None = None,
              include_transient: bool = False, top_center: np.ndarray | None = None, top_height: float = 6.0) -> rrb.Blueprint:
    """The layout of one run: chase and top views beside tabs of plots and of the run's
    documents. With the log, each plot's y range covers its steady part."""
    t = log["t_s"] if log is not None else np.zeros(0)

    def view(p: Plot, rows: int) -> rrb.TimeSeriesView:
        if log is None:
            return rrb.TimeSeriesView(name=p.title, origin=p.origin)
        return time_series_view(p, t, include_transient, style.plot_height_px(rows))

    # A grid of n plots lays them out in two columns: ceil(n / 2) rows.
    tabs = [rrb.Grid(*(view(p, (len(tab) + 1) // 2) for p in tab), name=name) for name, tab in (plots or {}).items()]
    tabs.append(rrb.Horizontal(rrb.TextDocumentView(name="Summary and verdict", origin="run/summary"),
                               rrb.TextDocumentView(name="Scenario (resolved)", origin="run/scenario"), name="Run"))
    c = np.zeros(3) if top_center is None else np.asarray(top_center, dtype=float)
    chase = rrb.Spatial3DView(
        name="Chase (follows the vehicle)",
        origin="world/follow",
        contents=["+ /world/**"],
        line_grid=False,  # the logged ground grid is the ground
        eye_controls=rrb.EyeControls3D(position=[-0.6, -0.6, 0.32], look_target=[0.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0]),
    )
    top = rrb.Spatial3DView(
        name="Top (from above)",
        origin="world",
        line_grid=False,
        eye_controls=rrb.EyeControls3D(position=[c[0], c[1] - 0.01, top_height], look_target=[c[0], c[1], 0.0], eye_up=[0.0, 1.0, 0.0]),
    )
    left = rrb.Vertical(chase, rrb.Horizontal(top, rrb.TextDocumentView(name="Legend", origin="run/legend"), column_shares=[3, 2]),
                        row_shares=[3, 2])
    return rrb.Blueprint(rrb.Horizontal(left, rrb.Tabs(*tabs), column_shares=[2, 3]), collapse_panels=True)


def top_view_frame(pos: np.ndarray, pos_d: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and eye height that fit the whole path in the top view (60° field of view)."""
    lo, hi = path_bounds(pos, pos_d)
    span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1.0)) + 1.0
    return 0.5 * (lo + hi), max(2.5, 1.1 * span)


def write_recording(result: FlightResult, path: str | Path, application_id: str = APPLICATION_ID,
                    summary: dict[str, Any] | None = None) -> Path:
    """Write the flight to an ``.rrd`` file with an embedded blueprint; returns the path. The
    recording id comes from the folder the file is in and the resolved scenario."""
    from quadadapt.results.summary import build_summary
    from quadadapt.scenario import dump_scenario

    path = Path(path)
    scenario = result.scenario
    scenario_text = dump_scenario(scenario)
    summary = summary if summary is not None else build_summary(result)
    log = result.log
    n = len(log["t_s"])
    model = result.vehicle.model
    truth = result.vehicle.truth
    plots = plots_of_log(log, truth.diag_kg_m2, truth.w1, result.vehicle.max_thrust_n)
    excitation = None
    if n > 2:
        t_ex, std_pct, _ = excitation_over_time(log, model, truth.com_m, np.array(scenario.vehicle.nominal.inertia_kg_m2))
        ex = [Series(f"plots/excitation/{label}", np.minimum(std_pct[:, i], 100.0), f"{label} predicted std (%, capped at 100)", style.AXIS_RGB[i])
              for i, label in enumerate(INERTIA)]
        ex.append(Series("plots/excitation/limit", np.full(len(t_ex), MAX_STD_PCT), "identifiable below (%)", style.NEUTRAL_RGB, True))
        excitation = (t_ex, ex)
        plots["Identification"].append(Plot("plots/excitation", "Excitation: predicted std of each inertia (%)", ex, t_ex))
    center, height = top_view_frame(log["pos_m"], log["pos_d_m"]) if n else (np.zeros(3), 6.0)

    rec = rr.RecordingStream(application_id, recording_id=recording_id(path.parent, scenario_text))
    rec.save(path, default_blueprint=blueprint(log, plots, top_center=center, top_height=height))
    rec.send_recording_name(recording_name(scenario.name, scenario.controller.variant, scenario.seed, path.parent))
    times = rr.TimeColumn(TIMELINE, duration=log["t_s"])

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_geometry(rec, model)
    rec.send_columns("world/vehicle", indexes=[times],
                     columns=rr.Transform3D.columns(translation=log["pos_m"], quaternion=wxyz_to_xyzw(log["quat_wxyz"])))
    # The chase view's frame: the vehicle's position without its rotation.
    rec.send_columns("world/follow", indexes=[times], columns=rr.Transform3D.columns(translation=log["pos_m"]))
    rotor_pos = model.site_pos[[model.site(r).id for r in ROTORS]]
    arm_m = float(np.mean(np.linalg.norm(rotor_pos[:, :2], axis=1)))
    hover_n = float(np.sum(model.body_mass) * abs(model.opt.gravity[2]) / 4)
    m_per_n, ref_n = thrust_arrow_scale(arm_m, result.vehicle.max_thrust_n, log["rotor_thrust_n"], hover_n)
    vectors = np.zeros((n * 4, 3))
    vectors[:, 2] = m_per_n * log["rotor_thrust_n"].reshape(-1)
    # Static origins and style; the vectors are temporal (a static vectors component would hide them).
    rec.log("world/vehicle/rotor_thrust", rr.Arrows3D.from_fields(origins=rotor_pos, colors=[style.THRUST_RGB] * 4, radii=0.008), static=True)
    rec.send_columns("world/vehicle/rotor_thrust", indexes=[times], columns=rr.Arrows3D.columns(vectors=vectors).partition([4] * n))
    log_trail(rec, "world/trail/flown", log["t_s"], log["pos_m"], style.FLOWN_RGB, 2.5)
    log_trail(rec, "world/trail/desired", log["t_s"], log["pos_d_m"], style.DESIRED_RGB, 1.5)
    rec.log("world/setpoint", rr.Points3D.from_fields(colors=[style.SETPOINT_RGB], radii=0.02), static=True)
    rec.send_columns("world/setpoint", indexes=[times], columns=rr.Points3D.columns(positions=log["pos_d_m"]).partition([1] * n))
    if n:
        log_ground(rec, *path_bounds(log["pos_m"], log["pos_d_m"]))

    for tab in plots.values():
        for p in tab:
            if p.origin != "plots/excitation":
                for s in p.series:
                    _log_series(rec, times, s)
    if excitation is not None:
        ex_times = rr.TimeColumn(TIMELINE, duration=excitation[0])
        for s in excitation[1]:
            _log_series(rec, ex_times, s)
    rec.log("run/summary", rr.TextDocument(summary_markdown(summary), media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("run/scenario", rr.TextDocument(f"```yaml\n{scenario_text}```", media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("run/legend", rr.TextDocument(_legend_markdown(arm_m, ref_n), media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()
    return path
