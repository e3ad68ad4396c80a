"""``quadadapt identify-log``: a recorded flight log through the estimator stage, online and
offline, and the run folder it leaves.

- **Input**: the log input stage (:mod:`quadadapt.logs.replay`) turns the log into gap-free
  pieces on a uniform control period: gyro rates and the rotor torque of the vehicle's motor
  model (first-order lag on the command, thrust curve, mixer rows from its params.yaml).
- **Online**: the estimators are built exactly as a scenario builds its shadow estimators
  (``config.build.estimators`` from an ``estimators:`` list the scenario schema validates, so
  every zoo option works) and are handed one :class:`~quadadapt.estimators.base.RateSignals`
  per period, in time order: ν = the gyro, τ = the modelled torque held over the coming period
  (or, for a section with ``torque: lagged``, the raw commands' torque, which the estimator lags
  itself). A log has no tracking error: ν_d = ν, e = α·e = s = ν̇_d = 0, nothing saturated.
  At a split (a hole in the log) a zoo estimator's regression restarts (no regression point
  spans the hole); its estimate and covariance carry on.
- **Offline**: the batch least squares the flight summary uses as its reference
  (:func:`quadadapt.results.analysis.regressor`: the integrated momentum equation per interval,
  trapezoid rule), with the CoM's (rx, ry) fitted beside the moments (the thrust-proportional
  torque, as the estimators' ``com`` option), on the same pieces and torque, reported in two forms: summed over disjoint
  windows of ``window_s`` (default 50 ms, the zoo's window form; the headline ``offline_fit``)
  and per interval as the flight summary does (``offline_fit_per_interval``; on a real gyro its
  noisy rate increments bias it low, errors in variables). The excitation diagnostics are the
  summary's (analysis.py: predicted std of each moment under 0.01 rad/s gyro noise; an axis above
  2 % is reported as not identified).
- **Sim against real** (:mod:`quadadapt.results.sim_vs_real`): the vehicle's compiled MuJoCo
  model with the identified inertia (the recommended estimator's final estimate, else the offline
  fit) and with each published one, started at the logged gyro rate and driven by the same motor
  model's thrusts, predicts the rates 1 step, 10, 50 and 100 ms ahead; the summary's
  ``sim_vs_real`` block holds the RMS residual against the logged gyro per set, horizon and axis.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadadapt.config import parse_scenario, read_yaml, to_plain
from quadadapt.config.schema import RECOMMENDED
from quadadapt.config.build import estimators as build_estimators
from quadadapt.errors import QuadadaptError
from quadadapt.estimators.base import Estimator, RateSignals
from quadadapt.estimators.zoo import ZOO
from quadadapt.logs.replay import FlightLog, LogInputError, LogVehicle, Replay, load_vehicle, parse_segment, prepare, read_log
from quadadapt.plant.vehicle import GroundTruth, VehicleParams
from quadadapt.results import analysis
from quadadapt.results.outputs import building_folder, check_folder_target

KIND = "identify-log"  # the run folder's marker kind (results/outputs.py)
SUMMARY, SIGNALS, RECORDING, ESTIMATORS = "summary.json", "signals.npz", "recording.rrd", "estimators.yaml"
DEFAULT_ESTIMATORS = f"{RECOMMENDED},rls,iv"  # the recommended configuration (config/schema.py), and the two it is built on
DEFAULT_WINDOW_S = 0.05  # the offline fit's windows: the zoo's default window form
SETTLE_BAND_PCT = 2.0
# An axis whose offline fit moves by more than this between the windowed and the per-interval
# form is reported as not identified: on real data model errors (the motor model, the yaw torque
# ratio, the gyro's own filtering) rather than white noise limit what a segment pins down.
FORM_SPREAD_MAX_PCT = 10.0
CI95_EVERY_S = 0.1  # how often the replay samples each estimator's interval for the recording
# References reported beside every estimate: params.yaml inertia_kg_m2 entries (label, short name).
REFERENCE_KEYS = (("data_driven", "eschmann2024"), ("literature", "foerster2015"))


class IdentifyLogError(QuadadaptError):
    """Bad input to identify-log (one line naming the argument)."""


# ---------------------------------------------------------------------------- estimators
def _row_std_nm(start_kg_m2: tuple[float, float, float]) -> float:
    """The zoo's assumed row error (1e-3 N·m, sized for the 1 kg Table 1 vehicle) scaled by the
    vehicle's inertia against Table 1's: torques scale with inertia at equal angular rates."""
    table1 = float(np.mean(VehicleParams().inertia_kg_m2))
    return 1e-3 * float(np.mean(start_kg_m2)) / table1


# The recommended configuration on a log (docs/real-flights.md, measured on the shipped
# segments): the shifted-instrument IV on 50 ms windows (the same window one sample earlier as
# the instrument, estimators/iv.py), with the CoM, ci_hac, the log stage's torque and no change
# test. Why not the simulation preset (config/schema.py: RLS on the triangle form): on a log the
# triangle's weights reach 2 windows, and on log15 55-90 s it ends +0.7 / +0.8 % from the offline
# fit on the identified Ixx, Iyy (+4.5 / +4.7 % with 100 ms), log16 32-38 s +2.3 % on Izz, where
# this recipe is within 0.6 % of it; the firmware's low-pass filtered gyro is not the white noise
# the triangle averages away. The torque: the log stage's (its motor model lags the normalised
# command before the thrust curve; torque: lagged would lag the commanded torque again,
# linearly: on log15 that moved the estimate 1.5 % off the same form's offline fit, which the
# stage's torque matches to 4 digits); no change test (a log is one vehicle, segmented where it
# changed; on real data the CUSUM alarmed on log10 and log16 32-38 s, where no change is known,
# and kept only the data after the alarm). Options written beside ``type: recommended`` replace
# these.
LOG_RECOMMENDED: dict[str, Any] = {"type": "iv", "name": RECOMMENDED, "form": "window", "window_s": 0.05,
                                   "torque": "commanded", "com": True, "ci_hac": True, "cusum_threshold": None,
                                   "instrument_shift_periods": 1}
RECOMMENDED_SHIFT = int(LOG_RECOMMENDED["instrument_shift_periods"])  # the offline IV's instrument: the log recipe's
_SCALED = ("rls", "iv", RECOMMENDED)  # the entries whose row_std_nm (an absolute torque) follows the vehicle


def _for_log(entry: Any, start_kg_m2: tuple[float, float, float]) -> Any:
    """An estimators entry as a replay flies it: the row error of rls/iv/recommended scaled to
    the vehicle, the recommended preset as LOG_RECOMMENDED (options the entry gives replace its)."""
    if not isinstance(entry, dict):
        return entry
    out = dict(entry)
    if out.get("type") == RECOMMENDED:
        out = {**LOG_RECOMMENDED, **{k: v for k, v in out.items() if k != "type"}}
    if out.get("type") in _SCALED and "row_std_nm" not in out:
        out["row_std_nm"] = float(f"{_row_std_nm(start_kg_m2):.3g}")
    return out


def estimator_entries(spec: str | None, start_kg_m2: tuple[float, float, float]) -> list[dict]:
    """``--estimators``: comma-separated zoo types (``rls``, ``iv``, ...: their defaults, with the
    row error scaled to the vehicle) and ``module:Class`` / ``file.py:Class`` (a user's class), or
    one YAML file holding a scenario ``estimators:`` list (or a mapping with that key)."""
    text = DEFAULT_ESTIMATORS if spec is None else spec.strip()
    if text.endswith((".yaml", ".yml")):
        if not Path(text).is_file():
            raise IdentifyLogError(f"--estimators {text}: no such file")
        try:
            raw = read_yaml(Path(text), "estimators")
        except QuadadaptError as exc:
            raise IdentifyLogError(f"--estimators {exc}") from None
        if isinstance(raw, dict):
            raw = raw.get("estimators")
        if not isinstance(raw, list) or not raw:
            raise IdentifyLogError(f"--estimators {text}: expected a YAML list of estimator entries (or estimators: [...])")
        # The least-squares family's row error follows the vehicle where the file does not give it
        # (as for the names below, and as the benchmark's --base scales it).
        return [_for_log(e, start_kg_m2) for e in raw]
    out = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        if ":" in item:
            out.append({"type": "custom", "name": item.rpartition(":")[2].lower(), "class_path": item})
        elif item == "paper":
            raise IdentifyLogError("--estimators paper: the paper's law adapts on the control law's tracking error, which "
                                   "a log does not have; use a regression estimator (rls, iv, ...)")
        elif item in ZOO or item == RECOMMENDED:
            out.append(_for_log({"type": item, "name": item}, start_kg_m2))
        else:
            import difflib

            close = difflib.get_close_matches(item, [RECOMMENDED, *sorted(ZOO)], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise IdentifyLogError(f"--estimators {item}: unknown estimator{hint}; give {RECOMMENDED!r} (the preset), zoo "
                                   f"types ({', '.join(sorted(ZOO))}), module:Class, or a YAML file of entries")
    if not out:
        raise IdentifyLogError(f"--estimators {spec!r}: no estimator named")
    return out


def build(entries: list[dict], vehicle: LogVehicle, start_kg_m2: tuple[float, float, float], motor_tau_s: float,
          flag: str = "--estimators") -> tuple[Any, list[Estimator]]:
    """(the scenario that carries the sections, the estimators), built as a flight builds its
    shadows: the nominal vehicle is ``vehicle`` with the starting inertia, the rotors' time
    constant ``motor_tau_s`` (what ``torque: lagged`` sections use)."""
    for i, e in enumerate(entries):
        if isinstance(e, dict) and e.get("type") == "paper":
            raise IdentifyLogError(f"{flag}: estimators[{i}] is the paper's law, which adapts on a tracking error a log "
                                   "does not have; use a regression estimator (rls, iv, ...)")
    raw = {"name": "identify-log", "vehicle": {"nominal": {"mass_kg": vehicle.mass_kg, "inertia_kg_m2": list(start_kg_m2)}},
           "rotors": {"mode": "limited", "tau_m_s": max(motor_tau_s, 1e-6) if motor_tau_s > 0 else 0.0},
           "estimators": entries}
    try:
        scenario = parse_scenario(raw, flag)
    except QuadadaptError as exc:
        raise IdentifyLogError(str(exc)) from None
    truth = GroundTruth(vehicle.mass_kg, np.zeros(3), np.diag(np.array(start_kg_m2, dtype=float)))
    _, shadows = build_estimators([scenario], [truth])
    return scenario, shadows


# ---------------------------------------------------------------------------- online
@dataclass
class Track:
    """One estimator's answers over the replay: ``inertia_kg_m2`` (n, 3) after each update at
    ``t_s`` (n,); ``ci95_kg_m2`` (m, 3) at ``ci_t_s`` (m,) (NaN where it gives none)."""

    name: str
    t_s: np.ndarray = field(repr=False)
    inertia_kg_m2: np.ndarray = field(repr=False)
    ci_t_s: np.ndarray = field(repr=False)
    ci95_kg_m2: np.ndarray = field(repr=False)


def _vec(row: np.ndarray) -> tuple[float, float, float]:
    return float(row[0]), float(row[1]), float(row[2])


def _restart_regression(est: Any) -> None:
    """At a hole in the log: a zoo estimator's regression front end starts again (its estimate
    and covariance are kept); other estimators see the next sample as the next period."""
    inner = getattr(est, "inner", est)  # behind its guard
    restart = getattr(inner, "restart_regression", None)
    if restart is not None:
        restart()
        return
    regression = getattr(inner, "regression", None)
    if regression is not None and hasattr(regression, "reset"):
        regression.reset(1)


def replay_online(replay: Replay, ests: list[Estimator], lagged: list[bool]) -> list[Track]:
    """Hand every estimator one RateSignals per period, in time order (module docstring);
    ``lagged[i]``: estimator i models the motor lag itself (gets the raw commands' torque)."""
    dt = replay.period_s
    n = replay.samples
    est_rows = [np.full((n, 3), np.nan) for _ in ests]
    ci_every = max(1, int(round(CI95_EVERY_S / dt)))
    ci_idx: list[int] = []
    ci_rows: list[list[tuple]] = [[] for _ in ests]
    t_all = np.concatenate([p.t_s for p in replay.pieces]) if replay.pieces else np.zeros(0)
    zero = (0.0, 0.0, 0.0)
    k = 0
    for index, piece in enumerate(replay.pieces):
        if index:
            for est in ests:
                _restart_regression(est)
        nu, hold, cmd = piece.nu_rad_s, piece.tau_hold_nm, piece.tau_cmd_nm
        thrust_hold, thrust_cmd = piece.collective_hold_n, piece.collective_cmd_n
        for j in range(len(piece)):
            rates = _vec(nu[j])
            t = float(piece.t_s[j])
            sample_ci = (k % ci_every == 0) or k == n - 1
            if sample_ci:
                ci_idx.append(k)
            for e, est in enumerate(ests):
                tau = _vec(cmd[j]) if lagged[e] else _vec(hold[j])
                thrust = float(thrust_cmd[j] if lagged[e] else thrust_hold[j])  # the CoM option's column
                est.update(RateSignals(t, rates, rates, zero, zero, zero, zero, tau, False, thrust_n=thrust), dt)
                est_rows[e][k] = est.inertia_kg_m2
                if sample_ci:
                    ci = est.ci95_kg_m2()
                    ci_rows[e].append((math.nan,) * 3 if ci is None else tuple(float(c) for c in ci))
            k += 1
    ci_t = t_all[np.array(ci_idx, dtype=int)] if ci_idx else np.zeros(0)
    return [Track(est.name, t_all, est_rows[e], ci_t, np.array(ci_rows[e], dtype=float).reshape(-1, 3))
            for e, est in enumerate(ests)]


# ---------------------------------------------------------------------------- offline
@dataclass(frozen=True)
class OfflineFit:
    """Batch least squares on the replayed pieces (analysis.regressor rows).

    form: ``"window"`` (rows summed over disjoint windows of ``window_s``) or ``"interval"``.
    inertia_kg_m2 (3,) diagonal fit; tensor_kg_m2 (3, 3) six-entry fit (NaN where rank-deficient);
    residual_rms_nm: RMS of the rows' residual divided by their span (a mean torque error, N·m);
    residual_t_s / residual_nm: each row triple's end time and residual (N·m), for plotting.
    """

    form: str
    window_s: float
    inertia_kg_m2: np.ndarray
    tensor_kg_m2: np.ndarray
    residual_rms_nm: float
    rows: int
    residual_t_s: np.ndarray = field(repr=False)
    residual_nm: np.ndarray = field(repr=False)
    com_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))  # fitted (rx, ry, NaN), m, body frame


