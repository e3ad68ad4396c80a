"""One control update for N ≥ 1 flights, the same code for a single flight (floats, called from
``mjcb_control``) and for a batch ((N,) arrays, called between ``Batch.step`` calls):

    control law (estimates of the control-role estimator) → rotor commands → estimator signals →
    every estimator (control role and shadows) → recorder.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from quadadapt.control.law import ControlLaw, ControlStep
from quadadapt.estimators.base import Estimator, RateSignals
from quadadapt.sim.recorder import Recorder


class ControlLoop:
    """The per-period pipeline; ``write_thrust(thrust components) → rotor thrust now`` is the
    plant side (a single ``MjData`` or a batch), supplied by the caller."""

    def __init__(self, law: ControlLaw, control: Estimator, shadows: Sequence[Estimator], recorder: Recorder) -> None:
        self.law, self.control, self.shadows, self.recorder = law, control, list(shadows), recorder
        self.dt_s = law.dt_s
        self.mixer = law.mixer
        # Realism (issue 11, sim/plant_io.PlantIO): sensors and actuation delay; None = the truth
        # goes to the controller and the commands to the rotors (the fast path, unchanged).
        self.io = None

    def update(self, k: int, t: float, pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, ref_yaw: Any,
               write_thrust: Callable[[tuple], Any], active: np.ndarray | None = None) -> ControlStep:
        est = self.control
        w1_used, w2_used = est.w1, est.inertia_kg_m2
        io = self.io
        if io is None:
            step = self.law.update(pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, ref_yaw, w1_used, w2_used)
            rotor_now = write_thrust(step.thrust_n)
            nu_seen = nu
        else:  # the controller and every estimator see the measurement; the recorder the truth
            pos_m, vel_m, quat_m, nu_seen = io.sense(t, pos, vel, quat, nu)
            step = self.law.update(pos_m, vel_m, quat_m, nu_seen, ref_pos, ref_vel, ref_acc, ref_yaw, w1_used, w2_used)
            rotor_now = write_thrust(io.actuate(step.thrust_n))
        sig = RateSignals(t, nu_seen, step.nu_d_rad_s, step.nu_d_dot_rad_s2, step.e_rad_s, step.alpha_e, step.s,
                          self.mixer.torque_components(step.thrust_n), step.mix.saturated)
        dt = self.dt_s
        est.update(sig, dt)
        for shadow in self.shadows:
            shadow.update(sig, dt)
        self.recorder.record(k, t, pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, step, w1_used, w2_used, rotor_now,
                             getattr(est, "adapting", True), active)
        return step
