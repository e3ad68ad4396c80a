"""``quadadapt figures RUN_DIR``: the paper's Figures 1–8 redrawn from a run's log, plus the
inertia estimates against the truth. Headless (matplotlib's Agg backend; the ``figures`` extra).

Each figure goes to ``RUN_DIR/figures/`` in every format asked for (PNG, PDF, SVG), and
``figures.json`` there lists every figure with the data limits of each of its axes, so that a
reader (or a test) can check what was drawn.

Style (:mod:`style`): one hue per axis; the reference (desired, true, after the mixer) in the
same hue, dashed, thinner and drawn on top of the actual line; units in every label; legends
outside the axes; constrained layout; no offset notation; y ranges on the steady part (the first
0.5 s left out of the range unless ``include_transient``); the 3D path with equal axes.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results import style
from quadadapt.results.run_folder import SUMMARY, load_log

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


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise QuadadaptError("figures: matplotlib is not installed; pip install -e '.[figures]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend_outside(ax) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)


def _steady(ax, t, series, include_transient: bool, references=None) -> None:
    y = style.steady_range(t, series, include_transient, whole=references)
    if y is not None:
        ax.set_ylim(*y)
    ax.set_xlim(float(t[0]), float(t[-1])) if len(t) > 1 else None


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


def build_figures(run_dir: str | Path, include_transient: bool = False) -> dict[str, Any]:
    """Every figure of a run folder, as matplotlib figures (not saved)."""
    run = Path(run_dir)
    if not (run / SUMMARY).is_file():
        raise QuadadaptError(f"{run_dir}: not a run folder (no {SUMMARY})")
    if not (run / "flight.npz").is_file():
        raise QuadadaptError(f"{run_dir}: no flight.npz (a sweep flight keeps only its summary; fly it with --full-logs)")
    plt = _pyplot()
    plt.rcParams.update(RC)
    try:
        summary = json.loads((run / SUMMARY).read_bytes().decode("utf-8"))
        log = load_log(run)
        if not isinstance(summary, dict) or len(log.get("t_s", ())) < 2:
            raise ValueError("fewer than two logged samples or a summary that is not an object")
        missing = [k for k in ("inertia_true_kg_m2", "w1_true") if k not in summary]
        missing += [k for k in ("nu_rad_s", "euler_rad", "pos_m", "w2_hat_kg_m2") if k not in log]
        if missing:
            raise ValueError(f"missing {', '.join(missing)}")
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise QuadadaptError(f"{run_dir}: cannot draw figures: {str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__}") from None
    t = log["t_s"]
    true_i = np.array(summary["inertia_true_kg_m2"])
    true_w1 = np.array(summary["w1_true"])
    tr = include_transient
    figs = {
        "fig1_body_rates": _three(plt, t, log["nu_rad_s"], log["nu_d_rad_s"], ("p", "q", "r"), "rad/s", "Fig. 1: body rates p, q, r", tr),
        "fig2_attitude": _three(plt, t, log["euler_rad"], log["eta_d_filtered_rad"], ("φ", "θ", "ψ"), "rad", "Fig. 2: attitude φ, θ, ψ", tr),
        "fig3_position": _three(plt, t, log["pos_m"], log["pos_d_m"], AXES_XYZ, "m", "Fig. 3: position x, y, z", tr),
        "fig5_w1_error": _three(plt, t, log["w1_hat"] - true_w1, None, ("w̃1_x", "w̃1_y", "w̃1_z"), "1", "Fig. 5: estimation error w̃1 = Ŵ1 − W1", tr),
        "fig6_w2_error": _three(plt, t, log["w2_hat_kg_m2"] - true_i, None, ("w̃2_x", "w̃2_y", "w̃2_z"), "kg·m²", "Fig. 6: estimation error w̃2 = Ŵ2 − W2⁻¹", tr),
        "fig7_torque": _three(plt, t, log["tau_cmd_nm"], log["wrench_achieved"][:, 1:], ("τp", "τq", "τr"), "N·m", "Fig. 7: torque τ, commanded and after the mixer", tr,
                              desired_label="after mixer", desired_is_reference=False, actual_label="commanded"),
    }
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
    both = np.concatenate([log["pos_m"], log["pos_d_m"]])
    lo, hi = both.min(axis=0), both.max(axis=0)
    span = np.maximum(hi - lo, 0.05)
    pad = 0.05 * span.max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_zlim(lo[2] - pad, hi[2] + pad)
    ax.set_box_aspect(tuple(span + 2 * pad), zoom=0.82)  # equal axes: one metre is as long on each axis; zoomed out so the z label fits
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(loc="upper left")
    fig.suptitle("Fig. 8: path in 3D (equal axes)")
    figs["fig8_path_3d"] = fig

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6), layout="constrained")
    for i, (ax, name) in enumerate(zip(axes, ("Ix", "Iy", "Iz"))):
        c = style.mpl(style.AXIS_RGB[i])
        ax.plot(t, log["w2_hat_kg_m2"][:, i], color=c, label=f"{name} estimate (kg·m²)", **ACTUAL_KW)
        ax.axhline(true_i[i], color=style.mpl(style.lighter(style.AXIS_RGB[i], 0.4)), label=f"{name} true (kg·m²)", **REFERENCE_KW)
        ax.axhline(summary["offline_inertia_kg_m2"][i], color="0.35", ls=":", lw=1.0, zorder=4, label=f"{name} offline LS (kg·m²)")
        ax.set_ylabel(f"{name} (kg·m²)")
        ax.grid(True, alpha=0.3)
        _steady(ax, t, [log["w2_hat_kg_m2"][:, i]], tr, [np.array([true_i[i]]), np.array([summary["offline_inertia_kg_m2"][i]])])
        _legend_outside(ax)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Inertia: estimated against true")
    figs["fig9_inertia"] = fig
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


def make_figures(run_dir: str | Path, formats: tuple[str, ...] | list[str] = ("png",), dpi: int = 200,
                 include_transient: bool = False) -> dict[str, Any]:
    """Draw every figure of a run folder in each format; returns (and writes) the manifest."""
    for f in formats:
        if f not in FORMATS:
            raise QuadadaptError(f"figures: unknown format {f!r} (choose from {', '.join(FORMATS)})")
    run = Path(run_dir)
    plt = _pyplot()
    figs = build_figures(run, include_transient)
    out = run / "figures"
    out.mkdir(exist_ok=True)
    manifest: dict[str, Any] = {"run": str(run), "dpi": dpi, "formats": list(formats), "figures": {}}
    for name, fig in figs.items():
        clipped = text_outside_canvas(fig)
        files = []
        for f in formats:
            path = out / f"{name}.{f}"
            fig.savefig(path, dpi=dpi)
            files.append(path.name)
        entries = []
        for ax in fig.axes:
            entry = {"title": ax.get_ylabel(), "xlim": list(map(float, ax.get_xlim())), "ylim": list(map(float, ax.get_ylim()))}
            if hasattr(ax, "get_zlim"):
                entry["zlim"] = list(map(float, ax.get_zlim()))
            entries.append(entry)
        manifest["figures"][name] = {"file": files[0], "files": files, "axes": entries, "text_outside_canvas": clipped}
        plt.close(fig)
    (out / "figures.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