def _piece_rows(replay: Replay, window_s: float | None, shift: int = 0):
    """Per piece: (end times (w,), Φ (w, 3, 8), y (w, 3), span (w,), Z (w, 3, 8)) of the
    regression rows; Φ's columns: the six inertia entries, then the CoM's (rx, ry)
    (analysis.com_columns with the collective thrust along body z). Z: with ``shift`` s > 0 the
    shifted instrument (estimators/iv.py): Φ with each row's rate increment taken s samples
    earlier at both ends (rows whose start has no sample s earlier are left out of all four);
    else Φ itself."""
    out = []
    for p in replay.pieces:
        phi, y = analysis.regressor(p.t_s, p.nu_rad_s, p.tau_nm)
        force = np.zeros((len(p), 3))
        force[:, 2] = p.thrust_n.sum(axis=1)
        phi = np.concatenate([phi, analysis.com_columns(p.t_s, force)], axis=1)
        phi, y = phi.reshape(-1, 3, 8), y.reshape(-1, 3)
        span = np.diff(p.t_s)
        t_end = p.t_s[1:]
        w = 1 if window_s is None else max(1, int(round(window_s / replay.period_s)))
        m = (len(phi) // w) * w
        if m == 0:
            continue
        if window_s is not None:
            phi = phi[:m].reshape(-1, w, 3, 8).sum(axis=1)
            y = y[:m].reshape(-1, w, 3).sum(axis=1)
            span = span[:m].reshape(-1, w).sum(axis=1)
            t_end = t_end[:m].reshape(-1, w)[:, -1]
        z = phi
        if shift > 0:
            # The momentum increment L(ν_end) − L(ν_start) of each row, and the same s samples earlier.
            lmap = np.zeros((len(p), 3, 8))
            lmap[:, :, :6] = analysis._inertia_map(p.nu_rad_s)
            starts = np.arange(len(phi)) * w
            keep = starts >= shift
            starts = starts[keep]
            phi, y, span, t_end = phi[keep], y[keep], span[keep], t_end[keep]
            if not len(phi):
                continue
            z = phi - (lmap[starts + w] - lmap[starts]) + (lmap[starts + w - shift] - lmap[starts - shift])
        out.append((t_end, phi, y, span, z))
    return out


def offline_fit(replay: Replay, window_s: float | None = DEFAULT_WINDOW_S, instrument_shift: int = 0) -> OfflineFit:
    """The flight summary's batch fit (analysis.py) on the replay; ``window_s`` None: per interval.
    ``instrument_shift`` s > 0: the batch IV with the shifted instrument instead (the recommended
    estimator's form offline: θ = (Zᵀ A)⁻¹ Zᵀ b, no prior); its tensor is NaN (not fitted)."""
    parts = _piece_rows(replay, window_s, instrument_shift)
    nan3 = np.full(3, np.nan)
    if not parts:
        return OfflineFit("window" if window_s else "interval", window_s or replay.period_s, nan3,
                          np.full((3, 3), np.nan), math.nan, 0, np.zeros(0), np.zeros((0, 3)))
    t_end = np.concatenate([q[0] for q in parts])
    phi = np.concatenate([q[1] for q in parts])
    y = np.concatenate([q[2] for q in parts])
    span = np.concatenate([q[3] for q in parts])
    # Rows as mean torques (N·m): each divided by its span, so windows of unequal length weigh alike.
    # The CoM (rx, ry) is fitted with the inertia: a real vehicle's is never at the rotors' centre,
    # and its thrust-proportional torque would otherwise land in the moments (the recommended
    # estimator models it too).
    rows = phi / span[:, None, None]
    a_diag = np.concatenate([rows[:, :, :3], rows[:, :, 6:]], axis=2).reshape(-1, 5)
    a_full = rows.reshape(-1, 8)
    b = (y / span[:, None]).reshape(-1)
    if instrument_shift > 0:
        zr = np.concatenate([q[4] for q in parts]) / span[:, None, None]
        z_diag = np.concatenate([zr[:, :, :3], zr[:, :, 6:]], axis=2).reshape(-1, 5)
        gram = z_diag.T @ a_diag
        ok = np.linalg.cond(gram) < 1e12
        sol = np.linalg.solve(gram, z_diag.T @ b) if ok else np.full(5, np.nan)
        full = np.full(8, np.nan)
    else:
        try:
            sol, _, rank, _ = np.linalg.lstsq(a_diag, b, rcond=None)
        except np.linalg.LinAlgError:  # the SVD did not converge (values near the float range): no answer
            sol, rank = np.full(5, np.nan), 0
        if rank < 5:
            sol = np.full(5, np.nan)
        try:
            full, _, rank8, _ = np.linalg.lstsq(a_full, b, rcond=None)
        except np.linalg.LinAlgError:
            full, rank8 = np.full(8, np.nan), 0
        if rank8 < 8:
            full = np.full(8, np.nan)
    diag = sol[:3]
    ixx, iyy, izz, ixy, ixz, iyz = full[:6]
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    resid = (b - a_diag @ sol).reshape(-1, 3)
    form = ("window" if window_s else "interval") + (f"-iv-shift{instrument_shift}" if instrument_shift > 0 else "")
    return OfflineFit(form, window_s or replay.period_s, diag, tensor,
                      float(np.sqrt(np.mean(resid ** 2))), int(len(b)), t_end, resid, np.array([sol[3], sol[4], np.nan]))


@dataclass(frozen=True)
class Excitation:
    """The summary's identifiability diagnostics (analysis.py) over the replay: predicted std of
    each moment (%) with the assumed gyro noise, the information matrix's smallest eigenvalue and
    condition number, the axes above the limit; over time (cumulative) for the recording."""

    predicted_std_pct: np.ndarray
    min_eigenvalue: float
    condition_number: float
    not_excited: tuple[str, ...]
    t_s: np.ndarray = field(repr=False)
    std_over_time_pct: np.ndarray = field(repr=False)


def excitation(replay: Replay, nominal_kg_m2: np.ndarray) -> Excitation:
    """Information accumulated piece by piece (analysis._windowed_information's windows never
    span a hole), with analysis.py's noise, window and limit."""
    total = np.zeros((3, 3))
    ts, stds = [], []
    for p in replay.pieces:
        phi, _ = analysis.regressor(p.t_s, p.nu_rad_s, p.tau_nm)
        info = analysis._windowed_information(p.t_s, phi[:, :3], nominal_kg_m2, analysis.GYRO_NOISE_RAD_S,
                                              analysis.WINDOW_S)
        if not len(info):
            continue
        cumulative = info + total
        total = cumulative[-1]
        ts.append(np.minimum(p.t_s[0] + analysis.WINDOW_S * (np.arange(len(info)) + 1), p.t_s[-1]))
        stds.append(analysis._std_pct(cumulative))
    std = analysis._std_pct(total[None])[0]
    eig = np.linalg.eigvalsh(total)
    cond = float(eig[-1] / eig[0]) if eig[0] > 0 else math.inf
    not_excited = tuple(a for a, sd in zip(analysis.AXES, std) if not sd <= analysis.MAX_STD_PCT)
    return Excitation(std, float(eig[0]), cond, not_excited, np.concatenate(ts) if ts else np.zeros(0),
                      np.concatenate(stds) if stds else np.zeros((0, 3)))


# ---------------------------------------------------------------------------- the whole command
def _pct(a, ref) -> list[float | None]:
    return [None if r is None or v is None or not math.isfinite(v) else float((v - r) / r * 100.0)
            for v, r in zip(np.asarray(a, dtype=float), ref)]


def references(vehicle: LogVehicle) -> dict[str, dict[str, Any]]:
    """The published identifications of the vehicle that params.yaml gives (label → values, source)."""
    out = {}
    for key, label in REFERENCE_KEYS:
        if key in vehicle.references:
            out[label] = {"inertia_kg_m2": list(vehicle.references[key]), "source": vehicle.sources.get(key, "")}
    return out


def starting_estimate(vehicle: LogVehicle) -> tuple[float, float, float]:
    """Where the online estimators start: the literature inertia where params.yaml gives all three
    moments (for the Crazyflie Förster 2015, 60 % above the data-driven identification: a real test
    of convergence), else the model's."""
    for key in ("literature", "model"):
        ref = vehicle.references.get(key)
        if ref is not None and all(v is not None and v > 0 for v in ref):
            return tuple(float(v) for v in ref)  # type: ignore[return-value]
    raise IdentifyLogError(f"--vehicle {vehicle.name}: params.yaml gives no complete inertia to start from")


@dataclass
class Identification:
    """Everything identify-log computes (before it is written)."""

    replay: Replay
    scenario: Any
    tracks: list[Track]
    offline: OfflineFit
    offline_interval: OfflineFit
    excitation: Excitation
    summary: dict[str, Any]
    sim_vs_real: Any = None  # results.sim_vs_real.SimVsReal, or None when not run


def identified_set(summary: dict[str, Any]) -> tuple[np.ndarray, str]:
    """The identified inertia that sim-vs-real simulates: the recommended estimator's final
    estimate where it ran, else the windowed offline fit; and what it is."""
    rec = summary.get("recommended_estimator")
    if rec is not None:
        return np.array(summary["estimators"][rec]["final_kg_m2"], dtype=float), f"identify-log: {rec} final estimate"
    off = summary["offline_fit"]
    return (np.array([math.nan if v is None else v for v in off["inertia_kg_m2"]], dtype=float),
            f"identify-log: offline fit ({off['window_s'] * 1e3:g} ms windows)")


def sim_vs_real_block(replay: Replay, summary: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """(the comparison, the summary's ``sim_vs_real`` block): the vehicle's MuJoCo model with the
    identified inertia and with each published one predicting the logged rates
    (:mod:`quadadapt.results.sim_vs_real`)."""
    from quadadapt.results import sim_vs_real as svr
    from quadadapt.results.summary import strict_json

    refs = {k: (tuple(r["inertia_kg_m2"]), r["source"]) for k, r in summary["references"].items()}
    model = replay.vehicle.references.get("model")
    fill = model if model is not None and None not in model else starting_estimate(replay.vehicle)
    sets, skipped = svr.parameter_sets(identified_set(summary), refs, fill)
    try:
        result = svr.compare(replay, sets)
    except QuadadaptError as exc:  # a log the simulator cannot step at (its period over 10 ms, say)
        return None, {"not_run": str(exc)}
    block = strict_json(svr.summary_block(result, skipped))
    block.pop("undefined")
    return result, block


def identify(log: FlightLog, vehicle: LogVehicle, *, segment_s: tuple[float, float] = (-math.inf, math.inf),
             estimators: str | list[dict] | None = None, motor_tau_s: float | None = None,
             window_s: float = DEFAULT_WINDOW_S, segment_text: str | None = None,
             sim_vs_real: bool = True) -> Identification:
    """Replay ``log`` (its ``segment_s``) through the estimators and the offline fit; with
    ``sim_vs_real``, the rate prediction of the simulated vehicle against the log too."""
    replay = prepare(log, vehicle, segment_s, motor_tau_s, segment_text=segment_text)
    if not replay.pieces:
        raise IdentifyLogError(f"--segment {segment_text or segment_s}: no stretch of {3} or more samples without a hole")
    start = starting_estimate(vehicle)
    entries = estimators if isinstance(estimators, list) else estimator_entries(estimators, start)
    scenario, ests = build(entries, vehicle, start, replay.motor_tau_s)
    lagged = [getattr(s, "torque", "commanded") == "lagged" for s in scenario.estimators]
    tracks = replay_online(replay, ests, lagged)
    offline = offline_fit(replay, window_s)
    per_interval = offline_fit(replay, None)
    offline_iv = offline_fit(replay, window_s, instrument_shift=RECOMMENDED_SHIFT)
    exc = excitation(replay, np.array(start))
    summary = build_summary(replay, scenario, ests, tracks, offline, per_interval, exc, start, offline_iv)
    comparison = None
    if sim_vs_real:
        comparison, block = sim_vs_real_block(replay, summary)
        undefined = summary.pop("undefined")  # kept last, as strict_json writes it
        summary["sim_vs_real"] = block
        summary["undefined"] = undefined
    return Identification(replay, scenario, tracks, offline, per_interval, exc, summary, comparison)


def _settle(track: Track, target: np.ndarray) -> list[float | None]:
    out: list[float | None] = []
    for i in range(3):
        if not math.isfinite(target[i]) or target[i] == 0:
            out.append(None)
            continue
        err = (track.inertia_kg_m2[:, i] - target[i]) / target[i] * 100.0
        out.append(analysis.time_inside_band(track.t_s, err, SETTLE_BAND_PCT))
    return out


def _fit_entry(fit: OfflineFit, refs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    return {"form": fit.form, "window_s": fit.window_s, "inertia_kg_m2": [float(v) for v in fit.inertia_kg_m2],
            "tensor_kg_m2": [[float(v) for v in row] for row in fit.tensor_kg_m2], "residual_rms_nm": fit.residual_rms_nm,
            "rows": fit.rows, "vs_references_pct": {k: _pct(fit.inertia_kg_m2, r["inertia_kg_m2"]) for k, r in refs.items()},
            "com_m": [float(v) for v in fit.com_m]}


def build_summary(replay: Replay, scenario: Any, ests: list[Estimator], tracks: list[Track], offline: OfflineFit,
                  per_interval: OfflineFit, exc: Excitation, start: tuple[float, float, float],
                  offline_iv: OfflineFit | None = None) -> dict[str, Any]:
    """The summary.json of an identify-log run (strict JSON: NaN/inf as null, with reasons).
    ``offline_iv``: the recommended estimator's form offline (offline_fit's instrument_shift),
    reported beside the least-squares fits with each estimator's distance to it."""
    from quadadapt.results.summary import strict_json

    refs = references(replay.vehicle)
    spread = _pct(per_interval.inertia_kg_m2, offline.inertia_kg_m2)
    sensitive = [a for a, d in zip(analysis.AXES, spread) if d is None or abs(d) > FORM_SPREAD_MAX_PCT]
    not_identified = [a for a in analysis.AXES if a in exc.not_excited or a in sensitive]
    identified = [a for a in analysis.AXES if a not in not_identified]
    per_est: dict[str, Any] = {}
    for section, est, track in zip(scenario.estimators, ests, tracks):
        final = track.inertia_kg_m2[-1] if len(track.t_s) else np.full(3, np.nan)
        ci = est.ci95_kg_m2()
        entry: dict[str, Any] = {
            "type": section.type,
            "torque": getattr(section, "torque", "commanded"),
            "final_kg_m2": [float(v) for v in final],
            "ci95_kg_m2": None if ci is None else [float(c) for c in ci],
            "time_within_2pct_of_final_s": _settle(track, final),
            "time_within_2pct_of_offline_s": _settle(track, offline.inertia_kg_m2),
            "vs_offline_pct": _pct(final, offline.inertia_kg_m2),
            **({"vs_offline_iv_pct": _pct(final, offline_iv.inertia_kg_m2)} if offline_iv is not None else {}),
            "vs_references_pct": {k: _pct(final, r["inertia_kg_m2"]) for k, r in refs.items()},
        }
        inner = getattr(est, "inner", est)  # behind its guard
        com_fn = getattr(inner, "com_m", None)
        com = com_fn() if com_fn is not None else None
        if com is not None:
            entry["com_m"] = [float(v) for v in np.asarray(com, dtype=float).reshape(-1, 3)[0]]
        if getattr(inner, "cusum_threshold", None) is not None:  # the change test's alarms, s since the replay's start
            entry["alarms_s"] = [float(t) for t in inner.alarm_times_s()[0]]
        diag = est.diagnostics() if hasattr(est, "diagnostics") else {}
        if isinstance(diag, dict) and "regression_points" in diag:
            entry["regression_points"] = int(np.asarray(diag["regression_points"]).reshape(-1)[0])
        failed = getattr(est, "failed", None)
        if isinstance(failed, dict):
            entry["failed"] = dict(failed)
        per_est[section.name] = entry
    warnings = []
    for axis in exc.not_excited:
        i = analysis.AXES.index(axis)
        warnings.append(f"I{axis} is not identified by this segment: with {analysis.GYRO_NOISE_RAD_S} rad/s gyro noise it "
                        f"pins I{axis} down only to ±{exc.predicted_std_pct[i]:.3g} % (1σ; limit {analysis.MAX_STD_PCT} %)")
    for axis in sensitive:
        i = analysis.AXES.index(axis)
        d = spread[i]
        warnings.append(f"I{axis} is not identified by this segment: the offline fit moves by "
                        f"{'an undefined amount' if d is None else f'{d:+.3g} %'} between {offline.window_s * 1e3:g} ms windows and "
                        f"single intervals (limit ±{FORM_SPREAD_MAX_PCT:g} %): model and gyro errors, not noise, set it")
    if replay.gaps_s:
        warnings.append(f"{len(replay.gaps_s)} hole(s) in the log longer than {replay.max_gap_periods:g} periods split the "
                        "segment; nothing is interpolated across them")
    rec = replay.vehicle
    return strict_json({
        "kind": KIND,
        "log": replay.source,
        "vehicle": rec.name,
        "segment_s": list(replay.segment_s),
        "log_span_s": list(replay.log_span_s),
        "records": replay.records,
        "samples": replay.samples,
        "period_s": replay.period_s,
        "rate_hz": 1.0 / replay.period_s,
        "pieces": len(replay.pieces),
        "gaps_s": [list(g) for g in replay.gaps_s],
        "bridged_holes": replay.bridged,
        "max_gap_periods": replay.max_gap_periods,
        "rotor_columns": replay.rotor_kind,
        "motor_model": {"time_constant_s": replay.motor_tau_s, "thrust_curve_n": list(rec.thrust_curve_n),
                        "lag_on": "normalised command" if replay.rotor_kind == "command" else "none (thrusts/speeds as logged)",
                        "mixer_rows": [[float(v) for v in row] for row in rec.mixer_rows]},
        "starting_estimate_kg_m2": list(start),
        "recommended_estimator": RECOMMENDED if RECOMMENDED in per_est else None,
        "estimators": per_est,
        "offline_fit": _fit_entry(offline, refs),
        "offline_fit_per_interval": _fit_entry(per_interval, refs),
        **({"offline_fit_iv": {**_fit_entry(offline_iv, refs), "instrument_shift_periods": RECOMMENDED_SHIFT}}
           if offline_iv is not None else {}),
        "excitation": {
            "predicted_std_pct": [float(v) for v in exc.predicted_std_pct],
            "information_min_eigenvalue": exc.min_eigenvalue,
            "information_condition_number": exc.condition_number,
            "not_excited": list(exc.not_excited),
            "gyro_noise_rad_s": analysis.GYRO_NOISE_RAD_S,
            "window_s": analysis.WINDOW_S,
            "max_std_pct": analysis.MAX_STD_PCT,
        },
        "form_sensitivity": {"per_interval_vs_window_pct": spread, "max_pct": FORM_SPREAD_MAX_PCT, "sensitive": sensitive},
        "identified_axes": identified,
        "not_identified_axes": not_identified,
        "references": refs,
        "warnings": warnings,
    })


def write_run_folder(ident: Identification, out: str | Path) -> dict[str, Any]:
    """summary.json, signals.npz (the replayed signals and every estimate over time),
    estimators.yaml (the resolved sections) and recording.rrd, written atomically."""
    import yaml

    summary = dict(ident.summary)
    with building_folder(out, KIND) as tmp:
        cols = ident.replay.columns()
        for track in ident.tracks:
            cols[f"estimate/{track.name}/inertia_kg_m2"] = track.inertia_kg_m2
            cols[f"estimate/{track.name}/ci95_t_s"] = track.ci_t_s
            cols[f"estimate/{track.name}/ci95_kg_m2"] = track.ci95_kg_m2
        svr = ident.sim_vs_real
        if svr is not None:
            cols["sim_vs_real/start_t_s"] = svr.start_t_s
            cols["sim_vs_real/horizons_s"] = svr.horizons_s
            cols["sim_vs_real/logged_rad_s"] = svr.logged_rad_s
            for pred in svr.predictions:
                cols[f"sim_vs_real/{pred.name}/predicted_rad_s"] = pred.predicted_rad_s
        np.savez_compressed(tmp / SIGNALS, **cols)
        (tmp / ESTIMATORS).write_text(yaml.safe_dump({"estimators": to_plain(ident.scenario.estimators)}, sort_keys=False))
        write_recording(ident, tmp / RECORDING)
        summary["files"] = {"summary": SUMMARY, "signals": SIGNALS, "estimators": ESTIMATORS, "recording": RECORDING}
        (tmp / SUMMARY).write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    return summary


def _fmt(v: float | None, spec: str) -> str:
    if v is None or not math.isfinite(v):
        width = "".join(c for c in spec.split(".")[0] if c.isdigit())
        return "n/a".rjust(int(width)) if width else "n/a"
    return format(v, spec)


def _cell(v: float | None) -> str:
    """An inertia in the table's 11 columns; a negative one one digit shorter, so that its minus
    sign keeps a space from the column before."""
    return " " + _fmt(v, ">10.3e") if v is not None and v < 0 else _fmt(v, ">11.4e")


def format_table(summary: dict[str, Any]) -> str:
    """The short report identify-log prints."""
    refs = summary["references"]
    lines = [f"{summary['log']}: {summary['vehicle']}, {summary['segment_s'][0]:.3f}-{summary['segment_s'][1]:.3f} s, "
             f"{summary['samples']} samples at {summary['rate_hz']:.1f} Hz in {summary['pieces']} piece(s), motor lag "
             f"{summary['motor_model']['time_constant_s'] * 1e3:g} ms"]
    head = f"{'':<24}{'Ix kg·m²':>11}{'Iy':>11}{'Iz':>11}   vs offline %"
    head += "".join(f"   vs {k} %" for k in refs)
    lines.append(head)

    def row(label: str, values, vs_off, vs_refs) -> str:
        text = f"{label:<24}" + "".join(_cell(v) for v in values)
        text += "   " + "/".join(_fmt(v, "+.1f") for v in vs_off) if vs_off is not None else "   " + "-"
        for k in refs:
            text += "   " + "/".join(_fmt(v, "+.1f") for v in vs_refs[k])
        return text

    off = summary["offline_fit"]
    lines.append(row(f"offline ({off['window_s'] * 1e3:g} ms windows)", off["inertia_kg_m2"], None, off["vs_references_pct"]))
    per = summary["offline_fit_per_interval"]
    lines.append(row("offline (per interval)", per["inertia_kg_m2"], _pct(per["inertia_kg_m2"], off["inertia_kg_m2"]),
                     per["vs_references_pct"]))
    off_iv = summary.get("offline_fit_iv")
    if off_iv is not None:
        lines.append(row(f"offline IV ({off_iv['window_s'] * 1e3:g} ms)", off_iv["inertia_kg_m2"],
                         _pct(off_iv["inertia_kg_m2"], off["inertia_kg_m2"]), off_iv["vs_references_pct"]))
    for name, e in summary["estimators"].items():
        lines.append(row(name, e["final_kg_m2"], e["vs_offline_pct"], e["vs_references_pct"]))
    for k, r in refs.items():
        lines.append(f"{k:<24}" + "".join(_fmt(v, ">11.4e") for v in r["inertia_kg_m2"]))
    for name, e in summary["estimators"].items():
        if e.get("vs_offline_iv_pct") is not None and name == summary.get("recommended_estimator"):
            lines.append(f"{name} vs offline IV (the same form offline): "
                         + "/".join(_fmt(v, "+.2f") for v in e["vs_offline_iv_pct"]) + " %")
    for name, e in summary["estimators"].items():
        if e.get("alarms_s"):
            lines.append(f"{name}: the change test alarmed at " + ", ".join(f"{t:.2f}" for t in e["alarms_s"])
                         + " s of the replay; its estimate is that of the data since the last alarm")
    coms = [(f"offline ({off['window_s'] * 1e3:g} ms)", off.get("com_m"))]
    coms += [(name, e.get("com_m")) for name, e in summary["estimators"].items() if e.get("com_m") is not None]
    if any(c is not None for _, c in coms):
        lines.append("CoM (rx, ry) mm: " + "; ".join(f"{label} " + "/".join(_fmt(None if v is None else 1e3 * v, "+.2f")
                                                                            for v in c[:2]) for label, c in coms if c is not None))
    ex = summary["excitation"]
    lines.append("excitation: predicted std " + ", ".join(f"I{a} {_fmt(s, '.3g')} %" for a, s in zip(analysis.AXES, ex["predicted_std_pct"]))
                 + f" (identified below {ex['max_std_pct']:g} %)")
    if "sim_vs_real" in summary:
        from quadadapt.results.sim_vs_real import format_lines

        lines.extend(format_lines(summary["sim_vs_real"]))
    for w in summary["warnings"]:
        lines.append(f"warning: {w}")
    return "\n".join(lines)


def resolve_log(text: str, vehicle: LogVehicle) -> FlightLog:
    """``LOG``: a file (uSD, CSV, Parquet), or the name of a shipped Crazyflie segment
    (``log15_55_90``: quadadapt/data/crazyflie)."""
    path = Path(text)
    if not path.exists() and not path.suffix and len(path.parts) == 1:
        from quadadapt.data import crazyflie_segments, load_crazyflie_segment

        if text in crazyflie_segments():
            seg = load_crazyflie_segment(text)
            return FlightLog(f"{text} (shipped segment of {seg.source_log})", seg.time_s, seg.gyro_rad_s.astype(np.float64),
                             seg.motor_u, "command")
    return read_log(path, vehicle)


def command(args) -> int:
    """``quadadapt identify-log`` (arguments: quadadapt/cli.py)."""
    vehicle = load_vehicle(args.vehicle)
    segment = parse_segment(args.segment) if args.segment else (-math.inf, math.inf)
    out = Path(args.out) if args.out else Path("runs") / f"identify-log-{Path(args.log).stem}"
    check_folder_target(out, KIND)
    log = resolve_log(args.log, vehicle)
    ident = identify(log, vehicle, segment_s=segment, estimators=args.estimators, motor_tau_s=args.motor_tau_s,
                     segment_text=args.segment)
    summary = write_run_folder(ident, out)
    print(format_table(summary))
    print(f"run folder: {out}   (recording: {out / RECORDING}; open with: rerun {out / RECORDING})")
    return 0


# ---------------------------------------------------------------------------- the recording
SIM_VS_REAL_PLOT_HORIZON_S = 0.05  # the horizon the recording shows (its nearest)
SIM_VS_REAL_WINDOW_S = 1.0  # the Sim vs real plots show this much before the time cursor


def _sim_vs_real_plots(svr: Any, t: np.ndarray, gyro: np.ndarray) -> list:
    """Per axis: the logged gyro and, per parameter set, the rate it predicts one horizon
    (~50 ms) after each start, plotted at the time it predicts."""
    from quadadapt.results import style
    from quadadapt.results.recording import Plot, Series

    h = int(np.argmin(np.abs(svr.nominal_horizons_s - SIM_VS_REAL_PLOT_HORIZON_S)))
    at = svr.start_t_s + svr.horizons_s[h]
    plots = []
    for i, r in enumerate("pqr"):
        series = [Series(f"plots/sim_vs_real/{r}/logged", gyro[:, i], f"{r} logged gyro (rad/s)", style.NEUTRAL_RGB, True)]
        for k, pred in enumerate(svr.predictions):
            series.append(Series(f"plots/sim_vs_real/{r}/{pred.name}", pred.predicted_rad_s[:, h, i],
                                 f"{r} predicted {svr.horizons_s[h] * 1e3:.0f} ms ahead, {pred.name} (rad/s)",
                                 style.ESTIMATOR_RGB[k % len(style.ESTIMATOR_RGB)], t=at, dots=True))
        plots.append(Plot(f"plots/sim_vs_real/{r}", f"{r}: logged against the simulated vehicle's prediction "
                          f"{svr.horizons_s[h] * 1e3:.0f} ms ahead (rad/s)", series))
    return plots


def write_recording(ident: Identification, path: str | Path) -> Path:
    """The Rerun recording (``.rrd``, blueprint embedded) of an identify-log run: per axis each
    estimator's estimate over time (with its 95 % interval where it gives one) against the
    offline fit and the published references; the offline fit's residual torque per window; the
    replayed rates and torque; the excitation over time; sim against real (per axis the logged
    gyro and each parameter set's rate predicted 50 ms ahead, over the second before the time
    cursor); the summary as text. Written from
    columns (one ``send_columns`` per series), headless."""
    import rerun as rr
    import rerun.blueprint as rrb

    from quadadapt.results import style
    from quadadapt.results.recording import TIMELINE, Plot, Series, _log_series, recording_id, time_series_view

    path = Path(path)
    summary, cols = ident.summary, ident.replay.columns()
    t = cols["t_s"]
    labels = ("Ix", "Iy", "Iz")
    ref_rgb = (style.NEUTRAL_RGB, style.SHARED_TRUTH_RGB)
    inertia_plots = []
    for i, label in enumerate(labels):
        series = []
        for k, track in enumerate(ident.tracks):
            rgb = style.ESTIMATOR_RGB[k % len(style.ESTIMATOR_RGB)]
            series.append(Series(f"plots/inertia/{label}/{track.name}", track.inertia_kg_m2[:, i], f"{track.name} (kg·m²)", rgb))
            if np.isfinite(track.ci95_kg_m2[:, i]).any():
                for sign, word in ((1.0, "upper"), (-1.0, "lower")):
                    series.append(Series(f"plots/inertia/{label}/{track.name}_ci95_{word}",
                                         track.inertia_kg_m2[np.searchsorted(track.t_s, track.ci_t_s), i]
                                         + sign * track.ci95_kg_m2[:, i], f"{track.name} 95 % interval", rgb, True,
                                         t=track.ci_t_s, dots=True))
        series.append(Series(f"plots/inertia/{label}/offline", np.full(len(t), ident.offline.inertia_kg_m2[i]),
                             "offline fit (kg·m²)", style.EVENT_RGB, True))
        for k, (name, ref) in enumerate(summary["references"].items()):
            value = ref["inertia_kg_m2"][i]
            if value is not None:
                series.append(Series(f"plots/inertia/{label}/{name}", np.full(len(t), value), f"{name} (kg·m²)",
                                     ref_rgb[k % 2], True))
        inertia_plots.append(Plot(f"plots/inertia/{label}", f"{label}: estimates, offline fit and references (kg·m²)", series))
    off = ident.offline
    residual = Plot("plots/residual", f"Offline fit residual, mean torque per {off.window_s * 1e3:g} ms window (N·m)",
                    [Series(f"plots/residual/{a}", off.residual_nm[:, i], f"τ{a} residual (N·m)", style.AXIS_RGB[i],
                            t=off.residual_t_s) for i, a in enumerate(analysis.AXES)], off.residual_t_s)
    rates = Plot("plots/rates", "Body rates from the gyro (rad/s)",
                 [Series(f"plots/rates/{r}", cols["nu_rad_s"][:, i], f"{r} (rad/s)", style.AXIS_RGB[i]) for i, r in enumerate("pqr")])
    torque = Plot("plots/torque", "Rotor torque of the motor model (N·m)",
                  [Series(f"plots/torque/{a}", cols["tau_nm"][:, i], f"τ{a} (N·m)", style.AXIS_RGB[i])
                   for i, a in enumerate(analysis.AXES)])
    exc = ident.excitation
    ex_plot = Plot("plots/excitation", "Excitation: predicted std of each inertia (%, capped at 100)",
                   [Series(f"plots/excitation/{label}", np.minimum(exc.std_over_time_pct[:, i], 100.0), f"{label} predicted std (%)",
                           style.AXIS_RGB[i], t=exc.t_s) for i, label in enumerate(labels)]
                   + [Series("plots/excitation/limit", np.full(len(exc.t_s), analysis.MAX_STD_PCT), "identified below (%)",
                             style.NEUTRAL_RGB, True, t=exc.t_s)], exc.t_s)
    tabs = {"Estimates": inertia_plots + [residual], "Signals": [rates, torque, ex_plot]}
    if ident.sim_vs_real is not None and len(ident.sim_vs_real.start_t_s):
        tabs["Sim vs real"] = _sim_vs_real_plots(ident.sim_vs_real, t, cols["nu_rad_s"])

    def view(p: Plot) -> rrb.TimeSeriesView:
        if p.origin.startswith("plots/sim_vs_real"):
            # 50 ms predictions are legible only against a short stretch of the gyro: the
            # second before the time cursor, y range automatic.
            return rrb.TimeSeriesView(name=p.title, origin=p.origin, plot_legend=rrb.PlotLegend(
                corner=rrb.components.Corner2D.RightTop, visible=True), time_ranges=rrb.VisibleTimeRange(
                TIMELINE, start=rrb.TimeRangeBoundary.cursor_relative(seconds=-SIM_VS_REAL_WINDOW_S),
                end=rrb.TimeRangeBoundary.cursor_relative()))
        return time_series_view(p, p.t if p.t is not None else t, include_transient=True)

    bp = rrb.Blueprint(rrb.Tabs(*[rrb.Grid(*(view(p) for p in plots), name=name) for name, plots in tabs.items()],
                                rrb.TextDocumentView(name="Summary", origin="run/summary")), collapse_panels=True)
    rec = rr.RecordingStream("quadadapt", recording_id=recording_id(path.parent, json.dumps(summary, sort_keys=True)))
    rec.save(path, default_blueprint=bp)
    rec.send_recording_name(f"identify-log · {Path(summary['log']).name} · {summary['vehicle']}")
    times = rr.TimeColumn(TIMELINE, duration=t)
    for plots in tabs.values():
        for p in plots:
            for s in p.series:
                _log_series(rec, times, s)
    rec.log("run/summary", rr.TextDocument(f"```\n{format_table(summary)}\n```", media_type=rr.MediaType.MARKDOWN), static=True)
    rec.flush()
    rec.disconnect()
    return path


__all__ = ["IdentifyLogError", "LogInputError", "identify", "offline_fit", "excitation", "replay_online", "command"]
