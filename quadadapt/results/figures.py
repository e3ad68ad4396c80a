"""``quadadapt figures RUN_DIR``: the paper's Figures 1–8 redrawn from a run's log, plus the
inertia estimates against the truth. Headless (matplotlib's Agg backend; the ``figures`` extra).

Each figure goes to ``RUN_DIR/figures/`` in every format asked for (PNG, PDF, SVG), and
``figures.json`` there lists every figure with the data limits of each of its axes, so that a
reader (or a test) can check what was drawn.

Style (:mod:`style`): one hue per axis; the reference (desired, true, after the mixer) in the
same hue, dashed, thinner and drawn on top of the actual line; units in every label; legends
outside the axes; constrained layout; no offset notation; y ranges on the steady part (the first
0.5 s left out of the range unless ``include_transient``); the 3D path with equal axes.

A plant that changes in flight (events: a payload drop, an inertia step) is drawn against the
truth the log carries at each sample (``true_inertia_kg_m2``), and its errors are taken against
that truth, not the vehicle at the end. Every event applied after the start is marked on every
time axis (a vertical line, and its label on the top axes of the figure). Inertia axes are
scaled (``Ix (×10⁻³ kg·m²)``, ticks 9.75) so that the ticks read as numbers, not as 0.00975.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from quadadapt.errors import OutputError, QuadadaptError
from quadadapt.results import style
from quadadapt.results.analysis import w1_from_inertia
from quadadapt.results.events import checked_events, event_label
from quadadapt.results.outputs import (atomic_path, check_folder_target, commit_folder, discard_folder, record_file,
                                       stage_folder, write_text_atomic)
from quadadapt.results.run_folder import load_log, load_summary

AXES_XYZ = ("x", "y", "z")
FORMATS = ("png", "pdf", "svg")
RC = {
    "axes.formatter.useoffset": False,   # no "+1e-6" offsets that turn wiggles into apparent dynamics
    "axes.formatter.limits": (-5, 6),     # plain numbers from 1e-5 to 1e6
    "font.size": 9,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "lines.linewidth": 1.6,
    "svg.fonttype": "none",               # text stays text in SVG
    "pdf.fonttype": 42,                   # TrueType in PDF (editable, no Type 3)
}
ACTUAL_KW = {"lw": 1.8, "zorder": 2}
REFERENCE_KW = {"lw": 1.1, "ls": (0, (4, 2)), "zorder": 3}
EVENT_KW = {"color": style.mpl(style.EVENT_RGB), "lw": 0.9, "ls": (0, (1, 1.5)), "zorder": 5}
EVENT_GID = "event"  # the gid of an event's marker line and label (a test finds them by it)
SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise QuadadaptError("figures: matplotlib is not installed; pip install 'quadadapt[figures]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend_outside(ax) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)


def _steady(ax, t, series, include_transient: bool, references=None) -> None:
    y = style.steady_range(t, series, include_transient, whole=references)
    if y is not None and all(np.isfinite(y)):
        ax.set_ylim(*y)
    if len(t) > 1 and t[-1] > t[0]:
        ax.set_xlim(float(t[0]), float(t[-1]))


def _three(plt, t, actual, desired, labels, unit, title, include_transient, desired_label="desired", desired_is_reference=True,
           actual_label=""):
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6), layout="constrained")
    for i, ax in enumerate(axes):
        c = style.mpl(style.AXIS_RGB[i])
        ax.plot(t, actual[:, i], color=c, label=f"{labels[i]}{' ' + actual_label if actual_label else ''} ({unit})", **ACTUAL_KW)
        series, references = [actual[:, i]], []
        if desired is not None:
            ax.plot(t, desired[:, i], color=style.mpl(style.lighter(style.AXIS_RGB[i], 0.4)), label=f"{labels[i]} {desired_label} ({unit})", **REFERENCE_KW)
            (references if desired_is_reference else series).append(desired[:, i])
        ax.set_ylabel(f"{labels[i]} ({unit})")
        ax.grid(True, alpha=0.3)
        _steady(ax, t, series, include_transient, references)
        _legend_outside(ax)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    return fig


# What the figures read: the summary's fields and the log's columns (checked before drawing).
SUMMARY_FIELDS = ("inertia_true_kg_m2", "w1_true", "offline_inertia_kg_m2", "status", "diverged_at_s")
LOG_COLUMNS = ("t_s", "nu_rad_s", "nu_d_rad_s", "euler_rad", "eta_d_filtered_rad", "pos_m", "pos_d_m", "w1_hat",
               "w2_hat_kg_m2", "tau_cmd_nm", "wrench_achieved", "e_rad_s")
TRUTH_COLUMN = "true_inertia_kg_m2"  # the truth over time; logged where the flight has plant I/O (sensors, delays, events)
MIN_DPI, MAX_DPI = 10, 600  # 600 dpi is print resolution: a 7 in figure is 4200 px wide (about 60 MB to draw)


def read_run(run_dir: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The summary and log of a run folder, as the figures need them (one error line otherwise).
    The log's truth over time is read where it has one."""
    summary = load_summary(run_dir, SUMMARY_FIELDS)
    checked_events(summary, str(Path(run_dir) / "summary.json"))
    log = load_log(run_dir, require=LOG_COLUMNS, columns=(*LOG_COLUMNS, TRUTH_COLUMN), min_samples=2)
    return summary, log


