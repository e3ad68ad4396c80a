"""quadadapt: a MuJoCo testbed for adaptive quadrotor control with closed-loop inertia identification.

The public Python API, in the order a flight uses it::

    from quadadapt import load_scenario, fly, build_summary, run_scenario, BatchFlight

    scenario = load_scenario("hover")          # a shipped scenario's name, or a YAML file
    result = fly(scenario)                     # one flight, nothing written -> FlightResult
    build_summary(result)["status"]            # what summary.json would hold
    run_scenario(scenario, "runs/hover")       # one flight written as a run folder
    BatchFlight([scenario] * 4).run()          # many flights at once on mujoco.batch

The vehicle alone: ``build_model(perturbation=Perturbation(...), rotors=RotorParams(...))``.
Importing ``quadadapt`` loads nothing heavy: the vehicle and mixer (MuJoCo, numpy), the
configuration (pydantic, YAML), the simulator and the results are imported when one of their
names is first used.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadadapt.errors import ParameterError, QuadadaptError, ScenarioError

if TYPE_CHECKING:
    from quadadapt.control.mixer import Mixer, MixResult, allocation_matrix, rotor_layout
    from quadadapt.plant.vehicle import GroundTruth, Perturbation, RotorParams, Vehicle, VehicleParams, build_model
    from quadadapt.config import Scenario
    from quadadapt.estimators.base import Estimator
    from quadadapt.results.run_folder import run_scenario
    from quadadapt.results.summary import build_summary
    from quadadapt.sim.batch import BatchFlight
    from quadadapt.sim.flight import Flight, FlightResult, fly

# Name → module of the names imported on first use (PEP 562), so that ``import quadadapt``
# stays cheap (no MuJoCo, numba, pydantic, YAML, Rerun or simulator until one of these is used)
# and the command line's ``from quadadapt.cli import main`` imports nothing heavy before main()
# runs: a Ctrl-C during the heavy imports is then main's one line, not a traceback.
_LAZY = {
    "Mixer": "quadadapt.control.mixer",
    "MixResult": "quadadapt.control.mixer",
    "allocation_matrix": "quadadapt.control.mixer",
    "rotor_layout": "quadadapt.control.mixer",
    "GroundTruth": "quadadapt.plant.vehicle",
    "Perturbation": "quadadapt.plant.vehicle",
    "RotorParams": "quadadapt.plant.vehicle",
    "Vehicle": "quadadapt.plant.vehicle",
    "VehicleParams": "quadadapt.plant.vehicle",
    "build_model": "quadadapt.plant.vehicle",
    "Scenario": "quadadapt.config",
    "Estimator": "quadadapt.estimators.base",
    "Flight": "quadadapt.sim.flight",
    "FlightResult": "quadadapt.sim.flight",
    "fly": "quadadapt.sim.flight",
    "BatchFlight": "quadadapt.sim.batch",
    "run_scenario": "quadadapt.results.run_folder",
    "build_summary": "quadadapt.results.summary",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'quadadapt' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def load_scenario(name_or_path: str | Path) -> "Scenario":
    """A validated :class:`~quadadapt.config.Scenario` from a YAML file, or from the name of a
    shipped scenario (``"identify"``; see ``quadadapt scenarios``). A path that exists wins over
    a shipped name. Bad input raises :class:`ScenarioError` with one line naming the field."""
    from quadadapt.assets import find_scenario
    from quadadapt.config import load_scenario as _load

    return _load(find_scenario(name_or_path))


__all__ = [
    "BatchFlight",
    "Estimator",
    "Flight",
    "FlightResult",
    "GroundTruth",
    "Mixer",
    "MixResult",
    "ParameterError",
    "Perturbation",
    "QuadadaptError",
    "RotorParams",
    "Scenario",
    "ScenarioError",
    "Vehicle",
    "VehicleParams",
    "allocation_matrix",
    "build_model",
    "build_summary",
    "fly",
    "load_scenario",
    "rotor_layout",
    "run_scenario",
]
