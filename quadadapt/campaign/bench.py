"""``quadadapt bench``: what the closed loop costs against plain MuJoCo stepping.

For each scenario, in one process: (a) the engine floor, ``mj_step`` on the same compiled model
for the same number of physics steps with constant controls, in one C call; (b) the full
closed-loop flight (controller in ``mjcb_control``, in-memory log); and (c) writing its run folder
(summary with the offline fit, flight log, Rerun recording). Prints (b)/(a), the real-time
factor, and µs per control update, and writes them as JSON.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from quadadapt.results.run_folder import write_run_folder
from quadadapt.scenario import Scenario
from quadadapt.config.build import build_vehicle
from quadadapt.sim.flight import Flight


def engine_floor_s(scenario: Scenario, physics_steps: int) -> float:
    vehicle = build_vehicle(scenario)
    data = vehicle.new_data("hover")
    start = time.perf_counter()
    mujoco.mj_step(vehicle.model, data, nstep=physics_steps)
    return time.perf_counter() - start


def bench_scenario(scenario: Scenario, duration_s: float | None = None) -> dict[str, Any]:
    if duration_s is not None:
        scenario = dataclasses.replace(scenario, simulation=dataclasses.replace(scenario.simulation, duration_s=duration_s))
    flight = Flight(scenario)
    start = time.perf_counter()
    result = flight.run()
    flight_s = time.perf_counter() - start
    floor_s = engine_floor_s(scenario, result.physics_steps)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        write_run_folder(result, tmp)
        write_s = time.perf_counter() - start
    sim_s = result.sim_time_s
    return {
        "scenario": scenario.name,
        "integrator": scenario.simulation.integrator,
        "timestep_s": scenario.simulation.timestep_s,
        "control_rate_hz": scenario.simulation.control_rate_hz,
        "sim_time_s": sim_s,
        "physics_steps": result.physics_steps,
        "control_updates": result.control_updates,
        "engine_floor_s": floor_s,
        "closed_loop_s": flight_s,
        "ratio_closed_loop_to_floor": flight_s / floor_s,
        "real_time_factor": sim_s / flight_s,
        "engine_us_per_step": 1e6 * floor_s / max(result.physics_steps, 1),
        "us_per_control_update": 1e6 * flight_s / max(result.control_updates, 1),
        "controller_us_per_update": 1e6 * (flight_s - floor_s) / max(result.control_updates, 1),
        "write_run_folder_s": write_s,
    }


def run_bench(scenarios: list[Scenario], duration_s: float | None = None) -> dict[str, Any]:
    rows = [bench_scenario(s, duration_s) for s in scenarios]
    return {
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "python": platform.python_version(),
                    "mujoco": mujoco.__version__, "numpy": np.__version__},
        "results": rows,
    }


def format_bench(report: dict[str, Any]) -> str:
    header = f"{'scenario':<12}{'integrator':<11}{'steps':>9}{'floor s':>9}{'loop s':>9}{'(b)/(a)':>9}{'x real':>8}{'µs/upd':>9}{'write s':>9}"
    lines = [header]
    for r in report["results"]:
        lines.append(
            f"{r['scenario']:<12}{r['integrator']:<11}{r['physics_steps']:>9}{r['engine_floor_s']:>9.3f}{r['closed_loop_s']:>9.3f}"
            f"{r['ratio_closed_loop_to_floor']:>9.1f}{r['real_time_factor']:>8.1f}{r['us_per_control_update']:>9.1f}{r['write_run_folder_s']:>9.2f}"
        )
    return "\n".join(lines)


def write_bench(report: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(report, indent=2) + "\n")
