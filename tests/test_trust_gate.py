"""The trust gate of certainty equivalence (estimators/gate.py): what the control law takes from a
control-role estimator other than the paper's law.

- the kernel against its definition, case by case (box, triangle inequalities, interval, NaN
  interval, hold of the last trusted answer, the first trusted time, the held count);
- the flight the benchmark lost: the recommended estimator in the control role on figure8/ideal
  seed 1 diverged at 0.109 s (body rate 67 rad/s); with the gate it flies, without it (the
  option off) it still diverges, so the test can fail;
- the compiled and the Python path give the same log with the gate holding and then opening,
  for one flight and for a batch;
- the summary says when the law first took the estimate, and the paper's law has no gate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadadapt.config.schema import parse_scenario
from quadadapt.estimators.base import ANS_CI95, ANS_INERTIA, ANS_W1, ANS_WIDTH, w1_from_inertia
from quadadapt.estimators.gate import G_HELD, G_OPEN_T, TrustGate, TrustGateParams, gate_update
from quadadapt.sim.batch import BatchFlight
from quadadapt.sim.flight import Flight

I0 = np.array([0.0069, 0.0069, 0.0129])
W1_0 = np.array(w1_from_inertia(*I0))


def _gate(n: int = 1, rel: float = 0.1) -> TrustGate:
    return TrustGate(n, TrustGateParams(ci95_rel_max=rel), W1_0, I0, 0.25 * I0, 4.0 * I0)


def _answer(inertia, ci=(math.nan,) * 3) -> np.ndarray:
    ans = np.full((1, ANS_WIDTH), np.nan)
    ans[0, ANS_INERTIA:ANS_INERTIA + 3] = inertia
    ans[0, ANS_W1:ANS_W1 + 3] = w1_from_inertia(*inertia)
    ans[0, ANS_CI95:ANS_CI95 + 3] = ci
    return ans


def test_the_gate_passes_a_trusted_answer_and_holds_the_last_one_otherwise():
    g = _gate()
    good = np.array([0.0096, 0.0090, 0.0091])
    cases = [  # (answer, its interval, trusted?)
        (good, 0.05 * good, True),
        (good, 0.2 * good, False),  # interval too wide
        (good, (0.05 * good[0], math.inf, 0.05 * good[2]), False),
        (good, (math.nan,) * 3, True),  # no interval: box and physics only
        (np.array([-4e20, 0.009, 0.009]), (math.nan,) * 3, False),  # the benchmark's wild IV estimate
        (np.array([0.0069, 0.0069, 0.03]), (math.nan,) * 3, False),  # Ix + Iy < Iz: no body
        (4.01 * I0, (math.nan,) * 3, False),  # outside the box
        (0.2 * I0, (math.nan,) * 3, False),
        (1.1 * I0, 0.01 * I0, True),
    ]
    held = (W1_0, I0)
    opened = None
    for k, (inertia, ci, trusted) in enumerate(cases):
        w1, w2 = g.apply(0.001 * k, _answer(inertia, ci), None)
        if trusted:
            held = (np.array(w1_from_inertia(*inertia)), inertia)
            opened = 0.001 * k if opened is None else opened
        np.testing.assert_array_equal(w2[0], held[1], err_msg=f"case {k}")
        np.testing.assert_array_equal(w1[0], held[0], err_msg=f"case {k}")
    assert g.summary() == {"first_trusted_s": opened, "held_updates": sum(not c[2] for c in cases)}


def test_the_gate_starts_at_the_prior_and_never_opens_on_untrusted_answers():
    g = _gate(n=2)
    ans = np.concatenate([_answer(I0 * 1.2, 0.5 * I0), _answer(I0 * 1.2, 0.01 * I0)])
    active = np.array([True, False])  # the second flight has ended: left as it is
    w1, w2 = np.empty((2, 3)), np.empty((2, 3))
    w2[1] = -1.0
    gate_update(g.state, g.params, np.array([0.5, 0.5]), ans, w1, w2, active)
    np.testing.assert_array_equal(w2[0], I0)
    np.testing.assert_array_equal(w2[1], -1.0)
    assert math.isnan(g.state[0, G_OPEN_T]) and g.state[0, G_HELD] == 1 and g.state[1, G_HELD] == 0
    assert g.summary(0)["first_trusted_s"] is None


# The flight the benchmark lost, with the preset of then (the shifted-instrument IV, now the
# suite's iv-shift row; the preset on the triangle form does not diverge here without the gate).
FIGURE8_RECOMMENDED = """
name: figure8-ideal-s1-control-recommended
seed: 1
vehicle: {perturbation: {inertia_scale: [1.4, 1.3, 0.7]}}
rotors: {mode: ideal}
controller: {alpha: 80.0, gamma1: 30.0, gamma2: 0.1, estimator: recommended}
trajectory:
  type: figure8
  center_m: [0.0, 0.0, 1.0]
  period_s: 8.0
  amplitude_m: [1.2, 0.8, 0.3]
  yaw: {type: sine, amplitude_rad: 1.2, period_s: 5.0}