def truth_series(summary: dict[str, Any], log: dict[str, np.ndarray]) -> np.ndarray:
    """The true principal inertia (n, 3) in kg·m² at each logged sample: the log's own column
    where it has one (it changes at events), else the summary's constant truth."""
    column = log.get(TRUTH_COLUMN)
    if column is not None and column.shape == (len(log["t_s"]), 3):
        return np.asarray(column, dtype=float)
    return np.broadcast_to(np.asarray(summary["inertia_true_kg_m2"], dtype=float), (len(log["t_s"]), 3)).copy()


def _scaled_axis(ax, name: str, unit: str) -> int:
    """Label ``ax``'s y axis ``name (×10⁻ⁿ unit)`` and write its ticks scaled by 10ⁿ (9.75, not
    0.00975), the data left in SI units; n is a multiple of 3 chosen from the y range (0: no
    scaling). Returns the exponent."""
    from matplotlib.ticker import FuncFormatter

    lo, hi = ax.get_ylim()
    top = max(abs(lo), abs(hi))
    exp = 3 * int(np.floor(np.log10(top) / 3)) if np.isfinite(top) and top > 0 else 0
    if exp == 0:
        ax.set_ylabel(f"{name} ({unit})")
        return 0
    scale = 10.0 ** -exp
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v * scale:.6g}"))
    ax.set_ylabel(f"{name} (×10{str(exp).translate(SUPERSCRIPT)} {unit})")
    return exp


def _mark_events(fig, axes, events: list[dict[str, Any]], t: np.ndarray) -> None:
    """A vertical line at each event applied after the first sample on every axes of ``axes``,
    and its label (what, when) just above the top axes, over the line. An
    event at the first sample is part of the vehicle the flight starts with: nothing changes there."""
    if len(t) < 2:
        return
    t0, t1 = float(t[0]), float(t[-1])
    for e in events:
        te = float(e["applied_at_s"])
        if not t0 + 1e-9 < te <= t1:
            continue
        for k, ax in enumerate(axes):
            ax.axvline(te, gid=EVENT_GID, **EVENT_KW)
            if k == 0:
                where = (te - t0) / (t1 - t0)  # near an end the label leans inward, clear of the tick labels
                ha = "left" if where < 0.15 else "right" if where > 0.85 else "center"
                # Above the top axes, over its line: the label covers no data (constrained layout makes room).
                ax.text(te, 1.01, event_label(e), transform=ax.get_xaxis_transform(), ha=ha, va="bottom",
                        fontsize=7, color=EVENT_KW["color"], gid=EVENT_GID, clip_on=False)


def build_figures(run_dir: str | Path, include_transient: bool = False,
                  data: tuple[dict[str, Any], dict[str, np.ndarray]] | None = None) -> dict[str, Any]:
    """Every figure of a run folder, as matplotlib figures (not saved). A flight that diverged
    is drawn as far as it flew; a value the summary leaves undefined (null) is left out."""
    summary, log = data if data is not None else read_run(run_dir)
    summary = {**summary, "events": checked_events(summary, str(Path(run_dir) / "summary.json"))}
    plt = _pyplot()
    plt.rcParams.update(RC)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # A diverged or constant log draws (flat ranges, NaN tails) without matplotlib's warnings.
        warnings.simplefilter("ignore")
        return _draw(plt, summary, log, include_transient)


