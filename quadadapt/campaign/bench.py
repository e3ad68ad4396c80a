"""``quadadapt bench``: what the closed loop costs against plain MuJoCo stepping.

Everything is measured as a ratio *within one round*, and the rounds interleave the
measurements, so that a change of machine load between them (2× swings on a shared machine)
moves numerator and denominator together. Per round and scenario:

(a) the engine floor: ``mj_step`` on the same compiled model, same physics steps, constant
    controls, one C call; (b) the flight on the Python path (controller in a Python
    ``mjcb_control``); (c) the flight on the compiled path (the C controller in ``mjcb_control``).

Reported: the median of (b)/(a) and (c)/(a) over the rounds with their spread (min–max), wall
time (``perf_counter``) and CPU time (``thread_time``: this thread only) side by side, and once
per scenario the cost of writing its run folder. ``--sweep`` does the same for a chunk of a
sweep on ``mujoco.batch``: the engine alone (one ``Batch.step`` call, same flights, same steps)
interleaved with the batch on each path, reported as the fraction of the engine's throughput
(CPU time here is ``process_time``: the batch's threads included).
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import mujoco
import mujoco.batch
import numpy as np

from quadadapt.config.build import build_vehicle
from quadadapt.errors import QuadadaptError
from quadadapt.results.run_folder import write_run_folder
from quadadapt.scenario import Scenario
from quadadapt.sim import compiled
from quadadapt.sim.flight import Flight

PATHS = ("python", "compiled")


def _timed(fn: Callable[[], Any], cpu: Callable[[], float] = time.thread_time) -> tuple[float, float, Any]:
    """(wall s, CPU s, result) of fn()."""
    c0, w0 = cpu(), time.perf_counter()
    out = fn()
    return time.perf_counter() - w0, cpu() - c0, out


def _spread(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def _with_duration(scenario: Scenario, duration_s: float | None) -> Scenario:
    if duration_s is None:
        return scenario
    return dataclasses.replace(scenario, simulation=dataclasses.replace(scenario.simulation, duration_s=duration_s))


def available_paths(requested: str) -> tuple[list[str], str | None]:
    """The paths to measure for ``--path`` (both/python/compiled), and why compiled is missing."""
    wanted = list(PATHS) if requested == "both" else [requested]
    if "compiled" in wanted:
        try:
            compiled.load()
        except compiled.Unavailable as exc:
            if requested == "compiled":
                raise QuadadaptError(f"bench: the compiled path is unavailable: {exc}") from None
            return [p for p in wanted if p != "compiled"], str(exc)
    return wanted, None


def engine_floor(vehicle: Any, physics_steps: int) -> tuple[float, float]:
    """(wall s, CPU s) of ``physics_steps`` of ``mj_step`` at hover thrust, one C call."""
    data = vehicle.new_data("hover")
    wall, cpu, _ = _timed(lambda: mujoco.mj_step(vehicle.model, data, nstep=physics_steps))
    return wall, cpu


def bench_scenario(scenario: Scenario, duration_s: float | None = None, rounds: int = 3,
                   paths: tuple[str, ...] | list[str] = PATHS, write_folder: bool = True) -> dict[str, Any]:
    scenario = _with_duration(scenario, duration_s)
    vehicle = build_vehicle(scenario)
    samples: dict[str, dict[str, list[float]]] = {p: {"wall": [], "cpu": [], "wall_s": [], "cpu_s": []} for p in paths}
    floor_wall, floor_cpu = [], []
    result = None
    steps = None
    for _ in range(rounds):
        round_times = {}
        for p in paths:  # construction (model compile, filters) is not part of the loop's cost
            flight = Flight(scenario, path=p)
            wall, cpu, result = _timed(flight.run)
            if flight.path != p:
                raise RuntimeError(f"bench: asked for the {p} path, the flight took {flight.path}")
            round_times[p] = (wall, cpu)
            steps = result.physics_steps
        fw, fc = engine_floor(vehicle, steps)
        floor_wall.append(fw)
        floor_cpu.append(fc)
        for p, (wall, cpu) in round_times.items():
            samples[p]["wall"].append(wall / fw)
            samples[p]["cpu"].append(cpu / max(fc, 1e-9))
            samples[p]["wall_s"].append(wall)
            samples[p]["cpu_s"].append(cpu)
    row: dict[str, Any] = {
        "scenario": scenario.name, "integrator": scenario.simulation.integrator,
        "timestep_s": scenario.simulation.timestep_s, "control_rate_hz": scenario.simulation.control_rate_hz,
        "sim_time_s": result.sim_time_s, "physics_steps": result.physics_steps,
        "control_updates": result.control_updates, "rounds": rounds,
        "engine_floor_wall_s": _spread(floor_wall), "engine_floor_cpu_s": _spread(floor_cpu),
        "engine_us_per_step": 1e6 * statistics.median(floor_wall) / max(result.physics_steps, 1),
    }
    for p in paths:
        s = samples[p]
        row[p] = {
            "ratio_wall": _spread(s["wall"]), "ratio_cpu": _spread(s["cpu"]),
            "wall_s": _spread(s["wall_s"]), "cpu_s": _spread(s["cpu_s"]),
            "real_time_factor": result.sim_time_s / statistics.median(s["wall_s"]),
            "us_per_control_update": 1e6 * statistics.median(s["wall_s"]) / max(result.control_updates, 1),
        }
    if write_folder:
        with tempfile.TemporaryDirectory() as tmp:
            row["write_run_folder_s"] = _timed(lambda: write_run_folder(result, tmp))[0]
    return row


def bench_sweep(path: str | Path, flights: int | None, duration_s: float | None, rounds: int,
                paths: list[str]) -> dict[str, Any]:
    """A chunk of a sweep's flights on ``mujoco.batch``, interleaved with the engine alone."""
    from quadadapt.campaign.sweep import Sweep
    from quadadapt.sim.batch import BatchFlight

    sweep = Sweep(path)
    count = min(len(sweep.scenarios), flights if flights is not None else sweep.chunk_size)
    scenarios = [_with_duration(s, duration_s) for s in sweep.scenarios[:count]]
    threads = sweep.threads
    base = scenarios[0]
    steps = int(round(base.simulation.duration_s / base.control_dt_s)) * base.steps_per_control
    vehicle = build_vehicle(base)
    ratios: dict[str, dict[str, list[float]]] = {p: {"wall": [], "cpu": []} for p in paths}
    engine_rates = []
    for _ in range(rounds):
        times = {}
        for p in paths:
            bf = BatchFlight(scenarios, nthread=threads, path=p)
            wall, cpu, results = _timed(bf.run, time.process_time)
            times[p] = (wall, cpu, sum(r.physics_steps for r in results))
        batch = mujoco.batch.Batch(vehicle.model, count, threads)
        batch.bind("ctrl")[:, vehicle.rotor_ids] = vehicle.nominal.hover_thrust_per_rotor_n
        batch.bind("qpos")[:, 2] = 1.0
        batch.bind("qpos")[:, 3] = 1.0
        ew, ec, _ = _timed(lambda: batch.step(nstep=steps), time.process_time)
        engine_rates.append(count * steps / ew)
        for p, (wall, cpu, done) in times.items():
            # Fraction of the engine's throughput: (sim-steps/s flown) / (sim-steps/s of the engine).
            ratios[p]["wall"].append((done / wall) / (count * steps / ew))
            ratios[p]["cpu"].append((done / max(cpu, 1e-9)) / (count * steps / max(ec, 1e-9)))
    out: dict[str, Any] = {"sweep": sweep.name, "flights": count, "threads": threads, "rounds": rounds,
                           "physics_steps_per_flight": steps, "engine_sim_steps_per_s": _spread(engine_rates)}
    for p in paths:
        out[p] = {"fraction_wall": _spread(ratios[p]["wall"]), "fraction_cpu": _spread(ratios[p]["cpu"])}
    return out


