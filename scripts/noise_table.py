"""The README's realism table: gyro noise level vs the paper's law's final error and drift on
identify, against the prediction γ2·α·σ² (σ: the per-sample gyro noise, N_w/√Δt).

Only the gyro is noisy (white noise of density k × BMI088's, no bias walk); attitude, position
and velocity are the truth, so the table isolates the effect of rate noise on the law. The
"rls" and "iv" columns are the zoo's recursive least squares and instrumental-variable
estimators (quadadapt/estimators, window form, the nominal 20 ms motor lag), run as shadows on
the same measured signals as the law (they do not steer). The "offline LS" column is the least-squares fit of the same flight's log on the *measured* rates
(results/analysis.offline_estimate with nu_rad_s replaced by nu_meas_rad_s): what the noisy data
could tell a batch estimator.

    PYTHONPATH=. python scripts/noise_table.py [--duration 30] [--factors 0,0.1,0.3,1,3]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from quadadapt.config.schema import load_scenario
from quadadapt.results import analysis
from quadadapt.sensors.imu import BMI088_GYRO_NOISE_DENSITY_RAD_S_SQRT_HZ
from quadadapt.estimators.zoo import make_estimator
from quadadapt.sim.flight import Flight


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenarios/identify.yaml")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--factors", default="0,0.1,0.3,1,3")
    args = ap.parse_args()
    base = load_scenario(args.scenario).replace({"simulation.duration_s": args.duration, "logging.rerun": False})
    c = base.controller
    dt = base.control_dt_s
    print("| gyro noise (× BMI088) | N_w (°/s/√Hz) | σ per sample (rad/s) | final error Ix/Iy/Iz (%) | "
          "drift last 10 s (kg·m²/s, mean of axes) | predicted γ2·α·σ² | rls (%) | iv (%) | offline LS on measured rates (%) | position RMSE (m) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for k in (float(x) for x in args.factors.split(",")):
        density = k * BMI088_GYRO_NOISE_DENSITY_RAD_S_SQRT_HZ
        s = base.replace({"sensors": {"type": "realistic",
                                      "gyro": {"noise_density_rad_s_sqrt_hz": density, "bias_random_walk_rad_s2_sqrt_hz": 0.0},
                                      "accel": {"enabled": False}, "attitude": {"source": "truth"}, "mocap": {"enabled": False}}})
        flight = Flight(s)
        shadows = [make_estimator("rls", tau_motor_s=s.rotors.tau_m_s), make_estimator("iv", tau_motor_s=s.rotors.tau_m_s)]
        for est in shadows:
            est.reset(tuple(flight.estimator.w1), tuple(flight.estimator.inertia_kg_m2))
        flight.loop.shadows = shadows  # updated every period on the law's (measured) signals
        r = flight.run()
        truth = r.vehicle.truth
        err = (r.w2_final_kg_m2 - truth.diag_kg_m2) / truth.diag_kg_m2 * 100
        t, w2 = r.log["t_s"], r.log["w2_hat_kg_m2"]
        late = t >= t[-1] - 10.0
        slope = np.mean([np.polyfit(t[late], w2[late, i], 1)[0] for i in range(3)])
        sigma = density / math.sqrt(dt)
        predicted = c.gamma2 * c.alpha * sigma**2
        measured_log = dict(r.log, nu_rad_s=r.log["nu_meas_rad_s"])
        off = analysis.offline_estimate(measured_log, r.vehicle.model, truth.com_m, np.array(s.vehicle.nominal.inertia_kg_m2))
        off_err = (off.inertia_kg_m2 - truth.diag_kg_m2) / truth.diag_kg_m2 * 100
        zoo = ["{:+.2f} / {:+.2f} / {:+.2f}".format(*((np.array(e.inertia_kg_m2, dtype=float) - truth.diag_kg_m2)
                                                        / truth.diag_kg_m2 * 100)) for e in shadows]
        print(f"| {k:g} | {density * 180 / math.pi:.4g} | {sigma:.3g} | {err[0]:+.1f} / {err[1]:+.1f} / {err[2]:+.1f} | "
              f"{slope:.3g} | {predicted:.3g} | {zoo[0]} | {zoo[1]} | {off_err[0]:+.2f} / {off_err[1]:+.2f} / {off_err[2]:+.2f} | "
              f"{r.stats['position_rmse_m']:.4f} |", flush=True)


if __name__ == "__main__":
    main()
