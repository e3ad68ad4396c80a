"""Disturbances: wind and other external forces on the plant.

Wind acts through the vehicle's own drag law on the air-relative velocity, ``F = −kt·(v − w)``:
the MJCF's drag actuators give ``−kt·v``, so a wind model only supplies ``w`` (world frame, m/s)
and the flight adds ``kt·w`` at the CoM. Randomness only from the generator handed to
:meth:`Wind.reset`. This module imports neither MuJoCo, YAML nor Rerun.
"""

from __future__ import annotations

import numpy as np


class Wind:
    """Wind velocity for N flights, sampled once per control period (zero-order hold)."""

    calm: bool = False

    def reset(self, n: int, rng: np.random.Generator, dt_s: float) -> None:
        """Start N flights; ``dt_s`` is the sample period."""

    def velocity_m_s(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
        """(N, 3) wind velocity, world frame, at time ``t_s`` and positions ``pos_m`` (N, 3)."""
        raise NotImplementedError


class NoWind(Wind):
    """Still air (the default)."""

    calm = True

    def velocity_m_s(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
        return np.zeros_like(np.asarray(pos_m, dtype=float))
