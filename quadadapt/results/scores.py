"""The benchmark's scores, computed from per-flight summaries (``summary.json`` documents) and
error-against-time series; pure numpy, no MuJoCo (tests/test_benchmark.py checks every function
on hand-made inputs with known answers).

Conventions: errors are |estimate − truth| / truth in % per axis (x, y, z); a number that is
undefined in a summary (JSON null: a non-finite estimate) counts as +inf, so it sorts as the
worst value; a ``time_within_2pct_s`` of null ("not inside ±2 % at the end") counts as +inf
("never"). Percentiles are numpy's linear ones over seeds. Axes the flight's data cannot hold
(``excitation.not_excited`` in a majority of the seeds) are "not identifiable": their numbers are
kept per axis, and left out of the worst-axis figures.

The truth is the one in force at each time: a flight whose plant changes (``events[]`` in its
summary, each with ``inertia_true_kg_m2`` after it) is scored at the end against the truth after
its last event (final error, interval coverage), and its time to stay within 2 % and its
re-convergence from error series taken against the truth at each sample.

The closed loop (:func:`closed_loop`): a flight steered by an estimator (the paper's law, or a
zoo estimator promoted to the control role) is scored by its position RMS and body-rate-error
RMS as ratios to the ``fixed-true`` baseline of the same case and seed; a diverged flight counts
as an infinite ratio (the worst), never as a missing one.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

import numpy as np

AXES = ("x", "y", "z")
BAND_PCT = 2.0
_HUGE = 1e300


def _inf(value: Any) -> float:
    return math.inf if value is None else float(value)


def _pct(values: np.ndarray, q: float, axis: int = 0) -> np.ndarray:
    """np.percentile that treats +inf as a value above every other: numpy's interpolation gives
    nan at infs (inf * 0), so they stand in as a huge finite number and come back as inf (an
    interpolation towards inf is inf)."""
    values = np.where(np.isinf(np.asarray(values, dtype=float)), _HUGE, np.asarray(values, dtype=float))
    out = np.asarray(np.percentile(values, q, axis=axis))
    return np.where(out >= _HUGE * 1e-10, math.inf, out)


def finite_or_none(value: Any) -> Any:
    """A JSON-ready copy: +/-inf and nan become None (JSON null), numpy scalars floats."""
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


# ---------------------------------------------------------------------------- per-seed numbers
def truth_at_end(summary: dict) -> np.ndarray | None:
    """The true principal inertias in force at the end of a flight (kg·m², (3,)): after its last
    event where it has events (``events[-1].inertia_true_kg_m2``), else the summary's
    ``inertia_true_kg_m2``; None where the summary gives neither."""
    events = [e for e in summary.get("events") or [] if isinstance(e, dict) and e.get("inertia_true_kg_m2") is not None]
    if events:
        last = max(events, key=lambda e: float(next((e[k] for k in ("applied_at_s", "t_s", "time_s") if e.get(k) is not None), 0.0)))
        return np.asarray(last["inertia_true_kg_m2"], dtype=float)
    truth = summary.get("inertia_true_kg_m2")
    return None if truth is None else np.asarray(truth, dtype=float)


def _final_against_end_truth(summary: dict, estimator: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(final estimate, truth at the end) of a flight with events whose summary gives the final
    estimate; None otherwise (the summary's own numbers are then the scores)."""
    if not summary.get("events"):
        return None
    final = summary["estimators"][estimator].get("final_kg_m2")
    truth = truth_at_end(summary)
    if final is None or truth is None:
        return None
    return np.array([_inf(v) for v in final]), truth


def abs_error_pct(summary: dict, estimator: str) -> np.ndarray:
    """|final error| per axis, % (3,), of one estimator in one flight, against the truth in force
    at the end (after the last event, where the flight has events)."""
    pair = _final_against_end_truth(summary, estimator)
    if pair is not None:
        final, truth = pair
        with np.errstate(invalid="ignore", over="ignore"):
            err = np.abs((final - truth) / truth * 100.0)
        return np.where(np.isnan(err), math.inf, err)
    return np.abs(np.array([_inf(v) for v in summary["estimators"][estimator]["error_pct"]]))


