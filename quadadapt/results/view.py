"""``quadadapt view RUN...``: one run's recording, or several runs compared in one viewer.

A comparison is a recording of its own (application :data:`recording.COMPARISON_APPLICATION_ID`,
its own layout, so that a viewer holding a run's layout does not apply it to a comparison; an id
derived from the runs' ids, a name listing them), built from each run folder's ``summary.json``
and, where the folder has one, ``flight.npz``: each estimate of each run on the same plot, the
series named by run, one hue per run. A truth every run shares (the logged series where events
change the plant) is drawn once, in grey; different truths each in its run's hue, lighter. A sweep flight
folder (``summary.json`` and ``scenario.yaml``, no log) contributes its final estimate as one
marker at the end of its flight and its true value as a line; the *Runs* document says which
runs are shown in full and which by their summary only.

Viewers: the native viewer, or ``--serve`` a web viewer; either is bound to 127.0.0.1 unless
another address is asked for, and stops when the command does (Ctrl-C) unless
``--keep-serving``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import uuid
from dataclasses import dataclass, field
from types import SimpleNamespace
from pathlib import Path
from typing import Any

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results import style
from quadadapt.results.outputs import atomic_path, check_file_target
from quadadapt.results.run_folder import LOG, RECORDING, SCENARIO, SUMMARY, RunFolderError, load_log, load_summary, load_text

INERTIA = ("Ix", "Iy", "Iz")
AXES = ("x", "y", "z")


@dataclass
class Run:
    folder: Path
    label: str
    slug: str
    summary: dict[str, Any]
    log: dict[str, np.ndarray] | None
    recording_id: str
    event_specs: list = field(default_factory=list)  # the scenario's events, sorted by time (labels only)

    @property
    def duration_s(self) -> float:
        return float(self.summary.get("sim_time_s") or 0.0)


MAX_SWEEP_FLIGHTS = 40
MAX_BENCHMARK_FLIGHTS = 60  # a benchmark folder: this many flights at most, the same seeds of every case
MAX_LEGEND_RUNS = 4
BENCHMARK_SUITE = "suite.yaml"  # a benchmark folder's resolved suite: its paths, conditions, seeds, baseline


def benchmark_flights(folder: str | Path) -> list[tuple[Path, str, str]] | None:
    """A benchmark folder's flights (``flights/PATH-CONDITION-sSEED``, the shadow estimators'
    flights; the baseline's are left out), in case order then seed order, each with its label
    (``PATH/CONDITION sSEED``) and its entity path (``PATH--CONDITION/sSEED``: the viewer's
    tree shows case, then seeds); None when ``folder`` is not a benchmark folder (no readable
    ``suite.yaml`` with paths, conditions and seeds beside its ``flights/``)."""
    import yaml

    folder = Path(folder)
    try:
        suite = yaml.safe_load((folder / BENCHMARK_SUITE).read_text()) if (folder / "flights").is_dir() else None
        paths, conditions, seeds = list(suite["paths"]), list(suite["conditions"]), list(suite["resolved"]["seeds"])
    except (OSError, yaml.YAMLError, TypeError, KeyError):
        return None
    out = []
    for p in paths:
        for c in conditions:
            for seed in seeds:
                flight = folder / "flights" / f"{p}-{c}-s{seed}"
                if (flight / SUMMARY).is_file():
                    out.append((flight, f"{p}/{c} s{seed}", f"{_slug(f'{p}--{c}')}/s{seed}"))
    return out


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_") or "run"


def _benchmark_labels(folders: list[Path]) -> dict[Path, tuple[str, str]]:
    """Label and entity path of each folder that is a benchmark's flight (see :func:`benchmark_flights`)."""
    out: dict[Path, tuple[str, str]] = {}
    for parent in {f.parent.parent for f in folders if f.parent.name == "flights"}:
        for flight, label, slug in benchmark_flights(parent) or []:
            out[flight] = (label, slug)
    return out


