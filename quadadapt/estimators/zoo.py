"""The estimator zoo's registry: a scenario's ``type:`` → estimator class.

Every class takes plain keyword parameters with SI-unit names and defaults (see each class), so a
schema can build one as ``ZOO[spec["type"]](**params)``. The paper's law is registered by whoever
adds it (it lives with the controller); this module holds the zoo of :mod:`quadadapt.estimators`.
Pure numpy: no MuJoCo, YAML or Rerun.
"""

from __future__ import annotations

from typing import Any

from .base import Estimator
from .composite import CompositeEstimator
from .concurrent import ConcurrentLearningEstimator
from .drem import DREMEstimator
from .iv import IVEstimator
from .rls import RLSEstimator

ZOO: dict[str, type[Estimator]] = {
    "rls": RLSEstimator,
    "iv": IVEstimator,
    "composite": CompositeEstimator,
    "concurrent": ConcurrentLearningEstimator,
    "drem": DREMEstimator,
}


def make_estimator(type_name: str, **params: Any) -> Estimator:
    """Build a zoo estimator by its registry name with keyword parameters."""
    try:
        cls = ZOO[type_name]
    except KeyError:
        raise ValueError(f"unknown estimator type {type_name!r}; known: {', '.join(sorted(ZOO))}") from None
    return cls(**params)
