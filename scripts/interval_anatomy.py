"""Take the recommended estimator's 95 % interval apart on re-flown coverage flights.

For each of the first N seeds of a case of a coverage run folder (``quadadapt benchmark coverage``
writes ``runs/benchmark-coverage``), the flight's ``scenario.yaml`` is flown again on the Python
path with the recommended estimator alone, its regression points recorded; the batch fit of
those points reproduces the kernel's estimate (the check is printed), and then:

- the residuals' correlation at lags 1-4 (median over the seeds, per axis row);
- the empirical sd of the error over the seeds against the kernel's median interval sd;
- the error's mean over its sd (a bias, not noise);
- each axis row's score variance over the seeds against what the sandwich's middle predicts.

    python scripts/interval_anatomy.py runs/benchmark-coverage excitation-realistic-imu --seeds 40

Minutes for 40 seeds (the Python path). docs/estimation.md quotes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import yaml

from quadadapt.config.schema import parse_scenario
from quadadapt.estimators import regression as R
from quadadapt.estimators import rls as M
from quadadapt.estimators.base import SIG_WIDTH, signal_rows
from quadadapt.sim.flight import Flight


def points(folder: Path):
    """Re-fly one flight folder with the recommended estimator alone; its whitened points."""
    raw = yaml.safe_load((folder / "scenario.yaml").read_text())
    truth = np.array(json.loads((folder / "summary.json").read_text())["inertia_true_kg_m2"])
    raw["estimators"] = [e for e in raw["estimators"] if e.get("name") == "recommended"]
    flight = Flight(parse_scenario(raw), path="python")
    est = getattr(flight.shadows[0], "inner", flight.shadows[0])
    rows, dts = [], []
    original = est.update

    def update(sig, dt_s):
        rows.append(signal_rows(sig, 1, np.empty((1, SIG_WIDTH)))[0].copy())
        dts.append(float(dt_s))
        original(sig, dt_s)

    est.update = update
    flight.run()
    prm, st, p = est.params[0], est.state[0], est.layout.n
    reg, rp = np.zeros(R.REG_WIDTH), prm[M.PR_REG:M.PR_REG + R.REG_P].copy()
    phi, y, prim, head = np.zeros((3, R.PMAX)), np.zeros(3), np.zeros(R.N_PRIMITIVES), np.zeros((3, R.PMAX))
    F, Y = [], []
    for r, dt in zip(rows, dts):
        if R.regression_point(reg, rp, r, dt, phi, y, prim, head) != R.NO_POINT:
            F.append(phi[:, :p].copy())
            Y.append(y.copy())
    scale, row_std = st[M.R_SCALE:M.R_SCALE + p], float(prm[M.PR_ROW_STD])
    return dict(F=np.array(F) * scale / row_std, Y=np.array(Y) / row_std, scale=scale, truth=truth,
                theta=st[M.R_THETA:M.R_THETA + p] / scale, theta0=st[M.R_THETA0:M.R_THETA0 + p] / scale,
                ci=np.array(est.ci95_kg_m2(), float).ravel()[:3])


def anatomy(d: dict) -> dict:
    F, Y, sc = d["F"], d["Y"], d["scale"]
    n, _, p = F.shape
    A = np.eye(p) + np.einsum("kaj,kal->jl", F, F)
    th = np.linalg.solve(A, d["theta0"] + np.einsum("kaj,ka->j", F, Y))
    P = np.linalg.inv(A)
    e = Y - np.einsum("kaj,j->ka", F, th)
    at_truth = th.copy()
    at_truth[:3] = d["truth"] / sc[:3]
    S = np.diag(sc)
    out = {"batch_vs_kernel": float(np.max(np.abs(th - d["theta"])[:3] / np.abs(d["theta"][:3]))),
           "err": th[:3] * sc[:3] - d["truth"], "sd": d["ci"] / 1.96,
           "rho": np.array([[e[l:, a] @ e[:-l, a] / (e[:, a] @ e[:, a]) for l in (1, 2, 3, 4)] for a in range(3)]),
           "score": [], "predicted": []}
    et = Y - np.einsum("kaj,j->ka", F, at_truth)
    for a in range(3):
        X = F[:, a, :]
        G, H = X.T @ X, X[1:].T @ X[:-1]
        s2 = e[:, a] @ e[:, a] / (n - p / 3)
        c = (e[1:, a] @ e[:-1, a] + s2 * np.trace(P @ H)) / (n - 1 - p / 3)
        c = float(np.clip(c, -0.5 * s2, M.RHO_MAX * s2))
        c = c / (1 - c / s2) if c > 0 else c
        out["score"].append((S @ P @ (X.T @ et[:, a]))[:3])
        out["predicted"].append(np.diag(S @ P @ (s2 * G + c * (H + H.T)) @ P @ S)[:3])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", help="a coverage run folder (its flights/CASE-sK folders)")
    ap.add_argument("case", help="the case, e.g. excitation-realistic-imu")
    ap.add_argument("--seeds", type=int, default=40)
    args = ap.parse_args()
    rs = [anatomy(points(Path(args.root) / "flights" / f"{args.case}-s{k}")) for k in range(args.seeds)]
    err, sd = np.array([r["err"] for r in rs]), np.array([r["sd"] for r in rs])
    print(f"{args.case}: {len(rs)} seeds; batch fit against the kernel: {max(r['batch_vs_kernel'] for r in rs):.1e} relative")
    print("residual correlation, lags 1-4, median (rows x, y, z):")
    for a, row in enumerate(np.median([r["rho"] for r in rs], axis=0)):
        print(f"  {'xyz'[a]}: " + " ".join(f"{v:+.3f}" for v in row))
    print("empirical sd of the error / median interval sd (Ix, Iy, Iz): "
          + " ".join(f"{v:.2f}" for v in np.std(err, 0) / np.median(sd, 0)))
    print("mean error / its sd (bias):                                " + " ".join(f"{v:+.2f}" for v in np.mean(err, 0) / np.std(err, 0)))
    print("score variance over the seeds / the sandwich's prediction, per axis row (Ix, Iy, Iz):")
    for a in range(3):
        emp = np.var([r["score"][a] for r in rs], axis=0)
        pred = np.median([r["predicted"][a] for r in rs], axis=0)
        print(f"  {'xyz'[a]} row: " + " ".join(f"{v:.2f}" for v in emp / pred))


if __name__ == "__main__":
    main()