PLOTTABLE_ABS = 1e15
"""Values beyond this magnitude are drawn as gaps: no state of a flying vehicle reaches them (a
diverged or damaged log can hold anything), and matplotlib's ranges overflow near float64's end."""


def _plottable(values) -> np.ndarray:
    """``values`` as floats, NaN where they are not finite or beyond :data:`PLOTTABLE_ABS`."""
    v = np.array(values, dtype=float)
    return np.where(np.abs(v) <= PLOTTABLE_ABS, v, np.nan)


def _finite_limits(values: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per-column (min, max) over the finite values of ``values`` (n, k); None when there are none."""
    finite = np.where(np.isfinite(values), values, np.nan)
    if not np.isfinite(finite).any(axis=0).all():
        return None
    return np.nanmin(finite, axis=0), np.nanmax(finite, axis=0)


def _draw(plt, summary: dict[str, Any], log: dict[str, np.ndarray], include_transient: bool) -> dict[str, Any]:
    t = log["t_s"]
    log = {k: _plottable(v) for k, v in log.items()}
    true_i = _plottable(truth_series(summary, log))   # (n, 3): the truth at each sample
    true_w1 = _plottable(w1_from_inertia(true_i.T).T)  # W1 of that truth, paper (3)
    changing = bool(np.any(np.ptp(true_i, axis=0) > 0)) if len(true_i) else False
    at_t = " (truth at each t)" if changing else ""
    offline = _plottable(summary["offline_inertia_kg_m2"])  # NaN where no fit was possible
    tr = include_transient
    figs = {
        "fig1_body_rates": _three(plt, t, log["nu_rad_s"], log["nu_d_rad_s"], ("p", "q", "r"), "rad/s", "Fig. 1: body rates p, q, r", tr),
        "fig2_attitude": _three(plt, t, log["euler_rad"], log["eta_d_filtered_rad"], ("φ", "θ", "ψ"), "rad", "Fig. 2: attitude φ, θ, ψ", tr),
        "fig3_position": _three(plt, t, log["pos_m"], log["pos_d_m"], AXES_XYZ, "m", "Fig. 3: position x, y, z", tr),
        "fig5_w1_error": _three(plt, t, log["w1_hat"] - true_w1, None, ("w̃1_x", "w̃1_y", "w̃1_z"), "1", f"Fig. 5: estimation error w̃1 = Ŵ1 − W1{at_t}", tr),
        "fig6_w2_error": _three(plt, t, log["w2_hat_kg_m2"] - true_i, None, ("w̃2_x", "w̃2_y", "w̃2_z"), "kg·m²", f"Fig. 6: estimation error w̃2 = Ŵ2 − W2⁻¹{at_t}", tr),
        "fig7_torque": _three(plt, t, log["tau_cmd_nm"], log["wrench_achieved"][:, 1:], ("τp", "τq", "τr"), "N·m", "Fig. 7: torque τ, commanded and after the mixer", tr,
                              desired_label="after mixer", desired_is_reference=False, actual_label="commanded"),
    }
    for ax, name in zip(figs["fig6_w2_error"].axes, ("w̃2_x", "w̃2_y", "w̃2_z")):
        _scaled_axis(ax, name, "kg·m²")
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5), layout="constrained")
    err = log["pos_d_m"] - log["pos_m"]
    for i, a in enumerate(AXES_XYZ):
        axes[0].plot(t, err[:, i], color=style.mpl(style.AXIS_RGB[i]), label=f"{a}d − {a} (m)", lw=1.4)
    axes[0].set_ylabel("position error (m)")
    for i, r in enumerate(("p", "q", "r")):
        axes[1].plot(t, log["e_rad_s"][:, i], color=style.mpl(style.AXIS_RGB[i]), label=f"e_{r} (rad/s)", lw=1.4)
    axes[1].set_ylabel("rate error e (rad/s)")
    axes[1].set_xlabel("t (s)")
    _steady(axes[0], t, list(err.T), tr)
    _steady(axes[1], t, list(log["e_rad_s"].T), tr)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
    fig.suptitle("Fig. 4: tracking errors")
    figs["fig4_tracking_errors"] = fig

    fig = plt.figure(figsize=(6.5, 5.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot(*log["pos_m"].T, color=style.mpl(style.FLOWN_RGB), label="flown", lw=1.6, zorder=2)
    ax.plot(*log["pos_d_m"].T, color=style.mpl(style.DESIRED_RGB), label="desired", zorder=3, lw=1.0, ls=(0, (4, 2)))
    limits = _finite_limits(np.concatenate([log["pos_m"], log["pos_d_m"]]))
    if limits is not None:
        lo, hi = limits
        span = np.maximum(hi - lo, 0.05)
        pad = 0.05 * span.max()
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_zlim(lo[2] - pad, hi[2] + pad)
        ax.set_box_aspect(tuple(span + 2 * pad), zoom=0.82)  # equal axes: one metre is as long on each axis; zoomed out so the z label fits
    # Labels padded clear of the tick labels (at the default pad "x (m)" sits on the "0.0" tick).
    ax.set_xlabel("x (m)", labelpad=12)
    ax.set_ylabel("y (m)", labelpad=12)
    ax.set_zlabel("z (m)", labelpad=8)
    ax.legend(loc="upper left")
    fig.suptitle("Fig. 8: path in 3D (equal axes)")
    _clear_of_ticks(fig, ax)
    figs["fig8_path_3d"] = fig

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6), layout="constrained")
    for i, (ax, name) in enumerate(zip(axes, ("Ix", "Iy", "Iz"))):
        c = style.mpl(style.AXIS_RGB[i])
        ax.plot(t, log["w2_hat_kg_m2"][:, i], color=c, label=f"{name} estimate (kg·m²)", **ACTUAL_KW)
        references = []
        if np.isfinite(true_i[:, i]).any():  # the logged truth, stepping where events change the plant
            ax.plot(t, true_i[:, i], color=style.mpl(style.lighter(style.AXIS_RGB[i], 0.4)), label=f"{name} true (kg·m²)",
                    drawstyle="steps-post", **REFERENCE_KW)
            references.append(true_i[:, i])
        if np.isfinite(offline[i]):  # no offline fit (too little excitation, or a flight cut short): no line
            ax.axhline(offline[i], color="0.35", ls=":", lw=1.0, zorder=4, label=f"{name} offline LS (kg·m²)")
            references.append(np.array([offline[i]]))
        ax.grid(True, alpha=0.3)
        _steady(ax, t, [log["w2_hat_kg_m2"][:, i]], tr, references)
        _scaled_axis(ax, name, "kg·m²")
        _legend_outside(ax)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Inertia: estimated against true")
    figs["fig9_inertia"] = fig
    for name, fig in figs.items():
        if name != "fig8_path_3d":  # every time figure
            _mark_events(fig, fig.axes, summary["events"], t)
    if summary.get("status") == "diverged" and summary.get("diverged_at_s") is not None:
        for fig in figs.values():  # a cut-short flight says so on every figure
            fig.suptitle(f"{fig.get_suptitle()} (diverged at t = {summary['diverged_at_s']:.3f} s)")
    return figs


def _drawn_texts(fig) -> list:
    """Every text artist the last draw put on the canvas: titles, labels, legend entries, and
    the tick labels of ticks inside their axis' view interval (matplotlib keeps, but does not
    draw, the labels of ticks outside it)."""
    from matplotlib.text import Text

    tick_labels, drawn = set(), []
    for ax in fig.axes:
        for axis in getattr(ax, "_axis_map", {}).values():
            lo, hi = sorted(axis.get_view_interval())
            tol = 1e-9 * max(1.0, abs(hi - lo))
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                labels = [tick.label1, tick.label2]
                tick_labels.update(id(x) for x in labels)
                if lo - tol <= tick.get_loc() <= hi + tol:
                    drawn += [x for x in labels if x.get_visible()]
    for text in fig.findobj(Text):
        if id(text) not in tick_labels and text.get_visible():
            drawn.append(text)
    return [t for t in drawn if t.get_text().strip()]


def text_outside_canvas(fig) -> list[str]:
    """The drawn, non-empty text artists of a figure whose bounding box leaves the canvas."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    bad = []
    for text in _drawn_texts(fig):
        ext = text.get_window_extent(renderer)
        if ext.x0 < box.x0 - 0.5 or ext.y0 < box.y0 - 0.5 or ext.x1 > box.x1 + 0.5 or ext.y1 > box.y1 + 0.5:
            bad.append(text.get_text())
    return bad


