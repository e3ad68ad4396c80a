"""The summary of a flight (``summary.json``) and the check of its expectations."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from quadadapt.results import analysis
from quadadapt.results.events import event_report
from quadadapt.config import Bound, Scenario
from quadadapt.sim.flight import FlightResult

PER_AXIS = {"inertia_error_pct": ("x", "y", "z"), "w1_error": ("x", "y", "z")}


def _list(a) -> list[float]:
    return [float(x) for x in np.asarray(a).reshape(-1)]


def _maybe(a) -> list[float | None]:
    """As _list, NaN as None (an answer the method does not give, e.g. the CoM's rz)."""
    return [float(x) if np.isfinite(x) else None for x in np.asarray(a, dtype=float).reshape(-1)]


def evaluate_expectations(scenario: Scenario, metrics: dict[str, Any], diverged: bool) -> list[dict[str, Any]]:
    """One entry per bound: name, value, limit, passed. Per-axis metrics are compared by
    magnitude, axis by axis. A diverged flight fails every metric bound: its numbers are not a
    flight's result."""
    expect = scenario.expect
    out = [{"name": "diverged", "value": diverged, "limit": expect.diverged, "passed": diverged == expect.diverged}]
    for name in ("inertia_error_pct", "w1_error", "position_rmse_m", "position_error_final_m",
                 "rate_error_rms_rad_s", "saturated_fraction"):
        bound: Bound | None = getattr(expect, name)
        if bound is None:
            continue
        value = metrics[name]
        axes = PER_AXIS.get(name)
        values = [abs(v) for v in value] if axes else [value] * 3
        for kind, limits in (("max", bound.max), ("min", bound.min)):
            if limits is None:
                continue
            for i in range(3 if axes else 1):
                v, lim = values[i], limits[i]
                ok = (v <= lim if kind == "max" else v >= lim) and math.isfinite(v) and not (diverged and not expect.diverged)
                label = f"|{name}[{axes[i]}]|" if axes else name
                out.append({"name": f"{label} {'<=' if kind == 'max' else '>='} {lim:g}", "value": v, "limit": lim, "passed": bool(ok)})
    return out


def _estimator_expectations(scenario: Scenario, estimators: dict[str, Any], diverged: bool) -> list[dict[str, Any]]:
    """Each estimator's own ``expect_error_pct`` bound, axis by axis, on |final error|."""
    out = []
    for section in scenario.estimators:
        bound = section.expect_error_pct
        if bound is None or section.name not in estimators:
            continue
        errors = estimators[section.name]["error_pct"]
        for kind, limits in (("max", bound.max), ("min", bound.min)):
            if limits is None:
                continue
            for i, axis in enumerate(PER_AXIS["inertia_error_pct"]):
                v, lim = abs(errors[i]), limits[i]
                ok = (v <= lim if kind == "max" else v >= lim) and math.isfinite(v) and not diverged
                out.append({"name": f"|estimators.{section.name}.error_pct[{axis}]| {'<=' if kind == 'max' else '>='} {lim:g}",
                            "value": v, "limit": lim, "passed": bool(ok)})
    return out


def _not_physical(final: Any) -> str | None:
    """Why a finite final estimate (Ix, Iy, Iz) is no rigid body's (a moment <= 0, or the triangle
    inequality broken), or None; a non-finite one is the guard's to report."""
    if final is None or any(v is None for v in final):
        return None
    ix, iy, iz = (float(v) for v in final)
    if not all(math.isfinite(v) for v in (ix, iy, iz)):
        return None
    if min(ix, iy, iz) <= 0:
        return f"a moment <= 0 ({ix:.4g}, {iy:.4g}, {iz:.4g} kg·m²)"
    if ix + iy < iz or iy + iz < ix or iz + ix < iy:
        return f"the triangle inequality broken ({ix:.4g}, {iy:.4g}, {iz:.4g} kg·m²)"
    return None


def estimator_summaries(result: FlightResult, true_diag: np.ndarray, true_com_m: np.ndarray | None = None
                        ) -> dict[str, Any]:
    """Per estimator (control role and shadows): final estimate, error, time to stay within 2 %,
    and, where the method gives one, its 95 % interval and whether that holds the truth. With the
    CoM option: ``com_m`` (rx, ry, null: rz is not observable from thrust; m, body frame),
    ``com_ci95_m``, ``com_error_mm`` against ``true_com_m`` (the compiled model's CoM) and
    ``com_covers_truth`` (x, y). With the change test (rls/iv ``cusum_threshold``): ``alarms_s``,
    its alarm times (s since the estimator's reset, the flight's start)."""
    out: dict[str, Any] = {}
    t = result.log["t_s"]
    for name, e in result.estimators.items():
        final = np.asarray(e["inertia_kg_m2"], dtype=float)
        error = (final - true_diag) / true_diag * 100.0
        column = result.log.get(e["log_column"])
        within = None
        if column is not None and len(t):
            series = (column - true_diag) / true_diag * 100.0
            within = [analysis.time_inside_band(t, series[:, i], 2) for i in range(3)]
        ci = e.get("ci95_kg_m2")
        entry = {
            "role": e["role"],
            "final_kg_m2": _list(final),
            "error_pct": _list(error),
            "time_within_2pct_s": within,
            "ci95_kg_m2": None if ci is None else _list(ci),
            "covers_truth": None if ci is None else [bool(abs(f - tr) <= c) for f, tr, c in zip(final, true_diag, ci)],
        }
        for key in ("products_kg_m2", "torque_bias_nm"):
            if e.get(key) is not None:
                entry[key] = _list(e[key])
        com = e.get("com_m")
        if com is not None:
            com = np.asarray(com, dtype=float)
            com_ci = np.asarray(e.get("com_ci95_m"), dtype=float)
            entry["com_m"] = _maybe(com)
            entry["com_ci95_m"] = _maybe(com_ci)
            if true_com_m is not None:
                err = (com[:2] - np.asarray(true_com_m, dtype=float)[:2]) * 1e3
                entry["com_error_mm"] = _maybe(err)
                entry["com_covers_truth"] = [bool(abs(d) <= c * 1e3) for d, c in zip(err, com_ci[:2])]
        if e.get("alarms_s") is not None:  # the change test's alarm times, s (rls/iv cusum_threshold)
            entry["alarms_s"] = [float(a) for a in e["alarms_s"]]
        if e.get("trust_gate") is not None:  # the control law's trust gate (estimators/gate.py)
            entry["trust_gate"] = dict(e["trust_gate"])
        if e.get("failed") is not None:  # estimators/guard.py: its answers from then on are null
            entry["failed"] = dict(e["failed"])
        out[name] = entry
    return out


def _offline_com(result: FlightResult, log: dict, true_diag: np.ndarray) -> dict[str, Any]:
    """Where an estimator carries the CoM (``com: true``): the offline fit with the CoM fitted too
    (analysis.offline_estimate(com=True)), the yardstick of the online CoM estimates. Nothing
    otherwise (the shipped summaries keep their keys)."""
    if not any(getattr(s, "com", False) for s in result.scenario.estimators):
        return {}
    truth = result.vehicle.truth
    fit = analysis.offline_estimate(log, result.vehicle.model, truth.com_m,
                                    np.array(result.scenario.vehicle.nominal.inertia_kg_m2), com=True)
    com = fit.com_m if fit.com_m is not None else np.full(3, np.nan)
    return {"offline_com_fit": {
        "inertia_kg_m2": _maybe(fit.inertia_kg_m2),
        "inertia_error_pct": _maybe((fit.inertia_kg_m2 - true_diag) / true_diag * 100.0),
        "com_m": _maybe(com),
        "com_error_mm": _maybe((com[:2] - truth.com_m[:2]) * 1e3),
    }}


def build_summary(result: FlightResult) -> dict[str, Any]:
    """The summary of a flight (what ``summary.json`` holds): status, true / initial / final
    inertia (kg·m²) and signed errors (%), tracking, rotors, excitation, every expectation."""
    # An estimate near the float range overflows its error (inf, written as null with a
    # reason): that is an answer, not a warning to print.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _build_summary(result)


def _build_summary(result: FlightResult) -> dict[str, Any]:
    scenario = result.scenario
    truth = result.vehicle.truth
    true_diag = truth.diag_kg_m2
    error_pct = (result.w2_final_kg_m2 - true_diag) / true_diag * 100.0
    w1_error = result.w1_final - truth.w1
    diverged = result.diverged_reason is not None
    metrics = {
        "inertia_error_pct": _list(error_pct),
        "w1_error": _list(w1_error),
        **{k: float(v) for k, v in result.stats.items()},
    }
    log = result.log
    offline = analysis.offline_estimate(log, result.vehicle.model, truth.com_m, np.array(scenario.vehicle.nominal.inertia_kg_m2))
    offline_error = (offline.inertia_kg_m2 - true_diag) / true_diag * 100.0
    est_error_t = (log["w2_hat_kg_m2"] - true_diag) / true_diag * 100.0
    within = {
        f"time_within_{band}pct_s": [analysis.time_inside_band(log["t_s"], est_error_t[:, i], band) for i in range(3)]
        for band in (5, 2)
    }
    warnings = []
    for axis in offline.not_excited:
        i = analysis.AXES.index(axis)
        warnings.append(
            f"I{axis} was not excited enough to be identified: with {analysis.GYRO_NOISE_RAD_S} rad/s gyro noise this "
            f"flight pins it down only to ±{offline.predicted_std_pct[i]:.3g} % (1σ; limit {analysis.MAX_STD_PCT} %)"
        )
    for i, axis in enumerate(analysis.AXES):
        if within["time_within_2pct_s"][i] is None and result.scenario.controller.variant == "adaptive":
            warnings.append(f"I{axis} estimate did not converge: final error {error_pct[i]:+.3g} %, not inside ±2 % at the end")
    if diverged:
        warnings.append(f"diverged at t = {result.diverged_at_s:.3f} s: {result.diverged_reason}")
    estimators = estimator_summaries(result, true_diag, truth.com_m)
    if offline.unavailable_reason:
        warnings.append(f"no offline fit: {offline.unavailable_reason}")
    if result.interrupted:
        warnings.append(f"interrupted at t = {result.sim_time_s:.3f} s ({result.interrupted}): the flight is incomplete")
    if result.events:  # issue 11: the plant changed during the flight
        warnings.append("the plant changed during the flight (events): the top-level truth is the vehicle at the end; "
                        "the offline fit assumes one plant over the whole log")
    failed = {name: e["failed"] for name, e in estimators.items() if "failed" in e}
    for name, f in failed.items():
        if estimators[name]["role"] == "control":  # the divergence warning says it already
            continue
        at = f"t = {f['at_s']:.4f} s" if f.get("at_s") is not None else "the end"
        warnings.append(f"estimator {name} ({estimators[name]['role']}) failed at {at}: {f['reason']}; "
                        "its estimates are null from then on")
    for name, e in estimators.items():
        why = _not_physical(e.get("final_kg_m2"))
        if why is not None and "failed" not in e:
            e["not_physical"] = why
            warnings.append(f"estimator {name} ({e['role']}) ends with an inertia that no rigid body has: {why}")
    expectations = evaluate_expectations(scenario, metrics, diverged)
    expectations += _estimator_expectations(scenario, estimators, diverged)
    # A failed shadow never touches the flight, but its run is not a clean one: it fails the
    # flight's expectations (status expectations-failed, exit 1), naming it.
    expectations += [{"name": f"estimators.{name} did not fail", "value": f["reason"], "limit": None, "passed": False}
                     for name, f in failed.items() if estimators[name]["role"] == "shadow"]
    passed = all(e["passed"] for e in expectations) and not result.interrupted
    status = "interrupted" if result.interrupted else "diverged" if diverged else ("ok" if passed else "expectations-failed")
    return strict_json({
        "scenario": scenario.name,
        "status": status,
        "expectations_passed": passed,
        "diverged_reason": result.diverged_reason,
        "diverged_at_s": result.diverged_at_s,
        "interrupted": result.interrupted,
        "duration_s": scenario.simulation.duration_s,
        "variant": scenario.controller.variant,
        "seed": scenario.seed,
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        "physics_steps": result.physics_steps,
        "control_updates": result.control_updates,
        "integrator": scenario.simulation.integrator,
        "timestep_s": scenario.simulation.timestep_s,
        "control_rate_hz": scenario.simulation.control_rate_hz,
        "rotor_mode": scenario.rotors.mode,
        "mass_true_kg": truth.mass_kg,
        "com_true_m": _list(truth.com_m),
        "inertia_true_kg_m2": _list(true_diag),
        "inertia_tensor_true_kg_m2": [_list(row) for row in truth.inertia_kg_m2],
        "inertia_initial_estimate_kg_m2": _list(result.w2_initial_kg_m2),
        "inertia_final_estimate_kg_m2": _list(result.w2_final_kg_m2),
        "inertia_error_pct": metrics["inertia_error_pct"],
        "w1_true": _list(truth.w1),
        "w1_initial_estimate": _list(result.w1_initial),
        "w1_final_estimate": _list(result.w1_final),
        "w1_error": metrics["w1_error"],
        "w1_implied_by_inertia_estimate": _list(analysis.w1_from_inertia(result.w2_final_kg_m2)),
        "offline_inertia_kg_m2": _list(offline.inertia_kg_m2),
        "offline_inertia_error_pct": _list(offline_error),
        "offline_inertia_tensor_kg_m2": [_list(row) for row in offline.tensor_kg_m2],
        "offline_residual_rms_nm_s": offline.residual_rms_nm_s,
        "offline_unavailable_reason": offline.unavailable_reason,
        **_offline_com(result, log, true_diag),
        "excitation": {
            "predicted_std_pct": _list(offline.predicted_std_pct),
            "information_min_eigenvalue": offline.min_eigenvalue,
            "information_condition_number": offline.condition_number,
            "not_excited": list(offline.not_excited),
            "gyro_noise_rad_s": analysis.GYRO_NOISE_RAD_S,
            "window_s": analysis.WINDOW_S,
            "max_std_pct": analysis.MAX_STD_PCT,
        },
        **within,
        "position_rmse_m": metrics["position_rmse_m"],
        "position_error_final_m": metrics["position_error_final_m"],
        "rate_error_rms_rad_s": metrics["rate_error_rms_rad_s"],
        "max_rotor_thrust_n": metrics["max_rotor_thrust_n"],
        "rotor_thrust_limit_n": result.vehicle.max_thrust_n,
        "saturated_fraction": metrics["saturated_fraction"],
        "products_true_kg_m2": [float(truth.inertia_kg_m2[0, 1]), float(truth.inertia_kg_m2[0, 2]),
                                float(truth.inertia_kg_m2[1, 2])],
        "control_estimator": scenario.controller.estimator,
        "estimators": estimators,
        "warnings": warnings,
        "expectations": expectations,
        **({"events": event_report(result.events, log, scenario.simulation.duration_s, tuple(scenario.events))} if result.events else {}),
    })


# Why a summary number is undefined (JSON null), by the start of its dotted path.
_UNDEFINED = (
    ("excitation.predicted_std_pct", "infinite: the flight's information matrix is singular along this axis"),
    ("excitation.information_condition_number", "infinite: the information matrix is singular"),
    ("excitation.information_min_eigenvalue", "no interval to accumulate information over"),
    ("offline_inertia_tensor_kg_m2", "the data cannot separate the six tensor entries"),
    ("offline_", "no offline fit (see offline_unavailable_reason)"),
    ("inertia_error_pct", "the estimate is not a finite number"),
    ("max_rotor_thrust_n", "no control update ran"),
)


def strict_json(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary with every NaN/Infinity replaced by null (strict JSON parsers reject those
    tokens) and ``undefined`` mapping each such path to the reason."""
    undefined: dict[str, str] = {}

    def walk(value: Any, path: str) -> Any:
        if isinstance(value, dict):
            return {k: walk(v, f"{path}.{k}" if path else k) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [walk(v, f"{path}[{i}]") for i, v in enumerate(value)]
        if isinstance(value, (float, np.floating)) and not math.isfinite(value):
            reason = next((why for prefix, why in _UNDEFINED if path.startswith(prefix)), "not a finite number")
            undefined[path] = f"{reason} ({float(value)})"
            return None
        if isinstance(value, np.generic):
            return value.item()
        return value

    out = walk(summary, "")
    out["undefined"] = undefined
    return out


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        width = "".join(c for c in spec.split(".")[0] if c.isdigit())
        return "n/a".rjust(int(width)) if width else "n/a"
    return format(value, spec)


def _value(value: Any) -> str:
    """An expectation's value as a reader wants it: four significant digits for a number (the
    limits are given with at most that many), the text otherwise."""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def format_table(summary: dict[str, Any], recording: str | None) -> str:
    """The short table ``quadadapt run`` ends with."""
    lines = [f"scenario {summary['scenario']}: {summary['status']}"
             + (f" at t = {summary['diverged_at_s']:.3f} s ({summary['diverged_reason']})" if summary["diverged_reason"] else "")
             + (f" at t = {summary['sim_time_s']:.3f} s of {summary['duration_s']:g} s" if summary.get("interrupted") else "")]
    lines.append(f"{'axis':<5}{'true kg·m²':>13}{'initial':>13}{'final':>13}{'error %':>10}{'offline':>13}{'error %':>10}")
    for i, axis in enumerate(("Ix", "Iy", "Iz")):
        lines.append(
            f"{axis:<5}{_fmt(summary['inertia_true_kg_m2'][i], '>13.6f')}{_fmt(summary['inertia_initial_estimate_kg_m2'][i], '>13.6f')}"
            f"{_fmt(summary['inertia_final_estimate_kg_m2'][i], '>13.6f')}{_fmt(summary['inertia_error_pct'][i], '>+10.2f')}"
            f"{_fmt(summary['offline_inertia_kg_m2'][i], '>13.6f')}{_fmt(summary['offline_inertia_error_pct'][i], '>+10.2f')}"
        )
    lines.append(
        f"position RMSE {_fmt(summary['position_rmse_m'], '.4f')} m, final error {_fmt(summary['position_error_final_m'], '.4f')} m, "
        f"saturated {_fmt(100 * summary['saturated_fraction'], '.1f')}% of updates"
    )
    lines.append(
        f"{summary['sim_time_s']:.2f} s simulated in {summary['wall_time_s']:.2f} s wall "
        f"({summary['sim_time_s'] / max(summary['wall_time_s'], 1e-9):.1f}x real time)"
    )
    for event in summary.get("events", []):  # issue 11: per event, the control role's re-convergence
        control = event["estimators"].get("control", {})
        again = control.get("time_to_reconverge_2pct_s")
        lines.append(f"event {event.get('what') or event['type']} at {event['applied_at_s']:.3f} s: "
                     + (f"re-converged within 2 % in {again:.2f} s" if again is not None else "not back within 2 %")
                     + f", peak position error after {_fmt(event['peak_position_error_after_m'], '.3f')} m")
    for warning in summary.get("warnings", []):
        lines.append(f"warning: {warning}")
    failed = [e for e in summary["expectations"] if not e["passed"]]
    for e in failed:
        lines.append(f"FAILED expectation {e['name']}: value {_value(e['value'])}")
    if not failed:
        lines.append(f"all {len(summary['expectations'])} expectations hold")
    if recording:
        lines.append(f"recording: {recording}   (open with: rerun {recording})")
    return "\n".join(lines)