initial_state: {attitude: trajectory, random_body_rates_rad_s: 0.14444444444444446}
estimators:
- {type: iv, name: recommended, torque: lagged, com: true, ci_hac: true, cusum_threshold: 16.0, instrument_shift_periods: 1, row_std_nm: 0.001}
simulation: {integrator: rk4, timestep_s: 0.0005, control_rate_hz: 1000, duration_s: 1.0}
logging: {rate_hz: 100, rerun: false}
"""


def _figure8(duration_s: float = 1.0, gate: bool = True):
    import yaml
    raw = yaml.safe_load(FIGURE8_RECOMMENDED)
    raw["simulation"]["duration_s"] = duration_s
    raw["controller"]["trust_gate"] = {"enabled": gate}
    return parse_scenario(raw)


def test_the_flight_the_benchmark_lost_flies_with_the_gate_and_not_without():
    without = Flight(_figure8(gate=False)).run()
    assert without.diverged_reason is not None and without.diverged_at_s < 0.2, without.diverged_reason
    result = Flight(_figure8()).run()
    assert result.diverged_reason is None
    gate = result.estimators["recommended"]["trust_gate"]
    assert 0.05 < gate["first_trusted_s"] < 0.5 and gate["held_updates"] > 0
    # The law flew the prior until then, the estimate after (the log's w2_hat is what the law used).
    t, used = result.log["t_s"], result.log["w2_hat_kg_m2"]
    before = used[t < gate["first_trusted_s"] - 1e-9]
    assert len(before) > 0
    np.testing.assert_array_equal(before, np.broadcast_to(I0, before.shape))
    assert not np.array_equal(used[-1], I0)


@pytest.mark.parametrize("path", ["python", "compiled"])
def test_the_paper_law_has_no_gate(path):
    raw = __import__("yaml").safe_load(FIGURE8_RECOMMENDED)
    raw["controller"]["estimator"] = "paper"
    raw["simulation"]["duration_s"] = 0.05
    result = Flight(parse_scenario(raw), path=path).run()
    assert "trust_gate" not in result.estimators["paper"]
    assert "trust_gate" not in result.estimators["recommended"]  # a shadow: nothing to gate


def _same_logs(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_compiled_and_python_paths_agree_with_the_gate_holding_and_opening():
    sc = _figure8(duration_s=0.4)
    py, cc = Flight(sc, path="python"), Flight(sc, path="compiled")
    rp, rc = py.run(), cc.run()
    assert (py.path, cc.path) == ("python", "compiled")
    assert rp.estimators["recommended"]["trust_gate"] == rc.estimators["recommended"]["trust_gate"]
    assert rc.estimators["recommended"]["trust_gate"]["first_trusted_s"] is not None
    _same_logs(rp.log, rc.log)
    # A batch: the same flight and a second seed, on both paths, each row as its single flight.
    scs = [sc, parse_scenario({**__import__("yaml").safe_load(FIGURE8_RECOMMENDED), "seed": 4,
                               "simulation": {"integrator": "rk4", "timestep_s": 0.0005, "control_rate_hz": 1000,
                                              "duration_s": 0.4}})]
    batches = [BatchFlight(scs, path=p, full_log=True) for p in ("python", "compiled")]
    results = [b.run() for b in batches]
    for rp_i, rc_i in zip(*results):
        _same_logs(rp_i.log, rc_i.log)
        assert rp_i.estimators["recommended"]["trust_gate"] == rc_i.estimators["recommended"]["trust_gate"]
    _same_logs(results[1][0].log, rc.log)


WILD = '''
from quadadapt.estimators.base import Estimator


class Wild(Estimator):
    """A user's plain-Python estimator: nonsense for 0.2 s, then the truth; no interval."""

    name = "wild"

    def reset(self, w1_0, inertia_0_kg_m2):
        self.t = 0.0
        self.i0 = tuple(float(x) for x in inertia_0_kg_m2)

    def update(self, sig, dt_s):
        self.t += dt_s

    @property
    def inertia_kg_m2(self):
        if self.t < 0.2 - 1e-9:
            return (-1e3, 1e-9, 5.0)
        return (self.i0[0] * 1.4, self.i0[1] * 1.3, self.i0[2] * 0.7)

    @property
    def w1(self):
        ix, iy, iz = self.inertia_kg_m2
        return ((iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz)
'''


@pytest.mark.parametrize("gate", [True, False])
def test_a_users_python_estimator_in_the_control_role_goes_through_the_gate(tmp_path, monkeypatch, gate):
    (tmp_path / "wild_estimator.py").write_text(WILD)
    monkeypatch.syspath_prepend(str(tmp_path))
    raw = {"name": "wild-control", "vehicle": {"perturbation": {"inertia_scale": [1.4, 1.3, 0.7]}},
           "controller": {"estimator": "wild", "trust_gate": {"enabled": gate}},
           "estimators": [{"type": "custom", "name": "wild", "class_path": "wild_estimator:Wild"}],
           "trajectory": {"type": "lissajous", "center_m": [0, 0, 1], "amplitude_m": [1, 0.6, 0.2],
                          "frequency_hz": [0.2, 0.4, 0.3]},
           "simulation": {"duration_s": 1.0}, "logging": {"rerun": False}}
    flight = Flight(parse_scenario(raw))
    result = flight.run()
    assert flight.path == "python"  # a user's estimator flies the Python path
    if gate:
        assert result.diverged_reason is None
        summary = result.estimators["wild"]["trust_gate"]
        assert summary["first_trusted_s"] == pytest.approx(0.2, abs=2e-3) and summary["held_updates"] >= 199
        used = result.log["w2_hat_kg_m2"]
        np.testing.assert_array_equal(used[result.log["t_s"] < 0.19], np.broadcast_to(I0, used[result.log["t_s"] < 0.19].shape))
    else:
        assert result.diverged_reason is not None and "trust_gate" not in result.estimators["wild"]