def labels_over_ticks(fig, draw: bool = True) -> list[str]:
    """The axis labels of a figure whose box overlaps a drawn tick label of the same axes (the
    3D axes' "x (m)" on a tick, say). ``draw=False``: from the figure's last draw (one that
    nothing has changed since, such as :func:`text_outside_canvas`'s), saving a draw."""
    if draw:
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    drawn = {id(x) for x in _drawn_texts(fig)}
    bad = []
    for ax in fig.axes:
        axes = list(getattr(ax, "_axis_map", {}).values())
        ticks = [x.get_window_extent(renderer) for axis in axes for tick in axis.get_major_ticks()
                 for x in (tick.label1, tick.label2) if id(x) in drawn]
        for axis in axes:
            label = axis.label
            if not label.get_visible() or not label.get_text().strip():
                continue
            box = label.get_window_extent(renderer)
            if any(box.overlaps(tb) for tb in ticks):
                bad.append(label.get_text())
    return bad


def _clear_of_ticks(fig, ax, step: float = 3.0, most: float = 40.0) -> None:
    """Pad each axis label of a 3D axes away from its tick labels until they no longer overlap
    (where the labels land depends on the view and on the tick texts, so no one pad fits all)."""
    over = labels_over_ticks(fig)  # drawn again only after a pad changes
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        while axis.labelpad < most and axis.label.get_text() in over:
            axis.labelpad += step
            over = labels_over_ticks(fig)


