"""``quadadapt bench``: what every shipped flight and the campaigns cost against plain MuJoCo.

Everything is measured as a ratio *within one round*, and the rounds interleave the
measurements, so that a change of machine load between them (2× swings on a shared machine)
moves numerator and denominator together. Per round and scenario:

(a) each requested path the flight can take (``Flight(scenario, path=...)``, timed around
    ``run()``; construction, i.e. model compile and filters, is not part of the loop's cost, and
    a few untimed control periods on each path come first, so that no round carries one-off
    costs such as compiled kernels loaded from numba's cache);
(b) the engine floor: ``mj_step`` on the run folder's own ``model.xml`` (the flight's compiled
    true vehicle at its end, written once per scenario with :func:`write_run_folder`), for the
    same physics steps, constant hover controls, one C call; with MuJoCo's profiler off, as the
    flights step (:mod:`quadadapt.plant.engine`), and once more with it on as the bindings ship
    it (the *stock* floor: what plain Python stepping of the same model costs).

A path a flight cannot take is *refused*, with the reason the flight gives
(``compiled.Unavailable``) in plain words: it is neither skipped silently nor flown on another
path. Nothing here knows which scenario flies on which path; it asks the flight.

Reported per flown path: the median of the wall-time ratio to the floor over the rounds with its
spread (min–max), the CPU-time ratio (``thread_time``: this thread only), milliseconds of wall
time per simulated second (and the floor's), control updates per second.

Campaigns, against ``mujoco.batch`` alone stepping the same flights for the same steps:
``--benchmark`` runs the benchmark campaign end to end as ``quadadapt benchmark --quick`` does
(suite, flying, scores, files, figures, report, into a temporary folder); ``--sweep`` flies a cut
of a sweep as batches on each path and end to end as ``quadadapt sweep`` does (CPU time there is
``process_time``: the batch's threads included).

Layout of the JSON report (``--json``): ``results`` (one entry per scenario, its ``paths`` flown
and ``refused`` {path: reason}), ``benchmark`` and ``sweep`` (when asked for), and ``table``: the
printed table as rows {``scenario``, ``path``, ``ms_per_sim_s``, ``floor_ms_per_sim_s``,
``ratio``, ``ratio_flying``, ``ratio_stock``, ``ratio_cpu``, ``updates_per_s``, ``refused``, ``note``} (numbers None on a refused row).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterable

import mujoco
import mujoco.batch
import numpy as np

from quadadapt.config import Scenario
from quadadapt.config.build import build_vehicle
from quadadapt.plant.engine import profiler_off
from quadadapt.results.outputs import write_text_atomic
from quadadapt.results.run_folder import MODEL, write_run_folder
from quadadapt.results.scores import finite_or_none
from quadadapt.sim import compiled
from quadadapt.sim.compiled.many import ENGINE_WALL_S
from quadadapt.sim.flight import Flight

PATHS = ("python", "compiled")
DEFAULT_DURATION_S = 2.0
"""Seconds of flight per scenario when ``--duration`` is not given: every shipped scenario on
both paths, 3 rounds, takes 1-2 minutes on the 2-core development machine (measured: 63 s of
CPU time; 3.5 minutes of wall time while five other jobs shared the cores)."""
COMMAND = "command"  # the path column of a campaign measured end to end (it flies as the command does)


def _timed(fn: Callable[[], Any], cpu: Callable[[], float] = time.thread_time) -> tuple[float, float, Any]:
    """(wall s, CPU s, result) of fn()."""
    c0, w0 = cpu(), time.perf_counter()
    out = fn()
    return time.perf_counter() - w0, cpu() - c0, out


def _spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def parse_paths(text: str) -> tuple[str, ...]:
    """``python,compiled`` (or ``both``) as a tuple of known paths in the order given; raises
    ValueError naming what is not a path."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    if names == ["both"]:
        return PATHS
    unknown = [p for p in names if p not in PATHS]
    if unknown or not names:
        raise ValueError(f"expected a comma-separated list of {', '.join(PATHS)}, got {text!r}")
    return tuple(dict.fromkeys(names))


