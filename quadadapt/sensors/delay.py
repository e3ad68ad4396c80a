"""A delay line of k samples: per-sensor measurement delay, and actuation delay of k control
periods (the same class, fed with the commands). Pure numpy."""

from __future__ import annotations

import numpy as np


class DelayLine:
    """``push(x_k)`` returns ``x_{k−k_samples}``; before k pushes it returns the value given to
    ``reset`` (the signal is taken to have been constant before the start).

    k_samples = 0 is a pass-through (returns a copy, so callers may not alias the input).
    """

    def __init__(self, k_samples: int = 0) -> None:
        if int(k_samples) != k_samples or k_samples < 0:
            raise ValueError(f"k_samples must be a non-negative integer, got {k_samples}")
        self.k_samples = int(k_samples)

    def reset(self, initial: np.ndarray) -> None:
        initial = np.asarray(initial, dtype=float)
        self._buf = np.repeat(initial[None].copy(), max(self.k_samples, 1), axis=0)
        self._head = 0  # index of the oldest sample

    def push(self, x: np.ndarray) -> np.ndarray:
        if self.k_samples == 0:
            return np.array(x, dtype=float)
        out = self._buf[self._head].copy()
        self._buf[self._head] = x
        self._head = (self._head + 1) % self.k_samples
        return out
