"""quadadapt: a MuJoCo testbed for adaptive quadrotor control with closed-loop inertia identification."""

from quadadapt.errors import ParameterError, QuadadaptError, ScenarioError
from quadadapt.control.mixer import Mixer, MixResult, allocation_matrix, rotor_layout
from quadadapt.plant.vehicle import GroundTruth, Perturbation, RotorParams, Vehicle, VehicleParams, build_model

__all__ = [
    "GroundTruth",
    "Mixer",
    "MixResult",
    "ParameterError",
    "Perturbation",
    "QuadadaptError",
    "RotorParams",
    "ScenarioError",
    "Vehicle",
    "VehicleParams",
    "allocation_matrix",
    "build_model",
    "rotor_layout",
]