def planned_steps(scenario: Scenario) -> tuple[int, int]:
    """(physics steps, control updates) of ``scenario`` flown to its duration."""
    updates = int(round(scenario.simulation.duration_s / scenario.control_dt_s))
    return updates * scenario.steps_per_control, updates


def _with_duration(scenario: Scenario, duration_s: float | None) -> tuple[Scenario, str | None]:
    """The scenario cut to ``duration_s`` (None: as it is), and a note when events at or after
    the cut had to be left out (a flight holds only events inside it)."""
    if duration_s is None:
        return scenario, None
    kept = tuple(e for e in scenario.events if e.t_s < duration_s)
    note = None
    if len(kept) < len(scenario.events):
        dropped = sorted({f"{e.t_s:g}" for e in scenario.events if e.t_s >= duration_s}, key=float)
        note = f"its events at {', '.join(dropped)} s are left out of the {duration_s:g} s flight"
    simulation = dataclasses.replace(scenario.simulation, duration_s=duration_s)
    return dataclasses.replace(scenario, simulation=simulation, events=kept), note


# What the compiled path's reasons name (quadadapt.sim.compiled.single.unsupported) for a flight's
# realism stages; which of them the scenario has is read from the scenario.
_REALISM_STAGES = {"io", "sensors", "wind", "events", "disturbances"}
_PLURAL = ("shadow ", "robust ", "log ")


def _realism_parts(scenario: Scenario) -> list[str]:
    parts = []
    if getattr(scenario.sensors, "type", "identity") != "identity":
        parts.append("sensors")
    if scenario.actuation.delay_periods > 0:
        parts.append("actuation delay")
    if not scenario.wind.calm:
        parts.append("wind")
    if scenario.events:
        parts.append("events")
    return parts


def plain_reason(reason: str, scenario: Scenario | None = None) -> str:
    """``compiled.Unavailable``'s text as a reader would say it: ``unsupported configuration: io``
    becomes ``realism (sensors) is not compiled yet``, naming the scenario's realism stages where
    the reason names only their bundle. Only what the flight names is said: a reason naming one
    thing is not widened to others the scenario has (the next one may compile them)."""
    prefix = "unsupported configuration: "
    if not reason.startswith(prefix):
        return reason
    what = reason[len(prefix):]
    if what in _REALISM_STAGES:
        realism = _realism_parts(scenario) if scenario is not None else []
        what = f"realism ({', '.join(realism or [what])})"
    plural = what.startswith(_PLURAL)
    return f"{what} {'are' if plural else 'is'} not compiled yet"


def refusal(scenario: Scenario, path: str) -> str | None:
    """Why a flight of ``scenario`` cannot take ``path`` (in plain words), or None when it can:
    the flight's own choice (:meth:`Flight.choose_path`), asked before anything is timed."""
    try:
        took = Flight(scenario, path=path).choose_path()
    except compiled.Unavailable as exc:
        return plain_reason(str(exc), scenario)
    return None if took == path else f"the flight takes the {took} path when asked for {path}"


def compiled_problem(scenario: Scenario) -> str | None:
    """Why the compiled path cannot fly ``scenario`` (in plain words), or None when it can."""
    return refusal(scenario, "compiled")


def floor_model(result: Any, folder: Path) -> tuple[mujoco.MjModel, float]:
    """The run folder's own model (``model.xml`` of ``result`` written into ``folder`` as a run
    folder) and the seconds writing the folder took."""
    wall = _timed(lambda: write_run_folder(result, folder))[0]
    return mujoco.MjModel.from_xml_path(str(folder / MODEL)), wall


def engine_floor(model: mujoco.MjModel, physics_steps: int, stock: bool = False) -> tuple[float, float]:
    """(wall s, CPU s) of ``physics_steps`` of ``mj_step`` on ``model`` from its ``hover``
    keyframe (hover thrust held), one C call; with MuJoCo's profiler off as the flights step
    (plant/engine.py), or ``stock``: as the bindings leave it (on), as plain Python stepping gets it."""
    data = mujoco.MjData(model)
    try:
        mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    except KeyError:  # a model without the keyframe: at rest, zero controls (same step cost)
        pass
    with contextlib.nullcontext() if stock else profiler_off():
        wall, cpu, _ = _timed(lambda: mujoco.mj_step(model, data, nstep=physics_steps))
    return wall, cpu