def expand_run_dirs(run_dirs: list[str | Path]) -> tuple[list[Path], list[str]]:
    """Run folders, with a sweep's output folder (``DIR/flights/NNNNN``) standing for its
    first :data:`MAX_SWEEP_FLIGHTS` flights and a benchmark folder for its flights grouped by
    case (:func:`benchmark_flights`; the first seeds of every case, at most
    :data:`MAX_BENCHMARK_FLIGHTS` in all); returns the folders and notes on what was left out."""
    folders, notes = [], []
    for d in map(Path, run_dirs):
        flights = d / "flights"
        bench = benchmark_flights(d) if not (d / SUMMARY).exists() else None
        if bench:
            cases = list(dict.fromkeys(label.rsplit(" ", 1)[0] for _, label, _ in bench))
            per_case = max(1, MAX_BENCHMARK_FLIGHTS // len(cases))
            kept, seen = [], {}
            for flight, label, _ in bench:
                case = label.rsplit(" ", 1)[0]
                seen[case] = seen.get(case, 0) + 1
                if seen[case] <= per_case:
                    kept.append(flight)
            shown = f"{len(kept)} of {len(bench)} flights" if len(kept) < len(bench) else f"its {len(bench)} flights"
            notes.append(f"{d}: benchmark of {len(cases)} cases, showing {shown} grouped by case"
                         + (f" (the first {per_case} seeds of each; name flight folders to pick others)" if len(kept) < len(bench) else "")
                         + "; the baseline's flights are left out")
            folders += kept
            continue
        try:
            found = sorted(f for f in flights.iterdir() if (f / SUMMARY).is_file()) \
                if not (d / SUMMARY).exists() and flights.is_dir() else None
        except OSError:  # an unreadable folder: the loader says what is wrong with it
            found = None
        if found:  # a sweep's flights; an empty or unreadable one is reported by the loader
            if len(found) > MAX_SWEEP_FLIGHTS:
                notes.append(f"{d}: showing the first {MAX_SWEEP_FLIGHTS} of {len(found)} flights (name flight folders to pick others)")
            folders += found[:MAX_SWEEP_FLIGHTS]
        else:
            folders.append(d)
    return folders, notes


# What the comparison reads of each run: summary fields and log columns (checked when loaded).
SUMMARY_FIELDS = ("scenario", "variant", "status", "seed", "expectations_passed", "sim_time_s", "inertia_true_kg_m2",
                  "w1_true", "inertia_final_estimate_kg_m2", "w1_final_estimate", "inertia_error_pct")
LOG_COLUMNS = ("t_s", "w2_hat_kg_m2", "w1_hat", "pos_m", "pos_d_m", "e_rad_s")
TRUTH_COLUMN = "true_inertia_kg_m2"  # the truth over time, where the run logs one (realism, events)
# And what one run's layout (run_blueprint_file) reads: every plot of the recording.
PLOT_COLUMNS = LOG_COLUMNS + ("euler_rad", "eta_d_filtered_rad", "nu_rad_s", "nu_d_rad_s", "tau_cmd_nm", "wrench_achieved",
                              "rotor_thrust_n")
RRD_MAGIC = b"RRF2"  # the first bytes of every Rerun recording file


def load_runs(run_dirs: list[str | Path], errors: list[str] | None = None) -> list[Run]:
    """Run folders with unique labels (the folder name, or parent/name where names repeat); a
    sweep's output folder stands for its flights, a benchmark folder for its flights labelled
    ``PATH/CONDITION sSEED`` and logged under ``.../PATH--CONDITION/sSEED`` (case, then seed). An unreadable folder raises
    :class:`RunFolderError`, or, when ``errors`` is given, is skipped with its one-line reason
    appended there."""
    from quadadapt.results.recording import recording_id

    if not run_dirs:
        raise QuadadaptError("view: give at least one run folder")
    folders, _ = expand_run_dirs(run_dirs)
    loaded = []
    for f in folders:
        try:
            summary = load_summary(f, SUMMARY_FIELDS)
            scenario_text = load_text(f, SCENARIO)
            log = load_log(f, require=LOG_COLUMNS, columns=LOG_COLUMNS + (TRUTH_COLUMN,)) if (f / LOG).exists() else None
        except RunFolderError as exc:
            if errors is None:
                raise
            errors.append(str(exc))
            continue
        loaded.append((f, summary, scenario_text, log))
    names = [f.name for f, *_ in loaded]
    labels = [f"{f.absolute().parent.name}/{f.name}" if names.count(f.name) > 1 else f.name for f, *_ in loaded]
    labels = [f"{label}#{i + 1}" if labels.count(label) > 1 else label for i, label in enumerate(labels)]
    found = _benchmark_labels([f for f, *_ in loaded])  # a benchmark's flights: case, then seed
    grouped = [found.get(f) for f, *_ in loaded]  # by position: a folder may be named twice
    plain = [g[0] for g in grouped if g is not None]
    for k, (f, *_) in enumerate(loaded):
        if grouped[k] is not None and plain.count(grouped[k][0]) > 1:
            # the same case in two benchmarks (or one folder named twice): the benchmark folder first
            bench = f.parent.parent.absolute().name
            grouped[k] = (f"{bench}: {found[f][0]}", f"{_slug(bench)}/{found[f][1]}")
    for k, g in enumerate(grouped):  # still the same: numbered, as other runs are
        if g is not None and [h[0] if h else None for h in grouped[:k]].count(g[0]):
            grouped[k] = (f"{g[0]}#{k + 1}", f"{g[1]}_{k + 1}")
    runs = []
    for (f, summary, scenario_text, log), label, group in zip(loaded, labels, grouped):
        if scenario_text is None:
            scenario_text = json.dumps(summary, sort_keys=True)
        slug = re.sub(r"[^A-Za-z0-9_-]+", "_", label).strip("_") or "run"
        if group is not None:
            label, slug = group
        runs.append(Run(f, label, slug, summary, log, recording_id(f, scenario_text), _event_specs(scenario_text)))
    return runs


def _num(x: float | None) -> float:
    return math.nan if x is None else float(x)


def _union(ranges: list[tuple[float, float] | None]) -> tuple[float, float] | None:
    ranges = [r for r in ranges if r is not None]
    return (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else None


def write_comparison(run_dirs: list[str | Path] | list[Run], path: str | Path, include_transient: bool = False) -> Path:
    """Write the comparison recording of several run folders (or runs already loaded) to
    ``path`` (``.rrd``), atomically."""
    runs = run_dirs if run_dirs and all(isinstance(r, Run) for r in run_dirs) else load_runs(run_dirs)
    path = Path(path)
    with atomic_path(path) as tmp, np.errstate(all="ignore"):
        _write_comparison(runs, tmp, include_transient)
    return path


def _write_comparison(runs: list[Run], path: Path, include_transient: bool) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    from quadadapt.results.recording import COMPARISON_APPLICATION_ID, TIMELINE, log_ground, marker_series, path_bounds

    comparison_id = str(uuid.uuid5(uuid.NAMESPACE_URL, "quadadapt-compare:" + ",".join(r.recording_id for r in runs)))
    rec = rr.RecordingStream(COMPARISON_APPLICATION_ID, recording_id=comparison_id)

    # plot origin -> list of (t, values) for the y range; title per origin
    plots: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    titles: dict[str, str] = {}
    pending: list[tuple[str, Any]] = []  # (entity, style) logged after the blueprint

    def line(origin: str, entity: str, t: np.ndarray, v: np.ndarray, name: str, rgb, reference: bool = False,
             lighten: bool = True) -> None:
        color = style.lighter(rgb, 0.35) if reference and lighten else rgb
        pending.append((entity, rr.SeriesLines(names=name, widths=1.0 if reference else 2.0, colors=[color])))
        pending.append((entity, (t, np.asarray(v, dtype=float))))
        # A reference (true value) has no transient: ranged whole (its least and greatest value, at
        # the end, so the transient cut keeps both: a truth that steps at an event is held whole).
        v = np.asarray(v, dtype=float)
        if reference:
            finite = v[np.isfinite(v)]
            if finite.size:
                plots.setdefault(origin, []).append((np.array([t[-1], t[-1]]), np.array([finite.min(), finite.max()])))
        else:
            plots.setdefault(origin, []).append((t, v))

    def point(origin: str, entity: str, t_s: float, value: float, name: str, rgb) -> None:
        pending.append((entity, rr.SeriesPoints(names=name, colors=[rgb], markers="circle", marker_sizes=6.0)))
        pending.append((entity, (np.array([t_s]), np.array([value], dtype=float))))
        plots.setdefault(origin, []).append((np.array([t_s]), np.array([value], dtype=float)))

    truths = [_truth_of(run) for run in runs]
    shared = _shared(truths)
    for k, run in enumerate(runs):
        rgb = style.RUN_RGB[k % len(style.RUN_RGB)]
        s, log = run.summary, run.log
        t_end = run.duration_s
        t_true, inertia_true, w1_true = truths[k]
        for i, ix in enumerate(INERTIA):
            origin = f"compare/inertia/{ix}"
            titles[origin] = f"{ix}: each run's estimate and true value (kg·m²)"
            if log is not None:
                line(origin, f"{origin}/{run.slug}/estimate", log["t_s"], log["w2_hat_kg_m2"][:, i], f"{run.label}: {ix} estimate (kg·m²)", rgb)
            else:
                point(origin, f"{origin}/{run.slug}/final", t_end, _num(s["inertia_final_estimate_kg_m2"][i]), f"{run.label}: {ix} final estimate, summary only (kg·m²)", rgb)
            if shared is None:
                line(origin, f"{origin}/{run.slug}/true", t_true, inertia_true[:, i], f"{run.label}: {ix} true (kg·m²)", rgb, True)
        for i, a in enumerate(AXES):
            origin = f"compare/w1/{a}"
            titles[origin] = f"Ŵ1_{a}: each run's estimate and true value (1)"
            if log is not None:
                line(origin, f"{origin}/{run.slug}/estimate", log["t_s"], log["w1_hat"][:, i], f"{run.label}: Ŵ1_{a} estimate (1)", rgb)
            else:
                point(origin, f"{origin}/{run.slug}/final", t_end, _num(s["w1_final_estimate"][i]), f"{run.label}: Ŵ1_{a} final, summary only (1)", rgb)
            if shared is None and log is not None:
                line(origin, f"{origin}/{run.slug}/true", t_true, w1_true[:, i], f"{run.label}: W1_{a} true (1)", rgb, True)
        if log is not None:
            titles["compare/position_error"] = "Position error |pd − p| of each run (m)"
            titles["compare/rate_error"] = "Rate error |e| of each run (rad/s)"
            line("compare/position_error", f"compare/position_error/{run.slug}", log["t_s"], np.linalg.norm(log["pos_d_m"] - log["pos_m"], axis=1),
                 f"{run.label}: |pd − p| (m)", rgb)
            line("compare/rate_error", f"compare/rate_error/{run.slug}", log["t_s"], np.linalg.norm(log["e_rad_s"], axis=1), f"{run.label}: |e| (rad/s)", rgb)

    if shared is not None:  # one truth for every run: drawn once, in no run's hue
        t_true, inertia_true, w1_true = shared
        for i, ix in enumerate(INERTIA):
            line(f"compare/inertia/{ix}", f"compare/inertia/{ix}/true", t_true, inertia_true[:, i], f"{ix} true, all runs (kg·m²)",
                 style.SHARED_TRUTH_RGB, True, lighten=False)
        if any(r.log is not None for r in runs):
            for i, a in enumerate(AXES):
                line(f"compare/w1/{a}", f"compare/w1/{a}/true", t_true, w1_true[:, i], f"W1_{a} true, all runs (1)",
                     style.SHARED_TRUTH_RGB, True, lighten=False)

    # Beyond a few runs a legend would cover the plot: the Runs table names each run's hue instead.
    legend = len(runs) <= MAX_LEGEND_RUNS

    # Every run's events marked on every plot (a dotted vertical line, as in a run's recording),
    # across the plot's steady and whole ranges; drawn after the ranges are taken, not in them.
    marks = _comparison_marks(runs)
    for origin, data in list(plots.items()):
        ranges = [_union([style.steady_range(t, [v], whole or len(t) < 2, pad=0.0) for t, v in data]) for whole in (False, True)]
        mark = marker_series(origin, marks, ranges)
        if mark is not None:
            pending.append((mark.path, rr.SeriesPoints(names=mark.name, colors=[mark.color], markers="circle", marker_sizes=1.2)))
            pending.append((mark.path, (mark.t, mark.values)))

    def view(origin: str, rows: int = 3) -> rrb.TimeSeriesView:
        data = plots.get(origin, [])
        raw = _union([style.steady_range(t, [v], include_transient or len(t) < 2, pad=0.0) for t, v in data])
        y = None if raw is None else style.steady_range(np.zeros(2), [np.array(raw)], True)  # padded once, on the union
        corner = "RightTop"
        if legend:
            y = style.room_for_legend(y, data, len(data), plot_px=style.plot_height_px(rows))  # room on the right for the legend
        return rrb.TimeSeriesView(name=titles[origin], origin=origin,
                                  axis_y=rrb.ScalarAxis(range=y, zoom_lock=False) if y is not None else None,
                                  plot_legend=rrb.PlotLegend(corner=getattr(rrb.components.Corner2D, corner), visible=legend))

    tabs = [rrb.Vertical(*(view(f"compare/inertia/{ix}") for ix in INERTIA), name="Inertia"),
            rrb.Vertical(*(view(f"compare/w1/{a}") for a in AXES), name="Ŵ1")]
    if "compare/position_error" in plots:
        tabs.append(rrb.Vertical(view("compare/position_error", 2), view("compare/rate_error", 2), name="Tracking errors"))
    with_log = [r for r in runs if r.log is not None]
    left = [rrb.TextDocumentView(name="Runs compared", origin="compare/runs")]
    if with_log:
        lo, hi = path_bounds(*(r.log["pos_m"] for r in with_log))
        c = 0.5 * (lo + hi)
        span = float(max(hi[0] - lo[0], hi[1] - lo[1], 1.0)) + 1.0
        left.insert(0, rrb.Spatial3DView(name="Flown paths (one hue per run)", origin="world",
                                         eye_controls=rrb.EyeControls3D(position=[c[0] - span, c[1] - span, c[2] + 0.8 * span],
                                                                        look_target=list(c), eye_up=[0.0, 0.0, 1.0])))
    bp = rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 2] if with_log else None), rrb.Tabs(*tabs), column_shares=[2, 3]),
                       collapse_panels=True)
    rec.save(path, default_blueprint=bp)
    rec.send_recording_name("compare: " + " vs ".join(r.label for r in runs))
    for entity, item in pending:
        if isinstance(item, tuple):
            rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=item[0])], columns=rr.Scalars.columns(scalars=item[1]))
        else:
            rec.log(entity, item, static=True)
    if with_log:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        log_ground(rec, lo, hi)
        for k, run in enumerate(runs):
            if run.log is None:
                continue
            rgb = style.RUN_RGB[k % len(style.RUN_RGB)]
            rec.log(f"world/{run.slug}/path", rr.LineStrips3D([run.log["pos_m"]], colors=[rgb], radii=0.005), static=True)
            rec.log(f"world/{run.slug}/now", rr.Points3D.from_fields(colors=[rgb], radii=0.04), static=True)
            rec.send_columns(f"world/{run.slug}/now", indexes=[rr.TimeColumn(TIMELINE, duration=run.log["t_s"])],
                             columns=rr.Points3D.columns(positions=run.log["pos_m"]).partition([1] * len(run.log["t_s"])))
    rec.log("compare/runs", rr.TextDocument(runs_markdown(runs), media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()


def _event_specs(scenario_text: str) -> list:
    """The events of a run's scenario text, sorted by time, as plain records (for their labels:
    a payload's action, a rotor's name); none where the text cannot be read."""
    import yaml

    try:
        raw = yaml.safe_load(scenario_text)
    except yaml.YAMLError:
        return []
    events = raw.get("events") if isinstance(raw, dict) else None
    if not isinstance(events, list):
        return []
    specs = [SimpleNamespace(**e) for e in events if isinstance(e, dict) and isinstance(e.get("t_s"), (int, float))]
    return sorted(specs, key=lambda e: e.t_s)


def _comparison_marks(runs: list[Run]) -> list:
    """The events of every run (one mark per distinct time and kind; the run named where not every
    run has it)."""
    from quadadapt.results.recording import EventMark, event_marks

    per_run = [event_marks(r.summary, r.event_specs) for r in runs]
    seen: dict[tuple[float, str], list[str]] = {}
    for run, marks in zip(runs, per_run):
        for m in marks:
            seen.setdefault((round(m.t_s, 9), m.short), []).append(run.label)
    out = []
    for (t_s, short), labels in sorted(seen.items()):
        who = "" if len(labels) == len(runs) else f" ({', '.join(labels)})"
        out.append(EventMark(t_s, short + who, short + who))
    return out


def _truth_of(run: Run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A run's truth over time: (t (s), inertia (n, 3) kg·m², W1 (n, 3)); the logged series where
    the plant changed, else the summary's truth held over the flight."""
    s, log = run.summary, run.log
    inertia = np.array(s["inertia_true_kg_m2"], dtype=float)
    w1 = np.array(s["w1_true"], dtype=float)
    if log is not None:
        t = log["t_s"]
        column = log.get(TRUTH_COLUMN)
        if column is not None and column.shape == (len(t), 3) and len(t) and np.ptp(column, axis=0).max() > 0:
            ix, iy, iz = column.T
            return t, column, np.stack([(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz], axis=1)
        t = t[[0, -1]] if len(t) else np.array([0.0, run.duration_s])
    else:
        t = np.array([0.0, run.duration_s])
    return t, np.tile(inertia, (len(t), 1)), np.tile(w1, (len(t), 1))


def _shared(truths: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The one truth of every run (over the longest flight) when they all have the same one,
    else None. Constant truths are compared by value; changing ones sample by sample."""
    def constant(tr):
        return np.ptp(tr[1], axis=0).max(initial=0.0) == 0 and np.ptp(tr[2], axis=0).max(initial=0.0) == 0

    first = truths[0]
    if all(constant(tr) for tr in truths):
        if all(np.array_equal(tr[1][0], first[1][0]) and np.array_equal(tr[2][0], first[2][0], equal_nan=True) for tr in truths):
            t_end = max(float(tr[0][-1]) for tr in truths)
            return np.array([0.0, t_end]), first[1][[0, 0]], first[2][[0, 0]]
        return None
    if all(np.array_equal(tr[0], first[0]) and np.array_equal(tr[1], first[1]) for tr in truths):
        return first
    return None


def runs_markdown(runs: list[Run]) -> str:
    # Four narrow columns: the table fits the panel beside the 3D view; the rest is one line per run.
    lines = ["| run | hue | verdict | final error Ix / Iy / Iz (%) |", "|---|---|---|---|"]
    details = []
    for k, r in enumerate(runs):
        s = r.summary
        err = " / ".join("n/a" if e is None else f"{e:+.2f}" for e in s["inertia_error_pct"])
        shown = "full log" if r.log is not None else "summary only"
        verdict = "pass" if s.get("expectations_passed") else "**FAIL**"
        hue = style.RUN_HUE_NAMES[k % len(style.RUN_HUE_NAMES)]
        lines.append(f"| {r.label} | {hue} | {verdict} | {err} |")
        details.append(f"- **{r.label}**: {s['scenario']} · {s['variant']} · seed {s.get('seed', '?')}, status {s['status']}, {shown}")
    lines += [""] + details
    lines += ["", "*summary only*: a sweep flight without flight.npz, shown by its final estimates (one marker each, at the end "
              "of its flight) and its true values (lighter lines; one grey line when every run has the same truth).", "",
              "Folders: " + ", ".join(f"`{r.folder}`" for r in runs)]
    return "\n".join(lines)


def rerun_executable() -> str:
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not Path(exe).exists() and not shutil.which(exe):
        raise QuadadaptError("view: the rerun viewer is not installed (it comes with rerun-sdk)")
    return exe


def has_display() -> bool:
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def viewer_command(files: list[str], serve: bool, bind: str = "127.0.0.1", web_port: int = 9090, grpc_port: int = 9876) -> list[str]:
    """The rerun command line: a native viewer, or a web viewer served on ``bind``. A native
    viewer is always a new one (``--new``): a viewer already running holds the layout of the
    application id it showed first (with that run's y ranges) and would apply it to these files."""
    cmd = [rerun_executable(), "--bind", bind]
    if serve:
        cmd += ["--port", str(grpc_port), "--serve-web", "--web-viewer-port", str(web_port)]
    else:
        cmd += ["--new"]
    return cmd + list(files)


def open_viewer(files: list[str], serve: bool, keep_serving: bool = False, bind: str = "127.0.0.1",
                web_port: int = 9090, grpc_port: int = 9876) -> int:
    """Start the viewer. By default wait for it (Ctrl-C stops it, and the server with it);
    with ``keep_serving`` leave it running and return at once."""
    if not serve and not has_display():
        raise QuadadaptError("view: no display here; use --serve to serve a web viewer (on 127.0.0.1) instead")
    cmd = viewer_command(files, serve, bind, web_port, grpc_port)
    if serve:
        print(f"serving on http://{bind}:{web_port} (gRPC port {grpc_port})" + ("" if keep_serving else "; Ctrl-C stops it"), flush=True)
    proc = subprocess.Popen(cmd, start_new_session=keep_serving)
    if keep_serving:
        print(f"viewer left running as process {proc.pid} (stop it with: kill {proc.pid})")
        return 0
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
        return 0


def run_blueprint_file(run_dir: str | Path, path: str | Path, include_transient: bool) -> Path | None:
    """A ``.rbl`` layout for one run's recording with its y ranges recomputed (to include the
    transient), written atomically; None when the folder has no log."""
    from quadadapt.results.recording import APPLICATION_ID, add_event_marks, blueprint, event_marks, plots_of_log, top_view_frame

    run_dir = Path(run_dir)
    if not (run_dir / LOG).exists():
        return None
    summary = load_summary(run_dir, ("inertia_true_kg_m2", "w1_true", "rotor_thrust_limit_n"))
    log = load_log(run_dir, require=PLOT_COLUMNS)
    limit = summary.get("rotor_thrust_limit_n")
    with np.errstate(all="ignore"):
        plots = plots_of_log(log, np.array(summary["inertia_true_kg_m2"], dtype=float), np.array(summary["w1_true"], dtype=float), limit,
                             summary)
        add_event_marks(plots, log["t_s"], event_marks(summary))
        center, height = top_view_frame(log["pos_m"], log["pos_d_m"])
        with atomic_path(path) as tmp:
            blueprint(log, plots, include_transient, center, height).save(APPLICATION_ID, str(tmp))
    return Path(path)


def _recording(run: Path) -> Path | None:
    """The run's ``recording.rrd`` when it has one (checked to be a Rerun recording)."""
    path = run / RECORDING
    if not path.exists():
        return None
    if not path.is_file():  # checked before opening: a pipe of that name would block
        raise RunFolderError(f"{path}: is not a regular file")
    try:
        with open(path, "rb") as f:
            magic = f.read(len(RRD_MAGIC))
    except OSError as exc:
        raise RunFolderError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    if magic != RRD_MAGIC:
        raise RunFolderError(f"{path}: not a Rerun recording")
    return path


def view_files(run_dirs: list[str] | list[Run], out: str | Path, include_transient: bool, save: bool = False) -> list[str]:
    """What to open: one run's recording (with a recomputed layout when asked), or the
    comparison of several written to ``out``. With ``save`` one run's recording is copied to
    ``out`` (and its layout beside it, ``.rbl``)."""
    runs = run_dirs if run_dirs and all(isinstance(r, Run) for r in run_dirs) else load_runs(run_dirs)
    recording = _recording(runs[0].folder) if len(runs) == 1 else None
    if recording is None:
        return [str(write_comparison(runs, out, include_transient))]
    layout = Path(out).with_suffix(".rbl")
    if include_transient and save:
        check_file_target(layout, (".rbl",), "--save")
    files = [str(recording)]
    if save:
        with atomic_path(out) as tmp:
            shutil.copyfile(recording, tmp)
        files = [str(out)]
    if include_transient:
        bp = run_blueprint_file(runs[0].folder, layout, True)
        files += [str(bp)] if bp else []
    return files
