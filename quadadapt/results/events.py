"""What a summary says about mid-flight events (issue 11): per event and per estimator, the time to
re-converge within 2 % of the new truth and the peak tracking error after the event.

The window of an event runs from the control period it was applied in to the next event (or the
end of the flight). The truth is the logged time series (``true_inertia_kg_m2``, read back from
the edited MuJoCo model after each event). Estimators: the control role (``w2_hat_kg_m2``) and
every logged shadow (``est_<name>_kg_m2``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from quadadapt.results.analysis import time_inside_band

BAND_PCT = 2.0
_SHADOW_PREFIX, _SHADOW_SUFFIX = "est_", "_kg_m2"


def estimator_columns(log: dict[str, np.ndarray]) -> dict[str, str]:
    """Estimator name → its inertia column in the log."""
    out = {"control": "w2_hat_kg_m2"}
    for name in log:
        if name.startswith(_SHADOW_PREFIX) and name.endswith(_SHADOW_SUFFIX) and log[name].ndim == 2:
            out[name[len(_SHADOW_PREFIX):-len(_SHADOW_SUFFIX)]] = name
    return out


def event_report(events: list[dict[str, Any]], log: dict[str, np.ndarray], duration_s: float,
                 sections: Any = ()) -> list[dict[str, Any]]:
    """One entry per applied event: what happened (``what``, from the scenario's event
    ``sections`` in the same time order, which the applied events follow), its truth after, and
    per estimator the re-convergence."""
    t = log["t_s"]
    truth = log.get("true_inertia_kg_m2")
    out = []
    starts = [e["applied_at_s"] for e in events]
    for j, event in enumerate(events):
        t0 = starts[j]
        t1 = starts[j + 1] if j + 1 < len(events) else np.inf
        # Samples taken at or after the period the event was applied in, before the next event.
        inside = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
        entry = dict(event)
        entry["what"] = event_what(event, sections[j] if j < len(sections) else None)
        entry["window_end_s"] = float(min(t1, duration_s))
        if "pos_m" in log and "pos_d_m" in log and np.any(inside):
            err = np.linalg.norm(log["pos_d_m"][inside] - log["pos_m"][inside], axis=1)
            entry["peak_position_error_after_m"] = float(np.max(err))
        else:
            entry["peak_position_error_after_m"] = None
        per_est = {}
        if truth is not None and np.any(inside):
            tt, true_w = t[inside], truth[inside]
            for name, column in estimator_columns(log).items():
                if column not in log:
                    continue
                err_pct = (log[column][inside] - true_w) / true_w * 100.0
                times = [time_inside_band(tt, err_pct[:, i], BAND_PCT) for i in range(3)]
                reconverged = None if any(x is None for x in times) else max(0.0, max(times) - t0)
                per_est[name] = {"time_to_reconverge_2pct_s": reconverged,
                                 "error_pct_at_window_end": [float(x) for x in err_pct[-1]],
                                 "max_abs_error_pct_after": float(np.max(np.abs(err_pct)))}
        entry["estimators"] = per_est
        out.append(entry)
    return out


def event_what(applied: dict[str, Any], section: Any = None) -> str:
    """What happened, in a few words ("payload drop", "rotor2 loses 30 %"), from the applied
    event and, where given, the scenario's event section it came from (which knows the action)."""
    kind = str(applied.get("type", "event"))
    if kind == "payload" and section is not None and getattr(section, "action", None):
        return f"payload {section.action}"
    if kind == "rotor_loss" and section is not None and getattr(section, "rotor", None):
        return f"{section.rotor} loses {100 * float(section.fraction):.0f} %"
    if kind == "inertia_step" and section is not None and getattr(section, "inertia_scale", None) is not None:
        return "inertia ×(" + ", ".join(f"{float(x):g}" for x in section.inertia_scale) + ")"
    return kind.replace("_", " ")


def event_label(event: dict[str, Any]) -> str:
    """The short label an event gets on a plot and in a table: what happened and when
    ("payload drop at 15 s"). Summaries written before ``what`` existed fall back to the type."""
    what = event.get("what") or str(event.get("type", "event")).replace("_", " ")
    return f"{what} at {float(event['applied_at_s']):.4g} s"


def checked_events(summary: dict[str, Any], where: str) -> list[dict[str, Any]]:
    """The summary's ``events`` (``[]`` when it has none), each checked to hold what the figures
    and ``compare`` read; :class:`RunFolderError` (one line, naming ``where``) otherwise."""
    from quadadapt.results.run_folder import RunFolderError

    events = summary.get("events", [])
    if not isinstance(events, list):
        raise RunFolderError(f"{where}: not a quadadapt run summary: 'events' should be a list")
    number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)  # noqa: E731
    for j, e in enumerate(events):
        truth = e.get("inertia_true_kg_m2") if isinstance(e, dict) else None
        ok = (isinstance(e, dict) and number(e.get("applied_at_s")) and isinstance(e.get("type"), str)
              and isinstance(e.get("what", ""), str) and isinstance(e.get("estimators", {}), dict)
              and isinstance(truth, list) and len(truth) == 3 and all(number(x) for x in truth))
        if not ok:
            raise RunFolderError(f"{where}: not a quadadapt run summary: events[{j}] should have a type, applied_at_s "
                                 f"and three true inertias")
    return events


def _fmt(x: Any, spec: str, none: str = "n/a") -> str:
    return none if not isinstance(x, (int, float)) or isinstance(x, bool) else format(x, spec)


def event_table(events: list[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """The per-event table of ``compare`` (and its markdown): time, what happened, the truth after
    (×10⁻³ kg·m²), the peak position error after, and per estimator the time to come back within
    2 % of the new truth ("never": not within the window). Numbers as :func:`event_report` left
    them in the summary, nothing recomputed."""
    names = list(dict.fromkeys(n for e in events for n in (e.get("estimators") or {})))
    header = ["t (s)", "event", "true after Ix, Iy, Iz (×10⁻³ kg·m²)", "peak pos. error after (m)",
              *(f"{n} back within 2 % (s)" for n in names)]
    rows = []
    for e in events:
        per = e.get("estimators") or {}
        rows.append([f"{float(e['applied_at_s']):.3f}", e.get("what") or str(e["type"]).replace("_", " "),
                     ", ".join(f"{1e3 * float(x):.3f}" for x in e["inertia_true_kg_m2"]),
                     _fmt(e.get("peak_position_error_after_m"), ".3f"),
                     *(_fmt((per.get(n) or {}).get("time_to_reconverge_2pct_s"), ".2f", "never" if n in per else "n/a")
                       for n in names)])
    return header, rows