def make_figures(run_dir: str | Path, formats: tuple[str, ...] | list[str] = ("png",), dpi: int = 200,
                 include_transient: bool = False) -> dict[str, Any]:
    """Draw every figure of a run folder in each format into ``RUN_DIR/figures``; returns (and
    writes) the manifest. The run is read and the folder checked before anything is drawn:
    ``figures/`` is written only where it is new, empty or a figures folder quadadapt wrote
    (:func:`outputs.check_folder_target`), never over a user's own folder of that name; each
    file is written atomically."""
    for f in formats:
        if f not in FORMATS:
            raise QuadadaptError(f"figures: unknown format {f!r} (choose from {', '.join(FORMATS)})")
    if not MIN_DPI <= dpi <= MAX_DPI:
        raise QuadadaptError(f"figures: --dpi {dpi} is outside [{MIN_DPI}, {MAX_DPI}]")
    run = Path(run_dir)
    data = read_run(run)
    final = check_folder_target(run / "figures", "figures", "figures")
    plt = _pyplot()
    figs = build_figures(run, include_transient, data)
    try:
        # Drawn into a hidden sibling and put in place whole (outputs.stage_folder/commit_folder):
        # an interrupted redraw leaves the earlier figures as they were, never a mix of two draws,
        # and the folder's list holds only what this draw wrote.
        out = stage_folder(final, "figures", "figures")
    except OutputError:
        for fig in figs.values():
            plt.close(fig)
        raise
    manifest: dict[str, Any] = {"run": str(run), "dpi": dpi, "formats": list(formats), "status": data[0].get("status"),
                                "figures": {}}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for name, fig in figs.items():
                clipped = text_outside_canvas(fig)  # draws; labels_over_ticks below reads that draw
                over_ticks = labels_over_ticks(fig, draw=False)
                files = []
                for f in formats:
                    with atomic_path(out / f"{name}.{f}") as tmp:
                        fig.savefig(tmp, dpi=dpi, format=f)
                    files.append(f"{name}.{f}")
                entries = []
                for ax in fig.axes:
                    entry = {"title": ax.get_ylabel(), "xlim": list(map(float, ax.get_xlim())), "ylim": list(map(float, ax.get_ylim()))}
                    if hasattr(ax, "get_zlim"):
                        entry["zlim"] = list(map(float, ax.get_zlim()))
                    entries.append(entry)
                manifest["figures"][name] = {"file": files[0], "files": files, "axes": entries, "text_outside_canvas": clipped,
                                           "labels_over_ticks": over_ticks}
        write_text_atomic(out / "figures.json", json.dumps(manifest, indent=2) + "\n")
    except BaseException:
        discard_folder(out)
        raise
    finally:
        for fig in figs.values():
            plt.close(fig)
    commit_folder(out, final, "figures", "figures")
    record_file(final)  # the run folder's list now names its figures/ folder
    return manifest
