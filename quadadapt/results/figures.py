"""``quadadapt figures RUN_DIR``: the paper's Figures 1–8 redrawn from a run's log, plus the
inertia estimates against the truth. Headless (matplotlib's Agg backend; the ``figures`` extra).

Each PNG goes to ``RUN_DIR/figures/``, and ``figures.json`` there lists every figure with the
data limits of each of its axes, so that a reader (or a test) can check what was drawn.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from quadadapt.errors import QuadadaptError
from quadadapt.results.run_folder import SUMMARY, load_log

AXES_XYZ = ("x", "y", "z")


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise QuadadaptError("figures: matplotlib is not installed; pip install -e '.[figures]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _three(plt, t, actual, desired, labels, unit, title, desired_label="desired"):
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for i, ax in enumerate(axes):
        ax.plot(t, actual[:, i], label=f"{labels[i]}")
        if desired is not None:
            ax.plot(t, desired[:, i], "--", label=f"{labels[i]} {desired_label}")
        ax.set_ylabel(f"{labels[i]} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    return fig


def make_figures(run_dir: str | Path) -> dict[str, Any]:
    """Draw every figure of a run folder; returns (and writes) the manifest."""
    run = Path(run_dir)
    if not (run / SUMMARY).is_file():
        raise QuadadaptError(f"{run_dir}: not a run folder (no {SUMMARY})")
    plt = _pyplot()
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
    figs = {
        "fig1_body_rates": _three(plt, t, log["nu_rad_s"], log["nu_d_rad_s"], ("p", "q", "r"), "rad/s", "Fig. 1: body rates p, q, r"),
        "fig2_attitude": _three(plt, t, log["euler_rad"], log["eta_d_filtered_rad"], ("φ", "θ", "ψ"), "rad", "Fig. 2: attitude φ, θ, ψ"),
        "fig3_position": _three(plt, t, log["pos_m"], log["pos_d_m"], AXES_XYZ, "m", "Fig. 3: position x, y, z"),
        "fig5_w1_error": _three(plt, t, log["w1_hat"] - true_w1, None, ("w̃1_x", "w̃1_y", "w̃1_z"), "-", "Fig. 5: estimation error w̃1 = Ŵ1 − W1"),
        "fig6_w2_error": _three(plt, t, log["w2_hat_kg_m2"] - true_i, None, ("w̃2_x", "w̃2_y", "w̃2_z"), "kg·m²", "Fig. 6: estimation error w̃2 = Ŵ2 − W2⁻¹"),
        "fig7_torque": _three(plt, t, log["tau_cmd_nm"], log["wrench_achieved"][:, 1:], ("τp", "τq", "τr"), "N·m", "Fig. 7: torque τ", desired_label="after mixer"),
    }
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i, a in enumerate(AXES_XYZ):
        axes[0].plot(t, log["pos_d_m"][:, i] - log["pos_m"][:, i], label=f"{a}d − {a}")
    axes[0].set_ylabel("position error (m)")
    for i, r in enumerate(("p", "q", "r")):
        axes[1].plot(t, log["e_rad_s"][:, i], label=f"e_{r}")
    axes[1].set_ylabel("rate error e (rad/s)")
    axes[1].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Fig. 4: tracking errors")
    figs["fig4_tracking_errors"] = fig

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*log["pos_d_m"].T, "--", label="desired")
    ax.plot(*log["pos_m"].T, label="flown")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend()
    fig.suptitle("Fig. 8: path in 3D")
    figs["fig8_path_3d"] = fig

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for i, (ax, name) in enumerate(zip(axes, ("Ix", "Iy", "Iz"))):
        ax.plot(t, log["w2_hat_kg_m2"][:, i], label=f"{name} estimate")
        ax.axhline(true_i[i], color="k", lw=1, label=f"{name} true")
        ax.axhline(summary["offline_inertia_kg_m2"][i], color="g", ls=":", lw=1, label=f"{name} offline LS")
        ax.set_ylabel(f"{name} (kg·m²)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Inertia: estimated against true")
    figs["fig9_inertia"] = fig

    out = run / "figures"
    out.mkdir(exist_ok=True)
    manifest: dict[str, Any] = {"run": str(run), "figures": {}}
    for name, fig in figs.items():
        path = out / f"{name}.png"
        fig.savefig(path, dpi=90)
        entries = []
        for ax in fig.axes:
            entry = {"title": ax.get_ylabel(), "xlim": list(map(float, ax.get_xlim())), "ylim": list(map(float, ax.get_ylim()))}
            if hasattr(ax, "get_zlim"):
                entry["zlim"] = list(map(float, ax.get_zlim()))
            entries.append(entry)
        manifest["figures"][name] = {"file": path.name, "axes": entries}
        plt.close(fig)
    (out / "figures.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest
