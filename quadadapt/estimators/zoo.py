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


def load_estimator_class(class_path: str, label: str | None = None) -> type:
    """The class named by ``package.module:Class`` (imported) or ``path/to/file.py:Class`` (loaded
    from that file; a relative path is taken from the working directory, and a scenario file's own
    relative paths from its folder: config/schema.load_scenario). It must implement the
    :class:`~quadadapt.estimators.base.Estimator` interface (reset, update, w1, inertia_kg_m2).

    Whatever the module raises at import (``SystemExit`` and a self-raised ``KeyboardInterrupt``
    included; a genuine Ctrl-C passes) is a :class:`~quadadapt.estimators.guard.EstimatorError`,
    one line beginning with ``label`` (default: the class path)."""
    import hashlib
    import importlib
    import importlib.util
    import sys
    from pathlib import Path

    from .guard import EstimatorError, call_user, describe_exception, one_line, watch_sigint

    who = label or f"estimator class {class_path!r}"
    module_name, _, class_name = class_path.rpartition(":")

    def load():
        if module_name.endswith(".py"):
            path = Path(module_name).resolve()
            # A name stable across processes (hash() of a str is salted per process): numba's
            # on-disk cache of a user's stage-form kernels records their module by name and
            # imports it again when a later run loads them.
            key = f"quadadapt_user_{hashlib.sha256(str(path).encode()).hexdigest()[:16]}"
            module = sys.modules.get(key)
            if module is None:
                spec = importlib.util.spec_from_file_location(key, path)
                if spec is None or spec.loader is None or not path.is_file():
                    raise ImportError(f"no such file {path}")
                module = importlib.util.module_from_spec(spec)
                sys.modules[key] = module
                try:
                    spec.loader.exec_module(module)
                except BaseException:
                    sys.modules.pop(key, None)  # a failed import leaves nothing half-loaded
                    raise
            return module
        return importlib.import_module(module_name)

    with watch_sigint():
        module = call_user(load, lambda exc: EstimatorError(
            f"{who}: cannot import {one_line(module_name, 120)!r}: {describe_exception(exc)}"))
        cls = call_user(lambda: getattr(module, class_name, None), lambda exc: EstimatorError(
            f"{who}: reading {class_name!r} from {one_line(module_name, 120)!r} raised {describe_exception(exc)}"))
        if not isinstance(cls, type):
            raise EstimatorError(f"{who}: {one_line(module_name, 120)!r} has no class {one_line(class_name, 80)!r}")
        missing = call_user(lambda: [m for m in ("reset", "update", "w1", "inertia_kg_m2") if not hasattr(cls, m)],
                            lambda exc: EstimatorError(f"{who}: inspecting the class raised {describe_exception(exc)}"))
    if missing:
        raise EstimatorError(f"{who}: not an estimator (missing {', '.join(missing)}; "
                             "see quadadapt.estimators.base.Estimator)")
    return cls


def user_label(index: int | None, name: str, class_path: str) -> str:
    """How errors name a user's estimator: ``estimators[0] (my_est, mymod:Est)``."""
    where = "estimators" if index is None else f"estimators[{index}]"
    return f"{where} ({name}, {class_path})"


def build_user_estimator(class_path: str, params: dict[str, Any], name: str, index: int | None = None):
    """A user's estimator (``type: custom``), imported and constructed behind a guard
    (:class:`~quadadapt.estimators.guard.Guarded`): any failure of import or constructor is an
    :class:`~quadadapt.estimators.guard.EstimatorError`, one line naming it."""
    from .guard import EstimatorError, Guarded, call_user, describe_exception, watch_sigint

    label = user_label(index, name, class_path)
    cls = load_estimator_class(class_path, label)
    with watch_sigint():
        est = call_user(lambda: cls(**params), lambda exc: EstimatorError(
            f"{label}: the constructor {class_path.rpartition(':')[2]}(**params) raised {describe_exception(exc)}"))
        call_user(lambda: setattr(est, "name", name), lambda exc: EstimatorError(
            f"{label}: setting its name raised {describe_exception(exc)}"))
    return Guarded(est, label, "shadow", None, check_values=True, name=name)