def engine_floor_flying(model: mujoco.MjModel, result: Any) -> float:
    """Wall s of the flight's physics steps on ``model``, stepped from the flight's own states:
    at each log row its position, attitude, velocities, rotor states and commands are set (not
    timed), then the steps up to the next row run in one ``mj_step`` call (timed). MuJoCo steps a
    body at rest faster than a flying one (measured: 5.2 against 5.8 µs a step on the Table 1
    model, profiler and collisions off), so :func:`engine_floor` from the hover keyframe is the cheaper
    floor; this one is the engine's cost on the states the flight flew."""
    log, sc, v = result.log, result.scenario, result.vehicle
    need = ("pos_m", "quat_wxyz", "vel_m_s", "nu_rad_s", "rotor_thrust_n")
    if any(k not in log for k in need) or not len(log["t_s"]):
        return math.nan
    cmd = log.get("thrust_applied_n", log.get("thrust_cmd_n", log["rotor_thrust_n"]))
    data = mujoco.MjData(model)
    q0, v0, rotors = v.qpos_adr, v.qvel_adr, np.asarray(v.rotor_ids)
    acts = None if v.rotor_act_adr is None else np.asarray(v.rotor_act_adr)
    per_row = sc.steps_per_control * sc.controls_per_log
    left, wall = result.physics_steps, 0.0
    with profiler_off():  # as the flights step (plant/engine.py)
        for k in range(len(log["t_s"])):
            if left <= 0:
                break
            data.qpos[q0:q0 + 3], data.qpos[q0 + 3:q0 + 7] = log["pos_m"][k], log["quat_wxyz"][k]
            data.qvel[v0:v0 + 3], data.qvel[v0 + 3:v0 + 6] = log["vel_m_s"][k], log["nu_rad_s"][k]
            if acts is not None:
                data.act[acts] = log["rotor_thrust_n"][k]
            data.ctrl[rotors] = cmd[k]
            n = min(per_row, left)
            w0 = time.perf_counter()
            mujoco.mj_step(model, data, nstep=n)
            wall += time.perf_counter() - w0
            left -= n
    return wall


WARM_UP_PERIODS = 5


def warm_up(scenario: Scenario, path: str) -> None:
    """Fly ``scenario`` for a few control periods on ``path``, untimed, so that the first timed
    round does not carry one-off costs (compiled kernels loaded from the cache, first imports)."""
    short, _ = _with_duration(scenario, min(scenario.simulation.duration_s, WARM_UP_PERIODS * scenario.control_dt_s))
    try:
        Flight(short, path=path).run()
    except compiled.Unavailable:  # the cut flight chose otherwise (fewer stages): nothing to warm
        pass


