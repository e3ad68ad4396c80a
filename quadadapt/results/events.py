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


def event_report(events: list[dict[str, Any]], log: dict[str, np.ndarray], duration_s: float) -> list[dict[str, Any]]:
    """One entry per applied event: its truth after, and per estimator the re-convergence."""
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
