"""The sensor stage: what the controller and estimators see instead of the plant's true state.

The plant's truth comes from MuJoCo (``qpos``/``qvel`` and the MJCF's sensors); a sensor stage
turns it into a :class:`Measurement`. The default is the identity (the controller reads the
truth, so every result without a ``sensors:`` section is unchanged). Randomness only from the
``numpy.random.Generator`` handed to :meth:`SensorStage.reset`. Arrays have a leading batch axis
N. This module imports neither MuJoCo, YAML nor Rerun.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class PlantTruth(NamedTuple):
    """The true state at one control update, (N, ·) arrays.

    pos_m, vel_m_s: CoM-site position and velocity, world frame. quat_wxyz: body → world,
    w-first. nu_rad_s: body rates, body frame. specific_force_b_m_s2: what an ideal
    accelerometer at the IMU site reads (body frame, includes −g: +9.8 up at hover).
    """

    pos_m: np.ndarray
    vel_m_s: np.ndarray
    quat_wxyz: np.ndarray
    nu_rad_s: np.ndarray
    specific_force_b_m_s2: np.ndarray


class Measurement(NamedTuple):
    """What the controller reads, (N, ·) arrays, the frames of :class:`PlantTruth`."""

    pos_m: np.ndarray
    vel_m_s: np.ndarray
    quat_wxyz: np.ndarray
    nu_rad_s: np.ndarray


class SensorStage:
    """Plant truth → measurement, once per control update. ``identity`` stages are skipped by
    the flight loop (no work, no copies)."""

    identity: bool = False

    def reset(self, n: int, rng: np.random.Generator, truth: PlantTruth, dt_s: float) -> None:
        """Start N flights at ``truth``; ``dt_s`` is the control period."""

    def measure(self, t_s: float, truth: PlantTruth) -> Measurement:
        raise NotImplementedError


class IdentitySensors(SensorStage):
    """The controller reads the plant's true state."""

    identity = True

    def measure(self, t_s: float, truth: PlantTruth) -> Measurement:
        return Measurement(truth.pos_m, truth.vel_m_s, truth.quat_wxyz, truth.nu_rad_s)