def bench_scenario(scenario: Scenario, duration_s: float | None = DEFAULT_DURATION_S, rounds: int = 3,
                   paths: Iterable[str] = PATHS) -> dict[str, Any]:
    """One scenario's ratios to the engine floor on each of ``paths`` it can fly (``duration_s``:
    s of flight, None: its own); ``refused`` names each path it cannot take and why, ``notes``
    what was measured differently."""
    scenario, cut_note = _with_duration(scenario, duration_s)
    notes = [cut_note] if cut_note else []
    requested = list(dict.fromkeys(paths))
    refused = {p: why for p in requested if (why := refusal(scenario, p)) is not None}
    flown = [p for p in requested if p not in refused]
    samples: dict[str, dict[str, list[float]]] = {p: {"wall": [], "cpu": [], "wall_s": [], "cpu_s": [], "wall_flying": [],
                                                      "wall_stock": []}
                                                  for p in flown}
    floor_wall: list[float] = []
    floor_flying: list[float] = []
    floor_cpu: list[float] = []
    floor_stock: list[float] = []
    result = None
    model = None
    write_s = None
    for p in flown:
        warm_up(scenario, p)
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds if flown else 0):
            round_times = {}
            for p in flown:
                flight = Flight(scenario, path=p)
                wall, cpu, result = _timed(flight.run)
                if flight.path != p:
                    raise RuntimeError(f"bench: asked for the {p} path, the flight took {flight.path}")
                round_times[p] = (wall, cpu)
            if model is None:
                model, write_s = floor_model(result, Path(tmp) / "run")
            fw, fc = engine_floor(model, result.physics_steps)
            fw = max(fw, 1e-9)  # a flight that stopped at its first step: a finite ratio all the same
            ff = max(engine_floor_flying(model, result), 1e-9)
            floor_stock.append(engine_floor(model, result.physics_steps, stock=True)[0])
            floor_wall.append(fw)
            floor_cpu.append(fc)
            floor_flying.append(ff)
            for p, (wall, cpu) in round_times.items():
                samples[p]["wall"].append(wall / fw)
                samples[p]["wall_flying"].append(wall / ff)
                samples[p]["wall_stock"].append(wall / max(floor_stock[-1], 1e-9))
                samples[p]["cpu"].append(cpu / max(fc, 1e-9))
                samples[p]["wall_s"].append(wall)
                samples[p]["cpu_s"].append(cpu)
    row: dict[str, Any] = {
        "scenario": scenario.name, "integrator": scenario.simulation.integrator,
        "timestep_s": scenario.simulation.timestep_s, "control_rate_hz": scenario.simulation.control_rate_hz,
        "rounds": rounds, "paths": flown, "refused": refused, "notes": notes,
    }
    if result is None:
        return row
    sim_s = max(result.sim_time_s, 1e-12)
    row.update({
        "sim_time_s": result.sim_time_s, "physics_steps": result.physics_steps,
        "control_updates": result.control_updates, "floor_model": MODEL,
        "engine_floor_wall_s": _spread(floor_wall), "engine_floor_cpu_s": _spread(floor_cpu),
        "engine_us_per_step": 1e6 * statistics.median(floor_wall) / max(result.physics_steps, 1),
        "floor_ms_per_sim_s": 1e3 * statistics.median(floor_wall) / sim_s,
        "engine_floor_flying_wall_s": _spread(floor_flying),
        "floor_flying_ms_per_sim_s": 1e3 * statistics.median(floor_flying) / sim_s,
        "engine_floor_stock_wall_s": _spread(floor_stock),
        "floor_stock_ms_per_sim_s": 1e3 * statistics.median(floor_stock) / sim_s,
        "write_run_folder_s": write_s,
    })
    for p in flown:
        s = samples[p]
        wall = statistics.median(s["wall_s"])
        row[p] = {
            "ratio_wall": _spread(s["wall"]), "ratio_cpu": _spread(s["cpu"]),
            "ratio_wall_flying": _spread(s["wall_flying"]), "ratio_wall_stock": _spread(s["wall_stock"]),
            "wall_s": _spread(s["wall_s"]), "cpu_s": _spread(s["cpu_s"]),
            "ms_per_sim_s": 1e3 * wall / sim_s,
            "updates_per_s": result.control_updates / wall,
            "real_time_factor": result.sim_time_s / wall,
            "us_per_control_update": 1e6 * wall / max(result.control_updates, 1),
        }
    return row


def _engine_batches(scenarios: list[Scenario], groups: list[list[int]], threads: int) -> list[tuple[Any, int]]:
    """One ``mujoco.batch.Batch`` per group of flights (the group's first model, hover thrust),
    with the steps its flights take: the engine alone on the campaign's steps."""
    out = []
    for ids in groups:
        vehicle = build_vehicle(scenarios[ids[0]])
        batch = mujoco.batch.Batch(vehicle.model, len(ids), threads)
        batch.bind("ctrl")[:, vehicle.rotor_ids] = vehicle.nominal.hover_thrust_per_rotor_n
        batch.bind("qpos")[:, 2] = 1.0
        batch.bind("qpos")[:, 3] = 1.0
        out.append((batch, max(planned_steps(scenarios[i])[0] for i in ids)))
    return out