def time_within(summary: dict, estimator: str, series: dict | None = None) -> np.ndarray:
    """Time after which the estimate stays within ±2 % to the end, per axis (inf: never). Taken
    from ``series["time_within_2pct_s"][estimator]`` where given (computed on the full log against
    the truth at each sample, see :func:`quadadapt.campaign.benchmark.flight_series`), else from
    the summary."""
    if series is not None and estimator in (series.get("time_within_2pct_s") or {}):
        within = series["time_within_2pct_s"][estimator]
    else:  # the summary's (with events: against the truth at the end, over the whole log)
        within = summary["estimators"][estimator].get("time_within_2pct_s")
    if within is None:
        return np.full(3, math.inf)
    return np.array([_inf(v) for v in within])


def not_excited(summary: dict) -> set[str]:
    return set(summary.get("excitation", {}).get("not_excited", []))


# ---------------------------------------------------------------------------- aggregates
def identifiability(summaries: Sequence[dict]) -> dict[str, Any]:
    """Per axis, the fraction of seeds whose data cannot hold it; an axis is "not identifiable"
    in the case when that fraction is at least one half."""
    n = len(summaries)
    fraction = [sum(axis in not_excited(s) for s in summaries) / n if n else 0.0 for axis in AXES]
    return {"not_excited_fraction": fraction, "not_identifiable_axes": [a for a, f in zip(AXES, fraction) if f >= 0.5]}


def error_stats(errors: np.ndarray, identifiable: Sequence[bool]) -> dict[str, Any]:
    """Median and 90th percentile over seeds of |error| per axis, and of the worst identifiable
    axis per seed (None when no axis is identifiable). ``errors``: (seeds, 3)."""
    errors = np.asarray(errors, dtype=float).reshape(-1, 3)
    mask = np.asarray(identifiable, dtype=bool)
    out: dict[str, Any] = {"median": _pct(errors, 50).tolist(), "p90": _pct(errors, 90).tolist()}
    if mask.any():
        worst = errors[:, mask].max(axis=1)
        out["worst_median"], out["worst_p90"] = float(_pct(worst, 50)), float(_pct(worst, 90))
    else:
        out["worst_median"] = out["worst_p90"] = None
    return out


def time_stats(times: np.ndarray, identifiable: Sequence[bool]) -> dict[str, Any]:
    """Time to stay within 2 %: median and p90 over seeds per axis (inf: never), the fraction of
    seeds that end inside the band per axis, and the worst identifiable axis's median."""
    times = np.asarray(times, dtype=float).reshape(-1, 3)
    mask = np.asarray(identifiable, dtype=bool)
    out: dict[str, Any] = {"median": _pct(times, 50).tolist(), "p90": _pct(times, 90).tolist(),
                           "converged_fraction": np.isfinite(times).mean(axis=0).tolist()}
    out["worst_median"] = float(_pct(times[:, mask].max(axis=1), 50)) if mask.any() else None
    return out


def _covers(summary: dict, estimator: str) -> list[bool] | None:
    """Per axis, whether the 95 % interval at the end holds the truth in force at the end (the
    summary's ``covers_truth``, recomputed against the truth after the last event where the flight
    has events and the summary gives the interval)."""
    e = summary["estimators"][estimator]
    pair = _final_against_end_truth(summary, estimator)
    ci = e.get("ci95_kg_m2")
    if pair is not None and ci is not None and e.get("covers_truth") is not None:
        final, truth = pair
        return [bool(abs(f - t) <= _inf(c)) for f, t, c in zip(final, truth, ci)]
    return e.get("covers_truth")


def binomial_interval(k: int, n: int) -> tuple[float, float]:
    """The Wilson 95 % interval of a fraction k/n (Wilson 1927; SciPy's binomtest): where a
    coverage measured on n trials can lie by chance. At 30 trials a calibrated 95 % interval
    measures 0.93-0.97 (28 or 29 of 30) only 60 % of the time."""
    from scipy.stats import binomtest  # SciPy is a dependency already (numba's LAPACK)

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def coverage(summaries: Sequence[dict], estimator: str, axes_mask: Sequence[bool] | None = None) -> dict[str, Any] | None:
    """Fraction of seeds whose 95 % interval holds the truth, per axis, and over the axes of
    ``axes_mask`` pooled, with the pooled count (``pooled_n`` axis-flights) and its binomial 95 %
    interval (``pooled_ci95``, :func:`binomial_interval`; the axes counted as independent trials,
    which flights that differ only in the initial rates are not); None when the estimator gives
    no intervals."""
    covers = [_covers(s, estimator) for s in summaries]
    covers = [c for c in covers if c is not None]
    if not covers:
        return None
    arr = np.array(covers, dtype=float)
    out = {"per_axis": arr.mean(axis=0).tolist(), "seeds": len(covers)}
    if axes_mask is not None:
        pooled = arr[:, np.asarray(axes_mask, dtype=bool)]
        out["pooled"] = float(pooled.mean()) if pooled.size else None
        out["pooled_n"] = int(pooled.size)
        out["pooled_ci95"] = list(binomial_interval(int(pooled.sum()), pooled.size)) if pooled.size else None
    return out


