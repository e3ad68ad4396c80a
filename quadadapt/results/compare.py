"""``quadadapt compare``: estimated against true inertia across one or many run folders.

Reads only each run's ``summary.json`` (through :func:`run_folder.load_summary`, which checks
every field used here). The JSON form (``--format json``) is the source of the
table and markdown forms, and is documented in the README. Runs are listed in the order given;
every number is taken from the summaries, so the output is as deterministic as they are.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

from quadadapt.errors import QuadadaptError
from quadadapt.results.events import checked_events, event_table
from quadadapt.results.run_folder import SUMMARY, SUMMARY_KINDS, RunFolderError, load_summary

AXES = ("Ix", "Iy", "Iz")


# The summary fields compare reads (checked by load_summary before use).
FIELDS = ("scenario", "variant", "status", "inertia_true_kg_m2", "inertia_initial_estimate_kg_m2",
          "inertia_final_estimate_kg_m2", "inertia_error_pct", "offline_inertia_kg_m2", "offline_inertia_error_pct",
          "time_within_5pct_s", "time_within_2pct_s", "excitation", "excitation.not_excited",
          "excitation.predicted_std_pct", "w1_true", "w1_final_estimate", "w1_implied_by_inertia_estimate",
          "position_rmse_m", "rate_error_rms_rad_s", "warnings", "estimators")
_THREE_OR_NULL = SUMMARY_KINDS["three numbers or nulls"]


def _entry(run_dir: str) -> dict[str, Any]:
    """One run's comparison entry; an unreadable folder or a summary with missing or mistyped
    fields is one error line."""
    s = load_summary(run_dir, FIELDS)
    for name, e in (s.get("estimators") or {}).items():
        bad = [k for k in ("error_pct", "time_within_2pct_s") if isinstance(e, dict) and e.get(k) is not None
               and not _THREE_OR_NULL(e.get(k))]
        if not isinstance(e, dict) or bad or not isinstance(e.get("role"), (str, type(None))):
            what = f"{bad[0]!r} should be three numbers or nulls" if bad else "should be an object with a text role"
            raise RunFolderError(f"{Path(run_dir) / SUMMARY}: not a quadadapt run summary: estimator {str(name)[:40]!r} {what}")
    s["events"] = checked_events(s, str(Path(run_dir) / SUMMARY))
    return _run_entry(run_dir, s)


def _run_entry(run_dir: str, s: dict[str, Any]) -> dict[str, Any]:
    not_excited = set(s["excitation"]["not_excited"])
    axes = {}
    for i, axis in enumerate(AXES):
        t2 = s["time_within_2pct_s"][i]
        axes[axis] = {
            "true_kg_m2": s["inertia_true_kg_m2"][i],
            "initial_kg_m2": s["inertia_initial_estimate_kg_m2"][i],
            "final_kg_m2": s["inertia_final_estimate_kg_m2"][i],
            "error_pct": s["inertia_error_pct"][i],
            "offline_kg_m2": s["offline_inertia_kg_m2"][i],
            "offline_error_pct": s["offline_inertia_error_pct"][i],
            "time_within_5pct_s": s["time_within_5pct_s"][i],
            "time_within_2pct_s": t2,
            # None for the fixed baselines: their estimates do not move, so nothing converges.
            "converged": (t2 is not None and s["status"] != "diverged") if s["variant"] == "adaptive" else None,
            "excited": axis[1].lower() not in not_excited,
            "predicted_std_pct": s["excitation"]["predicted_std_pct"][i],
        }
    return {
        "run": str(run_dir),
        "scenario": s["scenario"],
        "variant": s["variant"],
        "status": s["status"],
        "axes": axes,
        "w1": {
            "true": s["w1_true"],
            "estimate": s["w1_final_estimate"],
            "implied_by_inertia_estimate": s["w1_implied_by_inertia_estimate"],
        },
        "position_rmse_m": s["position_rmse_m"],
        "rate_error_rms_rad_s": s["rate_error_rms_rad_s"],
        "warnings": s.get("warnings", []),
        # Every estimator of the flight (control role and shadows), as its summary gives it.
        "estimators": {name: {"role": e.get("role"), "error_pct": e.get("error_pct"),
                              "time_within_2pct_s": e.get("time_within_2pct_s"), "covers_truth": e.get("covers_truth")}
                       for name, e in (s.get("estimators") or {}).items()},
        # Mid-flight events as the run's summary reports them (results/events.py): what, when, the
        # truth after and each estimator's re-convergence; [] for a flight without events.
        "events": [{"applied_at_s": e["applied_at_s"], "type": e["type"], "what": e.get("what") or e["type"].replace("_", " "),
                    "inertia_true_after_kg_m2": e["inertia_true_kg_m2"],
                    "peak_position_error_after_m": e.get("peak_position_error_after_m"),
                    "time_to_reconverge_2pct_s": {n: (v or {}).get("time_to_reconverge_2pct_s")
                                                  for n, v in (e.get("estimators") or {}).items()}}
                   for e in s["events"]],
    }


def _stats(values: list[float | None]) -> dict[str, float | None]:
    known = [v for v in values if v is not None]
    if not known:
        return {"median": None, "worst": None}
    return {"median": statistics.median(known), "worst": max(known)}


def _abs(x: float | None) -> float | None:
    return None if x is None else abs(x)


def _n(x: float | None, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def compare(run_dirs: list[str]) -> dict[str, Any]:
    """The comparison of run folders as a JSON-ready dict. A folder that cannot be read is
    listed under ``unreadable`` with its one-line reason, and the others are compared."""
    if not run_dirs:
        raise QuadadaptError("compare: give at least one run folder")
    runs, unreadable = [], []
    for d in run_dirs:
        try:
            runs.append(_entry(d))
        except QuadadaptError as exc:
            unreadable.append({"run": str(d), "reason": str(exc)})
    adaptive = [r for r in runs if r["variant"] == "adaptive"]
    stats: dict[str, Any] = {"runs": len(runs), "adaptive_runs": len(adaptive)}
    if adaptive:
        stats["abs_error_pct"] = {a: _stats([_abs(r["axes"][a]["error_pct"]) for r in adaptive]) for a in AXES}
        stats["abs_offline_error_pct"] = {a: _stats([_abs(r["axes"][a]["offline_error_pct"]) for r in adaptive]) for a in AXES}
        stats["converged_fraction"] = {a: sum(bool(r["axes"][a]["converged"]) for r in adaptive) / len(adaptive) for a in AXES}
        stats["position_rmse_m"] = _stats([r["position_rmse_m"] for r in adaptive])
    by_scenario: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by_scenario.setdefault(r["scenario"], []).append(r)
    baselines = [
        {
            "scenario": name,
            "position_rmse_m": {r["variant"]: r["position_rmse_m"] for r in group},
            "rate_error_rms_rad_s": {r["variant"]: r["rate_error_rms_rad_s"] for r in group},
        }
        for name, group in by_scenario.items()
        if len({r["variant"] for r in group}) > 1
    ]
    return {"runs": runs, "baselines": baselines, "statistics": stats, "unreadable": unreadable}


def _fmt_t(t: float | None) -> str:
    return "never" if t is None else f"{t:.2f}"


def _final_cell(axis: dict[str, Any]) -> str:
    mark = {True: "", False: " (not converged)", None: " (fixed)"}[axis["converged"]]
    return f"{_n(axis['final_kg_m2'], '.6f')}{mark}"


def render(result: dict[str, Any], fmt: str) -> str:
    if fmt == "json":
        return json.dumps(result, indent=2)
    md = fmt == "markdown"
    lines: list[str] = []
    header = ["axis", "true", "initial", "final (online)", "error %", "offline", "error %", "t ±5 % (s)", "t ±2 % (s)", "excited (std %)"]
    for r in result["runs"]:
        title = f"{r['run']}: {r['scenario']}, {r['variant']}, {r['status']}"
        rows = [
            [a, _n(v['true_kg_m2'], ".6f"), _n(v['initial_kg_m2'], ".6f"), _final_cell(v), _n(v['error_pct'], "+.2f"),
             _n(v['offline_kg_m2'], ".6f"), _n(v['offline_error_pct'], "+.2f"), _fmt_t(v["time_within_5pct_s"]),
             _fmt_t(v["time_within_2pct_s"]), f"{'yes' if v['excited'] else 'NO'} ({_n(v['predicted_std_pct'], '.2g')})"]
            for a, v in r["axes"].items()
        ]
        lines += [f"### {title}", ""] if md else [title]
        lines += _table(header, rows, md)
        w1 = r["w1"]
        fmt3 = lambda xs: "[" + ", ".join(_n(x, "+.3f") for x in xs) + "]"  # noqa: E731
        w1_line = f"Ŵ1 {fmt3(w1['estimate'])} vs true {fmt3(w1['true'])}; implied by the inertia estimate {fmt3(w1['implied_by_inertia_estimate'])}"
        rmse_line = f"position RMSE {_n(r['position_rmse_m'], '.4f')} m"
        # In markdown a line right under a table is read as one more row: each is its own paragraph.
        lines += ["", w1_line, "", rmse_line] if md else [f"  {w1_line}", f"  {rmse_line}"]
        if len(r["estimators"]) > 1:
            rows = []
            for name, e in r["estimators"].items():
                err = e["error_pct"] or [None] * 3
                t2 = e["time_within_2pct_s"] or [None] * 3
                rows.append([name, e["role"] or "", *(_n(x, "+.3f") for x in err), *(_fmt_t(x) for x in t2)])
            lines += ([""] if md else []) + _table(["estimator", "role", "Ix error %", "Iy error %", "Iz error %", "Ix t±2 % (s)",
                                                  "Iy t±2 % (s)", "Iz t±2 % (s)"], rows, md)
        if r["events"]:
            # The table run's summary holds (results/events.py), as `quadadapt run` prints it line by line.
            header_e, rows_e = event_table([{**e, "inertia_true_kg_m2": e["inertia_true_after_kg_m2"],
                                              "estimators": {n: {"time_to_reconverge_2pct_s": v}
                                                             for n, v in e["time_to_reconverge_2pct_s"].items()}}
                                             for e in r["events"]])
            lines += ["", "events (re-convergence within 2 % of the truth after each):"] if md else ["  events:"]
            lines += ([""] if md else []) + _table(header_e, rows_e, md)
        if md and r["warnings"]:
            lines.append("")
        for w in r["warnings"]:
            lines.append(f"{'- ' if md else '  '}warning: {w}")
        lines.append("")
    if result["baselines"]:
        variants = ["adaptive", "fixed-nominal", "fixed-true"]
        lines += ["### Tracking by controller variant", ""] if md else ["tracking by controller variant"]
        rows = []
        for b in result["baselines"]:
            for key, label in (("position_rmse_m", "position RMSE (m)"), ("rate_error_rms_rad_s", "rate error RMS (rad/s)")):
                rows.append([b["scenario"], label] + [_n(b[key][v], ".4f") if v in b[key] else "-" for v in variants])
        lines += _table(["scenario", "metric", *variants], rows, md) + [""]
    st = result["statistics"]
    if st.get("adaptive_runs", 0) > 1:
        lines += ["### Over the adaptive runs", ""] if md else [f"over the {st['adaptive_runs']} adaptive runs"]
        rows = [[a, _n(st['abs_error_pct'][a]['median'], ".2f"), _n(st['abs_error_pct'][a]['worst'], ".2f"),
                 _n(st['abs_offline_error_pct'][a]['median'], ".2f"), _n(st['abs_offline_error_pct'][a]['worst'], ".2f"),
                 f"{100 * st['converged_fraction'][a]:.0f} %"] for a in AXES]
        lines += _table(["axis", "|error| median %", "worst %", "offline median %", "worst %", "converged"], rows, md)
        lines += [""] if md else []
        lines.append(f"position RMSE median {_n(st['position_rmse_m']['median'], '.4f')} m, worst {_n(st['position_rmse_m']['worst'], '.4f')} m")
    return "\n".join(lines).rstrip() + "\n"


def _table(header: list[str], rows: list[list[str]], md: bool) -> list[str]:
    if md:
        cell = lambda x: x.replace("|", "\\|")  # noqa: E731  (a bar in a cell, as in "|error|", would split it)
        out = ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header)]
        return out + ["| " + " | ".join(map(cell, r)) + " |" for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return ["  " + fmt.format(*header)] + ["  " + fmt.format(*r) for r in rows]
