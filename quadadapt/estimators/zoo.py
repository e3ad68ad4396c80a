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


def load_estimator_class(class_path: str) -> type:
    """The class named by ``package.module:Class`` (imported) or ``path/to/file.py:Class`` (loaded
    from that file; a relative path is taken from the working directory). It must implement the
    :class:`~quadadapt.estimators.base.Estimator` interface (reset, update, w1, inertia_kg_m2)."""
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    from quadadapt.errors import ScenarioError

    module_name, _, class_name = class_path.rpartition(":")
    try:
        if module_name.endswith(".py"):
            path = Path(module_name).resolve()
            key = f"quadadapt_user_{abs(hash(str(path)))}"
            module = sys.modules.get(key)
            if module is None:
                spec = importlib.util.spec_from_file_location(key, path)
                if spec is None or spec.loader is None or not path.is_file():
                    raise ImportError(f"no such file {path}")
                module = importlib.util.module_from_spec(spec)
                sys.modules[key] = module
                spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 - whatever the user's module raises, one line
        raise ScenarioError(f"estimator class {class_path!r}: cannot import {module_name!r}: {type(exc).__name__}: {exc}") from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ScenarioError(f"estimator class {class_path!r}: {module_name!r} has no class {class_name!r}")
    missing = [m for m in ("reset", "update", "w1", "inertia_kg_m2") if not hasattr(cls, m)]
    if missing:
        raise ScenarioError(f"estimator class {class_path!r}: not an estimator (missing {', '.join(missing)}; "
                            "see quadadapt.estimators.base.Estimator)")
    return cls
