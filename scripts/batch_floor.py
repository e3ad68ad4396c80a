"""What the engine alone costs a sweep's batch in the three ways it can step it (docs/speed.md):
one ``mujoco.batch.step`` call for the whole flight (the floor ``quadadapt bench`` uses), one call
per control period (what closed-loop control must do), and one call per period with the bodies
moving (what a flight is). Hover thrust, no controller; the flights' own model and steps.

    python scripts/batch_floor.py [SWEEP.yaml] [--flights N] [--rounds R]

Prints each way's wall time and its ratio to the one-call floor; the bodies' lowest height at the
end, to show that none reached the ground (contacts would cost the engine more).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from quadadapt.campaign.bench import _engine_batches, planned_steps
from quadadapt.campaign.sweep import Sweep
from quadadapt.plant.engine import profiler_off

MOVING_QVEL = np.array([0.5, -0.3, 0.1, 1e-3, -1e-3, 1e-3])  # m/s (world), rad/s (body): slow, so it stays upright


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", nargs="?", default="sweeps/inertia-1000.yaml")
    ap.add_argument("--flights", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    scenarios = Sweep(args.sweep).scenarios[:args.flights]
    ids = [list(range(len(scenarios)))]
    steps, _ = planned_steps(scenarios[0])
    per = scenarios[0].steps_per_control
    print(f"{len(scenarios)} flights x {steps} steps ({per} per control period), one thread, "
          "MuJoCo's profiler off (as the flights step)")
    with profiler_off():
        for _ in range(args.rounds):
            _round(scenarios, ids, per)


def _round(scenarios, ids, per: int) -> None:
    """One round of the three ways, printed."""
    (b, n), = _engine_batches(scenarios, ids, 1)
    t0 = time.perf_counter()
    b.step(nstep=n)
    one = time.perf_counter() - t0
    (b, n), = _engine_batches(scenarios, ids, 1)
    t0 = time.perf_counter()
    for _ in range(n // per):
        b.step(None, nstep=per)
    periods = time.perf_counter() - t0
    (b, n), = _engine_batches(scenarios, ids, 1)
    b.bind("qvel")[:, :6] = MOVING_QVEL
    t0 = time.perf_counter()
    for _ in range(n // per):
        b.step(None, nstep=per)
    moving = time.perf_counter() - t0
    low = float(np.min(b.bind("qpos")[:, 2]))
    print(f"one call {one:.2f} s; period-sized calls {periods:.2f} s ({periods / one:.2f}x); "
          f"period-sized, moving {moving:.2f} s ({moving / one:.2f}x; lowest body at {low:.2f} m)")


if __name__ == "__main__":
    main()
