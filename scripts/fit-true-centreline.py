#!/usr/bin/env python3
"""Fit clamped-free modes to a synthetic campaign's true centrelines.

    scripts/fit-true-centreline.py DATA RUN_ID [L_MIN L_MAX]

DATA is a campaign made by `spaghetti synth` (truth.json, setup.toml). For
each frame of RUN_ID between L_MIN and L_MAX bending lengths (default 1 to
2), the true centreline of each view (truth.json's `cols`, one per row) is
fitted by least squares with 1, 2 and 3 cantilever modes, and the energy
B/2 * integral of y''^2 dx summed over the views is printed (B/l) beside
the truth's: whether the mode basis can hold the shape, free of the
camera's noise, blur and pixels (docs/benchmarks.md, session 16).
"""
import json
import sys
import tomllib

import numpy as np

BETAS = [1.8751040687119611, 4.6940911329739, 7.854757438237613]


def phi(n, xi, d=0):
    b = BETAS[n]
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    if d == 0:
        return np.cosh(b * xi) - np.cos(b * xi) - s * (np.sinh(b * xi) - np.sin(b * xi))
    if d == 1:
        return b * (np.sinh(b * xi) + np.sin(b * xi) - s * (np.cosh(b * xi) - np.cos(b * xi)))
    return b * b * (np.cosh(b * xi) + np.cos(b * xi) - s * (np.sinh(b * xi) + np.sin(b * xi)))


def energy(frame, views, b, modes):
    e = 0.0
    for v, tv in zip(views, frame["views"]):
        cols = np.array(tv["cols"])
        rows = tv["first_row"] + np.arange(len(cols))
        x = (rows - v["nozzle_px"][1]) * v["mm_per_px"]
        y = (cols - v["nozzle_px"][0]) * v["mm_per_px"]
        keep = x > 0
        x, y = x[keep], y[keep]
        if len(x) < 3 * modes:
            return float("nan")
        xt = x.max() + 0.5 * v["mm_per_px"]
        design = np.stack([phi(n, x / xt) for n in range(modes)], 1)
        a, *_ = np.linalg.lstsq(design, y, rcond=None)
        xs = np.linspace(0.0, xt, 2000)
        ypp = sum(a[n] * phi(n, xs / xt, 2) for n in range(modes)) / xt**2
        e += 0.5 * b * np.trapezoid(ypp**2, xs)
    return e


def main(data, run_id, lo, hi):
    truth = json.load(open(f"{data}/truth.json"))
    setup = tomllib.load(open(f"{data}/setup.toml", "rb"))
    views = setup["camera"]["view"]
    b = truth["bending_rigidity_n_mm2"]
    run = next(r for r in truth["runs"] if r["run_id"] == run_id)
    l = run["bending_length_mm"]
    for f in run["frames"]:
        length = f["length_mm"] / l
        if lo <= length <= hi:
            fits = " ".join(f"{m} modes {energy(f, views, b, m) * l / b:.4f}" for m in (1, 2, 3))
            print(f"frame {f['frame']}: L {length:.2f} l, truth {f['energy_n_mm'] * l / b:.4f} B/l, {fits}")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 5):
        sys.exit(__doc__)
    lo, hi = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) == 5 else (1.0, 2.0)
    main(sys.argv[1], sys.argv[2], lo, hi)
