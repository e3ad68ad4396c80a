"""The stage-form template for a user's estimator (docs/examples/stage_estimator.py) flies as a
``custom`` estimator: its kernels compiled, the flight on the Python path with one note, and its
kernels give the same numbers interpreted as plain Python."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadadapt.sim.flight import Flight
from test_sim import _scenario

TEMPLATE = Path(__file__).resolve().parents[1] / "docs" / "examples" / "stage_estimator.py"


def test_the_template_flies_as_a_custom_estimator_on_the_python_path(capsys):
    from quadadapt.sim import compiled

    compiled._NOTED.clear()
    scenario = _scenario(estimators=[{"type": "custom", "name": "grad", "class_path": f"{TEMPLATE}:Gradient",
                                      "params": {"gamma_1_s": 1e-3}}], simulation={"duration_s": 0.2})
    flight = Flight(scenario)
    result = flight.run()
    assert flight.path == "python" and result.diverged_reason is None
    est = result.estimators["grad"]
    assert "failed" not in est and np.isfinite(est["inertia_kg_m2"]).all()
    assert not np.array_equal(est["inertia_kg_m2"], result.w2_initial_kg_m2)  # it adapted
    assert "shadow-role estimator that is not a built-in stage-form one (grad)" in capsys.readouterr().err


def test_the_template_kernels_track_a_constant_torque():
    """Closed form: constant torque τ on a body of inertia I gives ν̇ = τ/I; the gradient step
    drives θ to I."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("stage_estimator", TEMPLATE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    from quadadapt.estimators.base import RateSignals

    est = mod.Gradient(gamma_1_s=50.0)
    est.reset((0.0, 0.0, 0.0), (0.02, 0.02, 0.04))
    inertia, tau, dt = np.array([0.01, 0.012, 0.02]), np.array([0.01, -0.02, 0.005]), 1e-3
    nu = np.zeros(3)
    for k in range(20000):
        zero = (0.0, 0.0, 0.0)
        est.update(RateSignals(k * dt, tuple(nu), zero, zero, zero, zero, zero, tuple(tau), False), dt)
        nu = nu + tau / inertia * dt
    np.testing.assert_allclose(est.inertia_kg_m2, inertia, rtol=1e-3)


_FLY_TEMPLATE = """
import sys
sys.path.insert(0, "tests")
from test_stage_template import TEMPLATE
from test_sim import _scenario
from quadadapt.sim.flight import Flight
scenario = _scenario(estimators=[{"type": "custom", "name": "grad", "class_path": f"{TEMPLATE}:Gradient",
                                  "params": {"gamma_1_s": 1e-3}}], simulation={"duration_s": 0.05})
result = Flight(scenario).run()
assert "failed" not in result.estimators["grad"], result.estimators["grad"]
print("ok")
"""


def test_the_template_flies_again_in_a_new_process_from_the_kernel_cache():
    """A second process loads the user's kernels from numba's on-disk cache, which names their
    module: the name must not depend on the process (hash() of a str is salted per process; two
    seeds stand for two runs)."""
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    for seed in ("1", "2"):
        done = subprocess.run([sys.executable, "-c", _FLY_TEMPLATE], cwd=root, capture_output=True, text=True,
                              env={**os.environ, "PYTHONHASHSEED": seed}, timeout=600)
        assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]
