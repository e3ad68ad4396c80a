"""Scenario files: the schema now lives in :mod:`quadadapt.config` (declared once, on pydantic);
this module re-exports it so that existing imports keep working."""

from __future__ import annotations

from quadadapt.config import *  # noqa: F401,F403
from quadadapt.config import __all__  # noqa: F401
from quadadapt.config.schema import _TRAJECTORY_KEYS  # noqa: F401  (read by older callers)
