"""Each shadow estimator's cost per control period, on a real flight's inputs.

Flies a scenario (default: the standard benchmark's real-vehicle Lissajous case, seven shadow
estimators) on the Python path with every shadow estimator's inputs recorded, then calls each
estimator's update and answer kernels over those inputs in one compiled loop (no Python, no
physics between the calls), best of 7 rounds. Prints microseconds per control period.

    python scripts/estimator_cost.py [SCENARIO.yaml] [--duration S]

Timing a flight with the engine stepped zero times (the clock standing still) understates the
estimators: their regressions see no motion and make few points. Recorded inputs do not.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from quadadapt.campaign.bench import _with_duration
from quadadapt.config.schema import load_scenario, parse_scenario
from quadadapt.estimators.base import SIG_WIDTH, signal_rows
from quadadapt.sim.flight import Flight



def default_scenario():
    from quadadapt.campaign.benchmark import load_suite

    suite = load_suite("standard")
    flight = next(f for f in suite.flights if f["name"] == "lissajous-real-vehicle-s0")
    return parse_scenario(flight["raw"], source=flight["name"])


def loop_of(update, answer):
    @numba.njit
    def run(state, params, sig, dts, active, ans):
        for j in range(sig.shape[0]):
            update(state, params, sig[j:j + 1], dts[j], active)
            answer(state, params, ans)
    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", help="scenario file (default: the benchmark's real-vehicle Lissajous case)")
    ap.add_argument("--duration", type=float, default=5.0, help="seconds to fly (default 5)")
    args = ap.parse_args()
    sc = load_scenario(args.scenario) if args.scenario else default_scenario()
    sc, _ = _with_duration(sc, args.duration)
    flight = Flight(sc, path="python")
    recorded = {}
    for shadow in flight.shadows:
        est = getattr(shadow, "inner", shadow)
        if not hasattr(type(est), "update_kernel"):
            continue  # a user's estimator in plain Python: no kernels to time
        rows, dts = [], []
        original = est.update

        def update(sig, dt_s, original=original, rows=rows, dts=dts):
            rows.append(signal_rows(sig, 1, np.empty((1, SIG_WIDTH)))[0].copy())
            dts.append(float(dt_s))
            original(sig, dt_s)

        est.update = update
        recorded[est.name] = (est, rows, dts)
    flight.run()
    total = 0.0
    for name, (est, rows, dts) in recorded.items():
        sig, dts = np.array(rows), np.array(dts)
        run = loop_of(type(est).update_kernel, type(est).answer_kernel)
        active, ans = np.ones(1, dtype=bool), est._ans
        run(est.state.copy(), est.params, sig[:5], dts[:5], active, ans)  # compile
        best = min(_timed(run, est, sig, dts, active, ans) for _ in range(7))
        total += best
        print(f"{name:16s} {best:6.3f} us per control period (update and answer)")
    print(f"{'all':16s} {total:6.3f} us per control period, {len(recorded)} estimators")


def _timed(run, est, sig, dts, active, ans) -> float:
    state = est.state.copy()  # the flight's final state: the estimator as it runs in a flight
    t0 = time.perf_counter()
    run(state, est.params, sig, dts, active, ans)
    return (time.perf_counter() - t0) / len(sig) * 1e6


if __name__ == "__main__":
    main()
