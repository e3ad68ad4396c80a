"""The divergence monitor: when a flight stops counting as a flight."""

from __future__ import annotations

import math

import numpy as np


def divergence_reason(sim, position_error_m: float, body_rate_rad_s: float, quat_wxyz, finite: bool,
                      bad_qacc: bool, bad_ctrl: bool = False) -> str | None:
    """Why a flight counts as diverged at this instant, or None (``sim`` is the scenario's
    simulation section). ``bad_ctrl``: MuJoCo met a non-finite (or huge) rotor command and used 0
    instead; the control loop stops such a command before it is written, so this is the net under
    every other path (the compiled controller)."""
    if bad_ctrl:
        return "a rotor command was not finite (MuJoCo reported mjWARN_BADCTRL)"
    if bad_qacc:
        return "MuJoCo reported bad accelerations (mjWARN_BADQACC)"
    if not finite:
        return "state is not finite"
    if position_error_m > sim.max_position_error_m:
        return f"position error {position_error_m:.3g} m exceeds simulation.max_position_error_m = {sim.max_position_error_m:g}"
    if body_rate_rad_s > sim.max_body_rate_rad_s:
        return f"body rate {body_rate_rad_s:.3g} rad/s exceeds simulation.max_body_rate_rad_s = {sim.max_body_rate_rad_s:g}"
    _, x, y, _ = quat_wxyz
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))
    if tilt > sim.max_tilt_deg:
        return f"tilt {tilt:.1f} deg exceeds simulation.max_tilt_deg = {sim.max_tilt_deg:g}"
    return None


def suspects(sim, ref_pos: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, bad_qacc: np.ndarray,
             bad_ctrl: np.ndarray | bool = False) -> tuple[np.ndarray, ...]:
    """The batch's cheap vectorized pre-check: (suspect mask, position error, rate, finite).
    Every suspect is then judged by :func:`divergence_reason`, the single flight's test."""
    d = ref_pos - qpos[:, 0:3]
    err = np.sqrt(np.einsum("ni,ni->n", d, d))
    rate = np.sqrt(np.einsum("ni,ni->n", qvel[:, 3:6], qvel[:, 3:6]))
    x, y = qpos[:, 4], qpos[:, 5]
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    suspect = (~finite | bad_qacc | bad_ctrl | ~(err <= sim.max_position_error_m) | ~(rate <= sim.max_body_rate_rad_s)
               | ~(cos_tilt >= math.cos(math.radians(sim.max_tilt_deg)) - 1e-12))
    return suspect, err, rate, finite