def _engine_alone(scenarios: list[Scenario], groups: list[list[int]], threads: int) -> tuple[float, float]:
    """(wall s, CPU s) of the engine alone stepping every group (construction not timed)."""
    wall = cpu = 0.0
    for batch, steps in _engine_batches(scenarios, groups, threads):
        with profiler_off():  # as the campaign's flights step
            w, c, _ = _timed(lambda: batch.step(nstep=steps), time.process_time)
        wall, cpu = wall + w, cpu + c
    return wall, cpu


def _campaign_numbers(scenarios: list[Scenario], walls: list[float], cpus: list[float], engine_walls: list[float],
                      engine_cpus: list[float], stepping: list[float] | None = None) -> dict[str, Any]:
    """The ratios of a campaign's times to the engine's, round by round, and its rates;
    ``stepping``: per round, the wall s the campaign itself spent in ``mujoco.batch.step``."""
    steps = [planned_steps(s) for s in scenarios]
    sim_s = sum(s.simulation.duration_s for s in scenarios)
    wall, engine = statistics.median(walls), statistics.median(engine_walls)
    return {
        "physics_steps": sum(p for p, _ in steps), "control_updates": sum(u for _, u in steps), "sim_time_s": sim_s,
        "wall_s": _spread(walls), "cpu_s": _spread(cpus), "engine_wall_s": _spread(engine_walls),
        "ratio_wall": _spread([w / e for w, e in zip(walls, engine_walls)]),
        "ratio_cpu": _spread([c / max(e, 1e-9) for c, e in zip(cpus, engine_cpus)]),
        "fraction_of_engine": _spread([e / w for w, e in zip(walls, engine_walls)]),
        # The engine as the flights fly it (moving bodies step slower than the floor's at rest).
        "fraction_stepping": _spread([s / w for w, s in zip(walls, stepping)]) if stepping else None,
        "ms_per_sim_s": 1e3 * wall / sim_s, "floor_ms_per_sim_s": 1e3 * engine / sim_s,
        "updates_per_s": sum(u for _, u in steps) / wall,
    }


def bench_benchmark(rounds: int, suite_name: str | None = None) -> dict[str, Any]:
    """The benchmark campaign end to end as ``quadadapt benchmark --quick`` runs it (the suite
    loaded, flown, scored, written with its figures and report, into a temporary folder),
    interleaved with ``mujoco.batch`` alone on the same chunks and steps, on the suite's threads."""
    from quadadapt.campaign.benchmark import chunks, load_suite, run_benchmark
    from quadadapt.config import parse_scenario

    suite = load_suite(suite_name, quick=True)
    scenarios = [parse_scenario(f["raw"], source=f["name"]) for f in suite.flights]
    groups = chunks(suite)
    threads = suite.file.threads
    walls, cpus, engine_walls, engine_cpus, stepping = [], [], [], [], []
    board: dict[str, Any] = {}
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            def campaign() -> dict[str, Any]:
                return run_benchmark(load_suite(suite_name, quick=True), Path(tmp) / "benchmark", progress=False)

            e0 = ENGINE_WALL_S[0]
            wall, cpu, board = _timed(campaign, time.process_time)
            stepping.append(ENGINE_WALL_S[0] - e0)
        ew, ec = _engine_alone(scenarios, groups, threads)
        walls.append(wall)
        cpus.append(cpu)
        engine_walls.append(ew)
        engine_cpus.append(ec)
    run = board.get("run", {})
    stages = {k[: -len("_wall_time_s")]: run[k] for k in ("flying_wall_time_s", "scoring_wall_time_s", "writing_wall_time_s",
                                                            "figures_wall_time_s", "report_wall_time_s") if k in run}
    return {"suite": suite.name, "quick": True, "flights": len(suite.flights), "chunks": len(groups), "threads": threads,
            "rounds": rounds, **_campaign_numbers(scenarios, walls, cpus, engine_walls, engine_cpus, stepping),
            "stages_wall_s": stages, "notes": list(run.get("notes", []))}