def _bar(items: list) -> Any:
    """Progress over the scenarios benched (percentage, ETA), on stderr and only on a terminal."""
    import sys

    from tqdm import tqdm

    return tqdm(items, desc="bench", unit="scenario", leave=False, file=sys.stderr, disable=not sys.stderr.isatty())


def run_bench(scenarios: list[Scenario], duration_s: float | None = None, rounds: int = 3, path: str = "both",
              sweep: str | None = None, flights: int | None = None, sweep_duration_s: float | None = None) -> dict[str, Any]:
    paths, missing = available_paths(path)
    report: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version(),
                    "mujoco": mujoco.__version__, "numpy": np.__version__},
        "paths": paths, "compiled_unavailable": missing,
        "results": [bench_scenario(s, duration_s, rounds, paths) for s in _bar(scenarios)],
    }
    if sweep is not None:
        report["sweep"] = bench_sweep(sweep, flights, sweep_duration_s, rounds, paths)
    return report


def _r(spread: dict[str, float], digits: int = 2) -> str:
    return f"{spread['median']:.{digits}f} [{spread['min']:.{digits}f}-{spread['max']:.{digits}f}]"


def format_bench(report: dict[str, Any]) -> str:
    lines = []
    if report.get("compiled_unavailable"):
        lines.append(f"compiled path not measured: {report['compiled_unavailable']}")
    lines.append("ratio to the engine floor (mj_step, constant controls, same model and steps), median [min-max] of "
                 "interleaved rounds; wall and CPU (thread) time")
    header = f"{'scenario':<12}{'path':<10}{'steps':>9}{'floor µs/step':>14}{'wall ratio':>20}{'CPU ratio':>20}{'µs/update':>11}{'x real':>8}"
    lines.append(header)
    for r in report["results"]:
        for p in report["paths"]:
            x = r[p]
            lines.append(f"{r['scenario']:<12}{p:<10}{r['physics_steps']:>9}{r['engine_us_per_step']:>14.2f}"
                         f"{_r(x['ratio_wall']):>20}{_r(x['ratio_cpu']):>20}{x['us_per_control_update']:>11.1f}"
                         f"{x['real_time_factor']:>8.1f}")
    if "sweep" in report:
        s = report["sweep"]
        lines.append(f"sweep {s['sweep']}: {s['flights']} flights x {s['physics_steps_per_flight']} steps, {s['threads']} "
                     f"thread(s); engine alone {s['engine_sim_steps_per_s']['median'] / 1e6:.3f} M sim-steps/s")
        for p in report["paths"]:
            lines.append(f"  {p:<10} fraction of the engine's throughput: wall {_r(s[p]['fraction_wall'])}, "
                         f"CPU {_r(s[p]['fraction_cpu'])}")
    return "\n".join(lines)


def write_bench(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2) + "\n")