def tracking(summaries: Sequence[dict], baselines: Sequence[dict | None]) -> dict[str, Any]:
    """Position RMSE of the flights against the true-inertia baseline (the same case and seed
    flown by the ``fixed-true`` variant): median RMSE of each, median excess (flight − baseline,
    m) and median ratio over the seeds that have both."""
    rmse = np.array([_inf(s.get("position_rmse_m")) for s in summaries])
    base = np.array([math.nan if b is None else _inf(b.get("position_rmse_m")) for b in baselines])
    base = np.where(np.isinf(base), math.nan, base)  # a baseline with no finite RMSE gives no reference
    have = ~np.isnan(base)
    out: dict[str, Any] = {"rmse_m_median": float(_pct(rmse, 50)) if len(rmse) else None,
                           "baseline_rmse_m_median": float(_pct(base[have], 50)) if have.any() else None,
                           "seeds_with_baseline": int(have.sum())}
    if have.any():
        excess = rmse[have] - base[have]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = rmse[have] / base[have]
        out["excess_m_median"] = float(_pct(excess, 50))
        out["excess_m_p90"] = float(_pct(excess, 90))
        out["ratio_median"] = float(_pct(np.where(np.isnan(ratio), math.inf, ratio), 50))
    else:
        out["excess_m_median"] = out["excess_m_p90"] = out["ratio_median"] = None
    return out


# ---------------------------------------------------------------------------- events
def event_times(summary: dict) -> list[float]:
    """The times of a flight's mid-flight events, from its summary's ``events`` list (entries
    with ``applied_at_s``, ``t_s`` or ``time_s``); [] when the flight has none."""
    out = []
    for e in summary.get("events") or []:
        t = next((e[k] for k in ("applied_at_s", "t_s", "time_s") if e.get(k) is not None), None) if isinstance(e, dict) else e
        if t is not None:
            out.append(float(t))
    return sorted(out)


def reported_reconvergence(summary: dict, estimator: str) -> list[float] | None:
    """Per event, the re-convergence time the summary's event report gives for ``estimator``
    (worst axis, against the truth after the event; the control role is listed as
    ``control``); None when the report has no such numbers."""
    events = summary.get("events") or []
    role = summary.get("estimators", {}).get(estimator, {}).get("role")
    key = "control" if role == "control" else estimator
    out = []
    for e in events:
        per = e.get("estimators") if isinstance(e, dict) else None
        if not per or key not in per or "time_to_reconverge_2pct_s" not in per[key]:
            return None
        out.append(_inf(per[key]["time_to_reconverge_2pct_s"]))
    return out if out else None


def reconvergence_times(t_s: np.ndarray, error_pct: np.ndarray, events_s: Iterable[float],
                        band_pct: float = BAND_PCT) -> list[list[float]]:
    """Per event, per axis: the time from the event until |error| stays within ``band_pct`` up to
    the next event (or the end of the log); inf when it does not by then. ``error_pct``: (T, 3)
    against the truth at each sample (after an event, the new truth)."""
    t_s = np.asarray(t_s, dtype=float)
    error_pct = np.asarray(error_pct, dtype=float).reshape(len(t_s), -1)
    events = sorted(float(e) for e in events_s)
    out = []
    for k, te in enumerate(events):
        end = events[k + 1] if k + 1 < len(events) else math.inf
        seg = (t_s >= te - 1e-9) & (t_s < end - 1e-9)
        ts, es = t_s[seg], error_pct[seg]
        row = []
        for axis in range(es.shape[1]):
            if len(ts) == 0:
                row.append(math.inf)
                continue
            outside = np.flatnonzero(~(np.abs(es[:, axis]) <= band_pct))
            if len(outside) == 0:
                row.append(max(0.0, float(ts[0] - te)))
            elif outside[-1] == len(ts) - 1:
                row.append(math.inf)
            else:
                row.append(float(ts[outside[-1] + 1] - te))
        out.append(row)
    return out