def bench_sweep(path: str | Path, flights: int | None, duration_s: float | None, rounds: int,
                paths: Iterable[str], threads: int | None = None) -> dict[str, Any]:
    """A cut of a sweep's flights (the first ``flights``, default its chunk size; ``duration_s``
    s each): as one ``mujoco.batch`` on each path it can take, and end to end as ``quadadapt
    sweep`` runs it (chunks, summaries, files), interleaved with the engine alone on the same
    flights and steps; ``threads``: the batches' threads (default: the sweep's)."""
    from quadadapt.campaign.sweep import Sweep, run_sweep
    from quadadapt.config.schema import to_plain
    from quadadapt.sim.batch import BatchFlight

    sweep = Sweep(path)
    count = min(len(sweep.scenarios), flights if flights is not None else sweep.chunk_size)
    cut = [_with_duration(s, duration_s) for s in sweep.scenarios[:count]]
    scenarios = [s for s, _ in cut]
    notes = list(dict.fromkeys(n for _, n in cut if n))
    threads = threads if threads is not None else sweep.threads
    # The whole-process run: the same sweep cut to these flights and threads.
    sweep.flights, sweep.scenarios, sweep.parameters = [to_plain(s) for s in scenarios], scenarios, sweep.parameters[:count]
    sweep.threads = threads
    requested = list(dict.fromkeys(paths))
    refused: dict[str, str] = {}
    one_batch = [list(range(count))]
    samples: dict[str, dict[str, list[float]]] = {p: {"wall": [], "cpu": [], "frac_wall": [], "frac_cpu": [], "stepping": []}
                                                  for p in [*requested, COMMAND]}
    engine_rates, engine_walls, engine_cpus = [], [], []
    control_path = None
    for _ in range(rounds):
        times = {}
        for p in [q for q in requested if q not in refused]:
            bf = BatchFlight(scenarios, nthread=threads, path=p)
            e0 = ENGINE_WALL_S[0]
            try:
                wall, cpu, results = _timed(bf.run, time.process_time)
            except compiled.Unavailable as exc:  # the batch's own choice: refused, not flown elsewhere
                refused[p] = plain_reason(str(exc), scenarios[0])
                continue
            times[p] = (wall, cpu, sum(r.physics_steps for r in results), ENGINE_WALL_S[0] - e0)
        with tempfile.TemporaryDirectory() as tmp:
            e0 = ENGINE_WALL_S[0]
            wall, cpu, info = _timed(lambda: run_sweep(sweep, Path(tmp) / "sweep", progress=False, measure_engine=False),
                                     time.process_time)
        control_path = info.get("control_path")
        times[COMMAND] = (wall, cpu, info["physics_steps"], ENGINE_WALL_S[0] - e0)  # 0: flown in other processes
        ew, ec = _engine_alone(scenarios, one_batch, threads)
        total = count * planned_steps(scenarios[0])[0]
        engine_rates.append(total / ew)
        engine_walls.append(ew)
        engine_cpus.append(ec)
        for p, (wall, cpu, done, stepping) in times.items():
            s = samples[p]
            s["wall"].append(wall)
            s["cpu"].append(cpu)
            s["stepping"].append(stepping)
            # Fraction of the engine's throughput: (sim-steps/s flown) / (sim-steps/s of the engine).
            s["frac_wall"].append((done / wall) / (total / ew))
            s["frac_cpu"].append((done / max(cpu, 1e-9)) / (total / max(ec, 1e-9)))
    flown = [p for p in requested if p not in refused]
    out: dict[str, Any] = {"sweep": sweep.name, "flights": count, "threads": threads, "rounds": rounds,
                           "physics_steps_per_flight": planned_steps(scenarios[0])[0],
                           "engine_sim_steps_per_s": _spread(engine_rates), "paths": flown, "refused": refused,
                           "command_control_path": control_path, "notes": notes}
    for p in [*flown, COMMAND]:
        s = samples[p]  # a path is refused in the first round or flown in every round
        out[p] = {"fraction_wall": _spread(s["frac_wall"]), "fraction_cpu": _spread(s["frac_cpu"]),
                  **_campaign_numbers(scenarios, s["wall"], s["cpu"], engine_walls, engine_cpus,
                                      s["stepping"] if all(x > 0 for x in s["stepping"]) else None)}
    return out


