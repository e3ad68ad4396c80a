"""One control update for N ≥ 1 flights, the same code for a single flight (floats, called from
``mjcb_control``) and for a batch ((N,) arrays, called between ``Batch.step`` calls):

    control law (estimates of the control-role estimator) → rotor commands → estimator signals →
    every estimator (control role and shadows) → recorder.
"""

from __future__ import annotations

import contextlib
from typing import Any, Callable, Iterator, Sequence

import mujoco

import numpy as np

from quadadapt.control.law import ControlLaw, ControlStep
from quadadapt.control.mixer import MIX_ROWS
from quadadapt.estimators.base import ANS_CI95, ANS_INERTIA, ANS_W1, ANS_WIDTH, Estimator, RateSignals, as_rows, from_rows
from quadadapt.estimators.gate import TrustGate
from quadadapt.estimators.guard import EstimatorFault, finite_components, fmt, guard, nonfinite_rows, unguarded
from quadadapt.estimators.paper import PaperLaw
from quadadapt.sim.recorder import Recorder


@contextlib.contextmanager
def control_callback(callback: Callable[[mujoco.MjModel, mujoco.MjData], None]) -> Iterator[None]:
    """Install a process-global ``mjcb_control`` for the duration of a ``with`` block, and put
    back whatever was there before, even on error."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(previous)


class Fault(Exception):
    """A flight ends as diverged: a value the control law uses or a rotor command is not finite,
    or the control-role estimator failed. ``reason`` (one line, with the time), ``t_s`` (the
    update's simulated time, s), ``estimator``/``method`` (the estimator's failure, when it is one)."""

    def __init__(self, reason: str, t_s: float, estimator: str | None = None, method: str | None = None) -> None:
        super().__init__(reason)
        self.reason, self.t_s, self.estimator, self.method = reason, t_s, estimator, method


def guard_estimators(scenario: Any, control: Estimator, shadows: Sequence[Estimator], n: int | None) -> tuple:
    """(control, shadows, the control role's label) with every estimator behind its guard
    (estimators/guard.py) except a built-in paper's law in the control role, whose answers the
    loop checks itself (it stays what the compiled path recognises). ``n``: flights (None: one)."""
    labels = {}
    for i, section in enumerate(scenario.estimators):
        kind = section.class_path if section.type == "custom" else f"type {section.type}"
        labels[section.name] = f"estimators[{i}] ({section.name}, {kind})"
    label = labels.get(control.name, f"controller ({control.name})")
    if type(control) is not PaperLaw:
        control = guard(control, label, "control", n)
    return control, [guard(s, labels.get(s.name, s.name), "shadow", n) for s in shadows], label


class ControlLoop:
    """The per-period pipeline; ``write_thrust(thrust components) → rotor thrust now`` is the
    plant side (a single ``MjData`` or a batch), supplied by the caller."""

    def __init__(self, law: ControlLaw, control: Estimator, shadows: Sequence[Estimator], recorder: Recorder) -> None:
        self.law, self.control, self.shadows, self.recorder = law, control, list(shadows), recorder
        self.dt_s = law.dt_s
        self.mixer = law.mixer
        # The mixer's collective (u) row: the estimators' thrust_n is u = M[0]·f in wrench()'s
        # order, the same number as the law's STEP_WRENCH column 0.
        self._u_row = tuple(float(c) for c in np.asarray(self.mixer.params)[MIX_ROWS:MIX_ROWS + 4])
        # Realism (sim/plant_io.PlantIO): sensors and actuation delay; None = the truth goes to
        # the controller and the commands to the rotors (the fast path, unchanged).
        self.io = None
        # How faults name the control role, and where a batch hears of them: on_fault(mask, the
        # Fault of flight j) ends those flights (a single flight raises the Fault instead).
        self.control_label = f"controller ({getattr(control, 'name', 'paper')})"
        self.on_fault: Callable[[np.ndarray, Callable[[int], Fault]], None] | None = None
        # Certainty equivalence's trust gate (estimators/gate.py; config/build.trust_gate): None
        # with the paper's law in the control role.
        self.gate: TrustGate | None = None

    def _fault(self, t: float, active: np.ndarray | None, reason: Callable[[int], str], rows: np.ndarray | None = None,
               method: str | None = None) -> None:
        """End the flights ``rows`` (None: all still flying) at the update at ``t``; ``method``:
        the control-role estimator's method that failed (None: not the estimator's failure)."""
        name = self.control.name if method is not None else None
        if active is None:
            raise Fault(reason(0), t, name, method)
        mask = active.copy() if rows is None else rows & active
        if mask.any():
            self.on_fault(mask, lambda j: Fault(reason(j), t, name, method))

    def _estimator_fault(self, exc: EstimatorFault, t: float, active: np.ndarray | None) -> None:
        self._fault(t, active, lambda j: f"control-role estimator {exc} at t = {t:.4f} s", method=exc.method)

    def _estimates(self, t: float, active: np.ndarray | None):
        """The control-role estimates the law will use, checked (None: every flight ended)."""
        est = self.control
        try:
            w1_used, w2_used = est.w1, est.inertia_kg_m2
        except EstimatorFault as exc:
            self._estimator_fault(exc, t, active)
            return None
        both = (*w1_used, *w2_used)
        if not finite_components(both):
            def reason(j: int) -> str:
                return (f"non-finite estimate: control-role {self.control_label} gave w1 = {fmt(w1_used, j)}, "
                        f"inertia_kg_m2 = {fmt(w2_used, j)} at t = {t:.4f} s")
            self._fault(t, active, reason, None if active is None else nonfinite_rows(both, len(active)),
                        method="w1/inertia_kg_m2")
        if self.gate is not None:
            w1_g, w2_g = self.gate.apply(t, self._answer_rows(w1_used, w2_used), active)
            like = 0.0 if active is None else w1_g[:, 0]  # floats for one flight, (N,) columns for a batch
            w1_used, w2_used = from_rows(w1_g, like), from_rows(w2_g, like)
        return w1_used, w2_used

    def _answer_rows(self, w1_used, w2_used) -> np.ndarray:
        """The control-role estimator's answer rows (N, ANS_WIDTH) for the gate: a stage-form
        estimator's own (what the compiled path reads), else W1, inertia and 95 % interval."""
        n = self.gate.state.shape[0]
        ans = getattr(unguarded(self.control), "_ans", None)
        if isinstance(ans, np.ndarray) and ans.ndim == 2 and ans.shape[1] == ANS_WIDTH and ans.shape[0] in (1, n):
            return np.ascontiguousarray(np.broadcast_to(ans, (n, ANS_WIDTH)))
        rows = np.full((n, ANS_WIDTH), np.nan)
        rows[:, ANS_W1:ANS_W1 + 3] = as_rows(w1_used)
        rows[:, ANS_INERTIA:ANS_INERTIA + 3] = as_rows(w2_used)
        try:
            ci = self.control.ci95_kg_m2()
        except EstimatorFault:
            ci = None
        if ci is not None:
            rows[:, ANS_CI95:ANS_CI95 + 3] = as_rows(ci)
        return rows

    def update(self, k: int, t: float, pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, ref_yaw: Any,
               write_thrust: Callable[[tuple], Any], active: np.ndarray | None = None) -> ControlStep | None:
        """One update; a single flight raises :class:`Fault` where a batch ends the flights
        concerned through ``on_fault`` (and returns None when none is left)."""
        est = self.control
        estimates = self._estimates(t, active)
        if estimates is None or (active is not None and not active.any()):
            return None
        w1_used, w2_used = estimates
        io = self.io
        if io is None:
            step = self.law.update(pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, ref_yaw, w1_used, w2_used)
            nu_seen = nu
        else:  # the controller and every estimator see the measurement; the recorder the truth
            pos_m, vel_m, quat_m, nu_seen = io.sense(t, pos, vel, quat, nu)
            step = self.law.update(pos_m, vel_m, quat_m, nu_seen, ref_pos, ref_vel, ref_acc, ref_yaw, w1_used, w2_used)
        if not finite_components(step.thrust_n):  # before anything reaches the rotors
            def reason(j: int) -> str:
                return f"non-finite rotor command {fmt(step.thrust_n, j)} N at t = {t:.4f} s"
            self._fault(t, active, reason, None if active is None else nonfinite_rows(step.thrust_n, len(active)))
            if not active.any():
                return None
        rotor_now = write_thrust(step.thrust_n if io is None else io.actuate(step.thrust_n))
        f, m = step.thrust_n, self._u_row
        sig = RateSignals(t, nu_seen, step.nu_d_rad_s, step.nu_d_dot_rad_s2, step.e_rad_s, step.alpha_e, step.s,
                          self.mixer.torque_components(step.thrust_n), step.mix.saturated,
                          m[0] * f[0] + m[1] * f[1] + m[2] * f[2] + m[3] * f[3])
        dt = self.dt_s
        try:
            est.update(sig, dt)
            adapting = getattr(est, "adapting", True)
        except EstimatorFault as exc:
            self._estimator_fault(exc, t, active)
            return None
        for shadow in self.shadows:  # guarded: a shadow's failure marks it failed, nothing more
            shadow.update(sig, dt)
        self.recorder.record(k, t, pos, vel, quat, nu, ref_pos, ref_vel, ref_acc, step, w1_used, w2_used, rotor_now,
                             adapting, active)
        return step