def reconvergence_stats(per_seed: Sequence[list]) -> dict[str, Any] | None:
    """Median and p90 over seeds of the re-convergence time after each event (events matched by
    order): per axis where the seeds give axes, and of the worst axis; None when no flight of the
    case has events. Each seed's entry: per event a list of three per-axis times, or one number
    (the worst axis, as an event report gives it)."""
    per_seed = [p for p in per_seed if p]
    if not per_seed:
        return None
    n_events = min(len(p) for p in per_seed)
    out = []
    for k in range(n_events):
        values = [p[k] for p in per_seed]
        worst = np.array([max(v) if isinstance(v, (list, tuple)) else v for v in values], dtype=float)
        entry: dict[str, Any] = {"event": k, "worst_median_s": float(_pct(worst, 50)), "worst_p90_s": float(_pct(worst, 90)),
                                 "reconverged_fraction": float(np.isfinite(worst).mean())}
        if all(isinstance(v, (list, tuple)) for v in values):
            arr = np.array(values, dtype=float)
            entry.update(median_s=_pct(arr, 50).tolist(), p90_s=_pct(arr, 90).tolist(),
                         reconverged_fraction_per_axis=np.isfinite(arr).mean(axis=0).tolist())
        out.append(entry)
    return {"events": out, "seeds": len(per_seed)}


# ---------------------------------------------------------------------------- one case
def score_case(summaries: Sequence[dict], baselines: Sequence[dict | None], estimators: Sequence[str],
               series: Sequence[dict] | None = None) -> dict[str, Any]:
    """Every score of one case (its flights over the seeds, one summary each, in seed order),
    per estimator. ``series``: per flight {"t_s": (T,), "error_pct": {name: (T, 3)}}, used for
    re-convergence after events (only when the flights have events)."""
    ident = identifiability(summaries)
    mask = [a not in ident["not_identifiable_axes"] for a in AXES]
    control = summaries[0].get("control_estimator", "paper") if summaries else "paper"
    flights_with_events = [event_times(s) for s in summaries]
    case: dict[str, Any] = {
        "seeds": len(summaries),
        "statuses": {k: sum(1 for s in summaries if s.get("status") == k) for k in sorted({s.get("status") for s in summaries})},
        **ident,
        "identifiable_axes": [a for a, m in zip(AXES, mask) if m],
        "tracking": tracking(summaries, baselines),
        "control_estimator": control,
        "has_events": any(flights_with_events),
        "estimators": {},
    }
    for name in estimators:
        errors = np.array([abs_error_pct(s, name) for s in summaries])
        times = np.array([time_within(s, name, series[k] if series is not None else None)
                          for k, s in enumerate(summaries)])
        entry: dict[str, Any] = {
            "role": summaries[0]["estimators"][name]["role"] if summaries else None,
            "final_error_pct": error_stats(errors, mask),
            "time_within_2pct_s": time_stats(times, mask),
            "coverage_95": coverage(summaries, name, mask),
            "coverage_95_not_identifiable": coverage(summaries, name, [not m for m in mask]) if not all(mask) else None,
            "diverged": sum(1 for s in summaries if s.get("status") == "diverged"),
            "reconvergence": None,
        }
        if case["has_events"]:
            # the per-axis times from the error series where there is one, else the summary's
            # event report (worst axis)
            per_seed = []
            for k, (s, times_ev) in enumerate(zip(summaries, flights_with_events)):
                ser = series[k] if series is not None else None
                if times_ev and ser is not None and name in ser["error_pct"]:
                    per_seed.append(reconvergence_times(ser["t_s"], ser["error_pct"][name], times_ev))
                elif times_ev:
                    per_seed.append(reported_reconvergence(s, name))
            entry["reconvergence"] = reconvergence_stats(per_seed)
        entry["tracking"] = case["tracking"] if name == control else None  # a shadow does not steer
        case["estimators"][name] = entry
    return case


def overall(cases: dict[str, dict], estimators: Sequence[str]) -> dict[str, Any]:
    """Per estimator over the cases: median of the cases' worst-axis median final errors, the
    number of cases where that is within 2 %, the median of the worst-axis times to 2 %, and the
    pooled interval coverage on identifiable axes (mean over cases that have it)."""
    out = {}
    for name in estimators:
        worst = [c["estimators"][name]["final_error_pct"]["worst_median"] for c in cases.values()]
        worst = [w for w in worst if w is not None]
        times = [c["estimators"][name]["time_within_2pct_s"]["worst_median"] for c in cases.values()]
        times = [t for t in times if t is not None]
        cov = [c["estimators"][name]["coverage_95"]["pooled"] for c in cases.values()
               if c["estimators"][name]["coverage_95"] is not None and c["estimators"][name]["coverage_95"].get("pooled") is not None]
        out[name] = {
            "cases_scored": len(worst),
            "worst_error_pct_median_over_cases": float(_pct(np.array(worst), 50)) if worst else None,
            "cases_within_2pct": int(sum(w <= BAND_PCT for w in worst)),
            "time_within_2pct_s_median_over_cases": float(_pct(np.array(times), 50)) if times else None,
            "coverage_95_mean": float(np.mean(cov)) if cov else None,
        }
    return out


