#!/usr/bin/env python3
"""How often runs whose standard errors understate their errors make up a
nozzle tilt: nine runs on an upright nozzle, stated errors 0.05 to 0.4
(degrees), each run holding an error of its own of `tau` that its stated
error does not see. A tilt is made up when the combined slope stands 3 of
its standard errors out. Combined three ways: the weighted median with the
weighted mean's error inflated by the scatter and by sqrt(pi / 2) (the
nozzle's within-run `combine`, once also its across-run one), the
DerSimonian-Laird random-effects mean with its own error, and with Knapp
and Hartung's error where the scatter makes it larger
(`stats::random_effects_mean`). Also how often 1.96 errors cover the truth.

    python3 scripts/combine-runs.py [SETS]

docs/benchmarks.md, session 22. Needs numpy.
"""
import sys

import numpy as np


def weighted_median(x, w):
    order = np.argsort(x)
    x, w = x[order], w[order]
    below = np.cumsum(w)
    half = 0.5 * below[-1]
    i = int(np.searchsorted(below, half))
    if below[i] == half and i + 1 < len(x):
        return 0.5 * (x[i] + x[i + 1])
    return x[i]


def by_median(x, se):
    w = 1 / se**2
    centre = weighted_median(x, w)
    inflation = max(1.0, np.sum(w * (x - centre) ** 2) / (len(x) - 1))
    return centre, np.sqrt(np.pi / 2 * inflation / w.sum())


def random_effects(x, se, knapp_hartung):
    w = 1 / se**2
    mean = np.sum(w * x) / w.sum()
    q = np.sum(w * (x - mean) ** 2)
    scale = w.sum() - np.sum(w * w) / w.sum()
    tau2 = max(0.0, (q - (len(x) - 1)) / scale)
    w = 1 / (se**2 + tau2)
    mean = np.sum(w * x) / w.sum()
    spread = np.sum(w * (x - mean) ** 2) / (len(x) - 1)
    factor = max(spread, 1.0) if knapp_hartung else 1.0
    return mean, np.sqrt(factor / w.sum())


def main(sets):
    rng = np.random.default_rng(1)
    se = 0.05 + 0.35 * np.arange(9) / 8
    ways = {
        "weighted median": by_median,
        "DerSimonian-Laird": lambda x, s: random_effects(x, s, False),
        "with Knapp-Hartung": lambda x, s: random_effects(x, s, True),
    }
    print(f"{'tau (deg)':>9} {'combined by':>20} {'made up (%)':>12} {'1.96 covers (%)':>16}")
    for tau in [0.0, 0.1, 0.2, 0.4]:
        draws = [se * rng.standard_normal(9) + tau * rng.standard_normal(9) for _ in range(sets)]
        for name, way in ways.items():
            t = np.array([abs(m) / e for m, e in (way(x, se) for x in draws)])
            print(f"{tau:9.1f} {name:>20} {100 * np.mean(t >= 3):12.2f} {100 * np.mean(t <= 1.96):16.1f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)