def _bar(items: list) -> Any:
    """Progress over the scenarios benched (percentage, ETA), on stderr and only on a terminal."""
    import sys

    from tqdm import tqdm

    return tqdm(items, desc="bench", unit="scenario", leave=False, file=sys.stderr, disable=not sys.stderr.isatty())


def _refused_row(scenario: str, path: str, why: str | None) -> dict[str, Any]:
    """A table row with no numbers: the path refused (``why``) or not measured."""
    return {"scenario": scenario, "path": path, "ms_per_sim_s": None, "floor_ms_per_sim_s": None, "ratio": None,
            "ratio_flying": None, "ratio_stock": None, "ratio_cpu": None, "updates_per_s": None, "refused": why,
            "note": None}


def _table(report: dict[str, Any]) -> list[dict[str, Any]]:
    """The printed table as rows: every scenario on every requested path (refused ones with
    their reason), then the campaigns."""
    rows = []
    for r in report["results"]:
        for p in report["paths"]:
            if p in r["refused"] or p not in r:
                rows.append(_refused_row(r["scenario"], p, r["refused"].get(p, "not measured")))
                continue
            x = r[p]
            rows.append({"scenario": r["scenario"], "path": p, "ms_per_sim_s": x["ms_per_sim_s"],
                         "floor_ms_per_sim_s": r["floor_ms_per_sim_s"], "ratio": x["ratio_wall"],
                         "ratio_flying": x.get("ratio_wall_flying"), "ratio_stock": x.get("ratio_wall_stock"),
                         "ratio_cpu": x["ratio_cpu"],
                         "updates_per_s": x["updates_per_s"], "refused": None, "note": None})
    campaigns = []
    if "benchmark" in report:
        b = report["benchmark"]
        campaigns.append((f"benchmark {b['suite']} --quick ({b['flights']} flights)", COMMAND, b, None,
                          ", ".join(f"{k} {v:.1f} s" for k, v in b["stages_wall_s"].items())))
    if "sweep" in report:
        s = report["sweep"]
        label = f"sweep {s['sweep']} ({s['flights']} flights, {s['threads']} thread{'s' if s['threads'] > 1 else ''})"
        for p in [*report["paths"], COMMAND]:
            note = f"flown on the {s['command_control_path']} path" if p == COMMAND and s.get("command_control_path") else None
            campaigns.append((label, p, s.get(p), s["refused"].get(p, "not measured" if p not in s else None), note))
    for label, p, x, why, note in campaigns:
        if x is None or why is not None:
            rows.append(_refused_row(label, p, why))
            continue
        share = f"{100 * x['fraction_of_engine']['median']:.0f} % of the engine"
        if x.get("fraction_stepping"):
            share += f" (at rest); {100 * x['fraction_stepping']['median']:.0f} % of the wall in mujoco.batch.step"
        rows.append({"scenario": label, "path": p, "ms_per_sim_s": x["ms_per_sim_s"],
                     "floor_ms_per_sim_s": x["floor_ms_per_sim_s"], "ratio": x["ratio_wall"], "ratio_flying": None,
                     "ratio_stock": None, "ratio_cpu": x["ratio_cpu"], "updates_per_s": x["updates_per_s"], "refused": None,
                     "note": f"{share}; {note}" if note else share})
    return rows