# ---------------------------------------------------------------------------- the closed loop
CLOSED_LOOP_METRICS = (("position", "position_rmse_m"), ("rate", "rate_error_rms_rad_s"))


def _steered(summary: dict, key: str) -> float:
    """A closed-loop number of one flight (m or rad/s); +inf for a diverged flight or an
    undefined number, so that a failure sorts as the worst value and is never dropped."""
    if summary.get("status") == "diverged":
        return math.inf
    return _inf(summary.get(key))


def ratio_stats(values: np.ndarray, base: np.ndarray) -> dict[str, Any]:
    """Median and p90 over seeds of ``values``, of ``base`` and of ``values / base`` (over the
    seeds whose base is finite and positive; an infinite value gives an infinite ratio)."""
    values, base = np.asarray(values, dtype=float), np.asarray(base, dtype=float)
    have = np.isfinite(base) & (base > 0)
    out: dict[str, Any] = {"median": float(_pct(values, 50)) if len(values) else None,
                           "baseline_median": float(_pct(base[have], 50)) if have.any() else None,
                           "seeds_with_baseline": int(have.sum())}
    if have.any():
        ratio = values[have] / base[have]
        out["ratio_median"], out["ratio_p90"] = float(_pct(ratio, 50)), float(_pct(ratio, 90))
    else:
        out["ratio_median"] = out["ratio_p90"] = None
    return out


def closed_loop(flights: Sequence[tuple[dict, dict | None, Sequence[bool]]], estimator: str | None) -> dict[str, Any]:
    """How one controller flies a set of flights (one case's seeds, or a condition's cases and
    seeds pooled): per flight (its summary, the summary of the ``fixed-true`` baseline of the same
    case and seed or None, the identifiable axes of its case).

    ``position`` and ``rate``: :func:`ratio_stats` of the position RMS (m) and the body-rate-error
    RMS (rad/s) against the baseline's; ``identification``: the worst identifiable axis's |final
    error| (%) of ``estimator`` (the one steering; None for the baseline itself), median and p90
    over the flights that have an identifiable axis; ``diverged``: how many flights diverged (they
    count as infinite ratios); ``baseline_diverged``: how many baselines did."""
    out: dict[str, Any] = {"flights": len(flights),
                           "statuses": {k: sum(1 for s, _, _ in flights if s.get("status") == k)
                                        for k in sorted({str(s.get("status")) for s, _, _ in flights})},
                           "diverged": sum(1 for s, _, _ in flights if s.get("status") == "diverged"),
                           "baseline_diverged": sum(1 for _, b, _ in flights if b is not None and b.get("status") == "diverged")}
    for label, key in CLOSED_LOOP_METRICS:
        values = np.array([_steered(s, key) for s, _, _ in flights])
        base = np.array([math.nan if b is None else _steered(b, key) for _, b, _ in flights])
        out[label] = ratio_stats(values, base)
    worst = []
    if estimator is not None:
        for s, _, mask in flights:
            m = np.asarray(mask, dtype=bool)
            if m.any() and estimator in s.get("estimators", {}):
                worst.append(math.inf if s.get("status") == "diverged" else float(abs_error_pct(s, estimator)[m].max()))
    out["identification"] = ({"worst_median": float(_pct(np.array(worst), 50)), "worst_p90": float(_pct(np.array(worst), 90)),
                              "flights": len(worst)} if worst else None)
    return out


def best_closed_loop(rows: dict[str, dict[str, Any]], names: list[str]) -> str | None:
    """The controller (paper or a control-role estimator) with the lowest median position-RMS
    ratio to the baseline, fewer divergences first (ties: the order of ``names``); None when no
    controller has a ratio."""
    scored = [n for n in names if rows[n]["position"]["ratio_median"] is not None]
    if not scored:
        return None
    return min(scored, key=lambda n: (rows[n]["diverged"], rows[n]["position"]["ratio_median"], names.index(n)))
