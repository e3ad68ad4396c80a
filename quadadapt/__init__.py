"""quadadapt: a MuJoCo testbed for adaptive quadrotor control with closed-loop inertia identification."""

from .errors import ParameterError, QuadadaptError, ScenarioError
from .mixer import Mixer, MixResult, allocation_matrix, rotor_layout
from .vehicle import GroundTruth, Perturbation, RotorParams, Vehicle, VehicleParams, build_model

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