def run_bench(scenarios: list[Scenario], duration_s: float | None = DEFAULT_DURATION_S, rounds: int = 3,
              paths: Iterable[str] = PATHS, sweep: str | None = None, flights: int | None = None,
              sweep_duration_s: float | None = None, benchmark: bool = False,
              sweep_threads: int | None = None) -> dict[str, Any]:
    """The whole report of ``quadadapt bench``: ``scenarios`` on each of ``paths``, then the
    benchmark campaign (``benchmark``) and a cut of ``sweep`` when asked for."""
    paths = list(dict.fromkeys(paths))
    report: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version(),
                    "mujoco": mujoco.__version__, "numpy": np.__version__},
        "paths": paths, "rounds": rounds, "duration_s": duration_s,
        "results": [bench_scenario(s, duration_s, rounds, paths) for s in _bar(scenarios)],
    }
    if benchmark:
        report["benchmark"] = bench_benchmark(rounds)
    if sweep is not None:
        report["sweep"] = bench_sweep(sweep, flights, sweep_duration_s, rounds, paths, sweep_threads)
    report["table"] = _table(report)
    return report


def _r(spread: dict[str, float] | None, digits: int = 2) -> str:
    if spread is None:
        return "-"
    return f"{spread['median']:.{digits}f} [{spread['min']:.{digits}f}-{spread['max']:.{digits}f}]"


def _num(value: float | None, spec: str) -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


def format_bench(report: dict[str, Any]) -> str:
    """The report as the table ``quadadapt bench`` prints: a row per scenario and path (a
    refused path with its reason), then the campaigns; a note line per scenario that was
    measured differently."""
    lines = []
    for r in report["results"]:
        lines += [f"note: {r['scenario']}: {n}" for n in r.get("notes", [])]
    for part in ("benchmark", "sweep"):
        if part in report:
            name = report[part].get("suite", report[part].get("sweep"))
            lines += [f"note: {part} {name}: {n}" for n in report[part].get("notes", [])]
    lines.append(f"ratio to the floor: the engine alone on the same steps (mj_step on the run folder's model.xml from "
                 f"hover at rest, constant controls; campaigns: mujoco.batch), median [min-max] of "
                 f"{report.get('rounds', '?')} interleaved round(s), wall and CPU time; vs flying: wall ratio to the "
                 "same steps stepped from the flight's own logged states (a moving body costs the engine more than one "
                 "at rest); floors and flights step with MuJoCo's profiler off; vs stock: wall ratio to the at-rest floor "
                 "with the profiler on, as the bindings ship it (plain Python stepping); ms/sim-s: wall ms per simulated "
                 "second (floor: the engine's)")
    rows = report.get("table") or _table(report)
    w = max([10] + [len(r["scenario"]) + 2 for r in rows])
    lines.append(f"{'scenario':<{w}}{'path':<10}{'ms/sim-s':>10}{'floor':>9}{'wall ratio':>22}{'vs flying':>11}"
                 f"{'vs stock':>10}{'CPU ratio':>22}{'updates/s':>11}  note")
    for r in rows:
        if r["refused"] is not None:
            lines.append(f"{r['scenario']:<{w}}{r['path']:<10}{'-':>10}{'-':>9}{'-':>22}{'-':>11}{'-':>10}{'-':>22}{'-':>11}  "
                         f"refused: {r['refused']}")
            continue
        tail = f"  {r['note']}" if r["note"] else ""
        lines.append(f"{r['scenario']:<{w}}{r['path']:<10}{_num(r['ms_per_sim_s'], '.1f'):>10}"
                     f"{_num(r['floor_ms_per_sim_s'], '.1f'):>9}{_r(r['ratio']):>22}"
                     f"{_num((r.get('ratio_flying') or {}).get('median'), '.2f'):>11}"
                     f"{_num((r.get('ratio_stock') or {}).get('median'), '.2f'):>10}{_r(r['ratio_cpu']):>22}"
                     f"{_num(r['updates_per_s'], ',.0f'):>11}{tail}".rstrip())
    return "\n".join(lines)


def write_bench(report: dict[str, Any], path: str | Path) -> None:
    """Write the report as strict JSON (a non-finite number as null), atomically (the old file
    or the whole new one)."""
    write_text_atomic(path, json.dumps(finite_or_none(report), indent=2, allow_nan=False) + "\n")
