#!/usr/bin/env python3
"""Fit a naturally curved wire's true centrelines: its arc, fixed, plus modes.

    scripts/fit-natural-centreline.py DATA RUN_ID [L_MIN L_MAX]

DATA is a campaign made by `spaghetti synth` with a natural curvature
(`campaign.natural_curvature_range`; truth.json's `natural_curvature_star`).
For each frame of RUN_ID between L_MIN and L_MAX bending lengths (default
0.9 to 2.2), each view's true centreline (truth.json's `cols`) is fitted by
least squares as the run's true arc (its curvature and plane, fixed) plus 1,
2 and 3 modes, once with the plain cantilever modes `phi_n(x / x_T)` and
once with the modes bent along the arc (src/physics/bent.rs). The bending
energy of the 3-D centreline the two views' fits make (its exact curvature,
not the small-slope one) is printed as its error against the truth's (%):
whether the model can hold the shape, free of the camera's noise, blur and
pixels (docs/benchmarks.md, session 20).
"""
import importlib.util
import json
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

# The cantilever modes (phi and its first two derivatives), from the sibling script.
_spec = importlib.util.spec_from_file_location(
    "fit_true_centreline", Path(__file__).with_name("fit-true-centreline.py"))
_modes = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_modes)
phi = _modes.phi


def arc(x, k, d):
    """The arc's lateral offset w = (1 - sqrt(1 - (k x)^2)) / k and its derivatives."""
    c = np.sqrt(1.0 - (k * x) ** 2)
    return [(1.0 - c) / k, k * x / c, k / c**3][d]


def plain(n, x, x_t):
    return [phi(n, x / x_t, d) / x_t**d for d in range(3)]


def bent(n, x, k, x_t):
    """The mode bent along the arc: normal displacement over cos(theta), at height x."""
    s_t = math.asin(k * x_t) / k
    grid = np.linspace(0.0, s_t, 20001)
    delta = phi(n, grid / s_t, 1) / s_t

    def running(q):
        return np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(grid))])

    s = np.arcsin(np.clip(k * x, 0.0, 1.0 - 1e-12)) / k
    c_int = np.interp(s, grid, running(delta * np.cos(k * grid)))
    s_int = np.interp(s, grid, running(delta * np.sin(k * grid)))
    cos, sin = np.cos(k * s), np.sin(k * s)
    u = cos * c_int + sin * s_int
    du = k * (cos * s_int - sin * c_int) + phi(n, s / s_t, 1) / s_t
    big_n = du * cos + k * u * sin
    ddelta = phi(n, s / s_t, 2) / s_t**2
    return [u / cos, big_n / cos**3, ddelta / cos**3 + 3 * k * big_n * sin / cos**5]


def energy(frame, views, run, b, modes, bent_modes):
    l = run["bending_length_mm"]
    k = abs(run["natural_curvature_star"]) / l
    sign = math.copysign(1.0, run["natural_curvature_star"])
    angle = math.radians(run["plane_angle_deg"])
    fits = []
    for v, tv, proj in zip(views, frame["views"], (math.cos(angle), math.sin(angle))):
        cols = np.array(tv["cols"])
        rows = tv["first_row"] + np.arange(len(cols))
        x = (rows - v["nozzle_px"][1]) * v["mm_per_px"]
        y = (cols - v["nozzle_px"][0]) * v["mm_per_px"] * (-1 if v.get("mirrored") else 1)
        keep = x > 0
        x, y = x[keep], y[keep]
        x_t = x.max() + 0.5 * v["mm_per_px"]
        basis = [(lambda n, xs: bent(n, xs, k, x_t)) if bent_modes else (lambda n, xs: plain(n, xs, x_t))]
        design = np.stack([basis[0](n, x)[0] for n in range(modes)], 1)
        c = sign * proj
        a, *_ = np.linalg.lstsq(design, y - c * arc(x, k, 0), rcond=None)
        fits.append((x_t, c, a, basis[0]))
    xs = np.linspace(0.0, min(f[0] for f in fits), 2000)
    slopes = []
    for _, c, a, basis in fits:
        d1, d2 = c * arc(xs, k, 1), c * arc(xs, k, 2)
        for n in range(modes):
            _, p1, p2 = basis(n, xs)
            d1, d2 = d1 + a[n] * p1, d2 + a[n] * p2
        slopes.append((d1, d2))
    (y1, y2), (z1, z2) = slopes
    norm2 = 1 + y1**2 + z1**2
    curvature2 = ((y1 * z2 - z1 * y2) ** 2 + y2**2 + z2**2) / norm2**3
    return 0.5 * b * np.trapezoid(curvature2 * np.sqrt(norm2), xs)


def main(data, run_id, lo, hi):
    truth = json.load(open(f"{data}/truth.json"))
    views = tomllib.load(open(f"{data}/setup.toml", "rb"))["camera"]["view"]
    b = truth["bending_rigidity_n_mm2"]
    run = next(r for r in truth["runs"] if r["run_id"] == run_id)
    if not run.get("natural_curvature_star"):
        sys.exit(f"{run_id} has no natural curvature")
    l = run["bending_length_mm"]
    print(f"{run_id}: natural curvature {run['natural_curvature_star']:.3f} /l; energy error (%) "
          "of the true arc plus 1, 2, 3 modes")
    for f in run["frames"]:
        length = f["length_mm"] / l
        if lo <= length <= hi:
            e = f["energy_n_mm"]
            cells = [" ".join(f"{100 * (energy(f, views, run, b, m, kind) / e - 1):+6.1f}"
                              for m in (1, 2, 3)) for kind in (False, True)]
            print(f"frame {f['frame']}: L {length:.2f} l  plain {cells[0]}   bent {cells[1]}")


if __name__ == "__main__":
    if len(sys.argv) not in (3, 5):
        sys.exit(__doc__)
    lo, hi = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) == 5 else (0.9, 2.2)
    main(sys.argv[1], sys.argv[2], lo, hi)
