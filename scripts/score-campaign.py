#!/usr/bin/env python3
"""Score a `spaghetti run` of a synthetic campaign against its truth.json.

    scripts/score-campaign.py DATA OUT

DATA is a campaign made by `spaghetti synth` (it holds truth.json), OUT the
folder `spaghetti run --data DATA --out OUT` wrote. Prints, in the units the
issues use:

- zeta's relative error and whether its 95 % interval holds the truth;
- the largest critical-length error (l) over the runs that buckle in both;
- per nominal speed, each run's measured speed error (%, summary.csv's
  `speed_mm_s` against the truth's); at the slowest, how much slower than
  the true length the measured one grows (%: the least-squares slope of
  one on the other over the frames longer than 10 mm, before the stop);
- straight frames (truth energy under 0.005 B/l, 1 to 6 l long): how many,
  how many measured more than 0.005 B/l off, and the worst (B/l);
- bent frames (truth energy over 0.05 B/l): RMS relative energy error;
- at the fastest speed, the frames between the true critical length and the
  stop: RMS relative energy error over all, and over those not flagged
  `basis_limited`;
- the frames from 0.5 to 2 l (issue 30's curved-tip target), by quarter
  bending length: RMS and mean relative energy error, mean absolute error
  (B/l); then over all of them, and over those whose exposure misses the
  simulator's first step (t* from 1 to 1 + dt, synth.toml's
  `[simulation] dt`). There the initial arc, which no later state keeps,
  relaxes within the step: a frame exposed across it blends shapes whose
  energies differ up to fivefold, and no image holds the energy at its
  centre. Of those, how many are within 1.96 of their `energy_se_n_mm`,
  and the RMS error over those whose standard error is under 5 % of their
  energy;
- the frames from 2 to 4 l before the stop (near straight on a curved
  wire, where an arc the noise chose showed): RMS and worst relative
  energy error.

The campaigns of issue 16's items 2 and 3 were made from data-samples'
synth.toml: item 2 with `fps = 60.0`, `exposure_s = 0.0166666`,
`kappa0_range = [0.04, 0.06]`, `repeats = 1`, `--seed 3`; item 3 with
`kappa0_range = [0.3, 0.5]`, `repeats = 3`, `speeds_mm_s = [90.0, 180.0,
360.0]`, `--seed 5`.
"""
import csv
import json
import math
import sys
import tomllib


def rms(values):
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else float("nan")


def slope(pairs):
    mx = sum(p[0] for p in pairs) / len(pairs)
    my = sum(p[1] for p in pairs) / len(pairs)
    sxx = sum((p[0] - mx) ** 2 for p in pairs)
    return sum((p[0] - mx) * (p[1] - my) for p in pairs) / sxx


def speeds_and_growth(truth, out, summary):
    """Each run's speed error by nominal speed; the slowest runs' length growth."""
    by_speed = {}
    for r in truth["runs"]:
        row = summary.get(r["run_id"])
        if row and row["speed_mm_s"]:
            err = 100 * (float(row["speed_mm_s"]) / r["speed_mm_s"] - 1)
            by_speed.setdefault(r["nominal_speed_mm_s"], []).append(err)
    for u in sorted(by_speed):
        print(f"speed at {u:g} mm/s: errors " + ", ".join(f"{e:+.2f}" for e in by_speed[u]) + " %")
    slowest = min(r["nominal_speed_mm_s"] for r in truth["runs"])
    growth = []
    for r in truth["runs"]:
        if r["nominal_speed_mm_s"] != slowest:
            continue
        frames = {f["frame"]: f for f in r["frames"]}
        try:
            rows = list(csv.DictReader(open(f"{out}/runs/{r['run_id']}/timeseries.csv")))
        except FileNotFoundError:
            continue
        pairs = [(frames[int(x["frame"])]["length_mm"], float(x["length_mm"])) for x in rows
                 if x["length_mm"] and float(x["time_s"]) <= r["stop_time_s"]
                 and frames[int(x["frame"])]["length_mm"] > 10]
        if len(pairs) > 2:
            growth.append(100 * (slope(pairs) - 1))
    print(f"length growth at {slowest:g} mm/s: " + ", ".join(f"{g:+.2f}" for g in growth) + " %")


def main(data, out):
    truth = json.load(open(f"{data}/truth.json"))
    b = truth["bending_rigidity_n_mm2"]
    friction = json.load(open(f"{out}/friction.json"))
    zeta, zeta_true = friction["zeta_pa_s"], truth["zeta_pa_s"]
    lo, hi = friction["fit"]["interval_95_pa_s"] if friction.get("fit") else (math.nan, math.nan)
    print(f"zeta {zeta:.4f} Pa s ({100 * (zeta / zeta_true - 1):+.3f} %), "
          f"interval {lo:.4f} to {hi:.4f}, holds the truth: {lo <= zeta_true <= hi}")

    summary = {r["run_id"]: r for r in csv.DictReader(open(f"{out}/summary.csv"))}
    lcr = [abs(float(summary[r["run_id"]]["critical_length_star"]) - r["critical_length_star"])
           for r in truth["runs"]
           if r["critical_length_star"] and summary.get(r["run_id"], {}).get("critical_length_star")]
    print(f"critical length: largest error {max(lcr) if lcr else math.nan:.3f} l over {len(lcr)} runs")
    speeds_and_growth(truth, out, summary)

    straight, bent, after, after_unflagged = [], [], [], []
    short, short_steady, short_se, mid = {}, [], [], []
    setup = tomllib.load(open(f"{data}/setup.toml", "rb"))
    exposure = setup["camera"].get("exposure_s", 1.0 / setup["camera"]["fps"])
    try:
        dt = tomllib.load(open(f"{data}/synth.toml", "rb"))["simulation"]["dt"]
    except (FileNotFoundError, KeyError):
        dt = 0.05
    fastest = max(r["nominal_speed_mm_s"] for r in truth["runs"])
    for run in truth["runs"]:
        frames = {f["frame"]: f for f in run["frames"]}
        l = run["bending_length_mm"]
        try:
            rows = list(csv.DictReader(open(f"{out}/runs/{run['run_id']}/timeseries.csv")))
        except FileNotFoundError:
            continue
        for row in rows:
            f = frames.get(int(row["frame"]))
            if f is None or row["energy_n_mm"] == "":
                continue
            e, e_true, length = float(row["energy_n_mm"]), f["energy_n_mm"], f["length_mm"] / l
            if 1 <= length <= 6 and e_true * l / b < 0.005:
                straight.append(abs(e - e_true) * l / b)
            elif e_true * l / b > 0.05:
                bent.append((e - e_true) / e_true)
            if 2.0 <= length <= 4.0 and e_true > 0 and f["time_s"] <= run["stop_time_s"]:
                mid.append((e - e_true) / e_true)
            if 0.5 <= length <= 2.0 and e_true > 0:
                key = min(int((length - 0.5) / 0.25), 5)
                short.setdefault(key, []).append(((e - e_true) / e_true, (e - e_true) * l / b))
                half = 0.5 * exposure * run["speed_mm_s"] / l
                if length + half < 1.0 or length - half > 1.0 + dt:
                    short_steady.append((e - e_true) / e_true)
                    if row.get("energy_se_n_mm"):
                        se = float(row["energy_se_n_mm"])
                        short_se.append(((e - e_true) / e_true, se / e_true, se < 0.05 * e))
            lcr_true = run["critical_length_star"]
            if (run["nominal_speed_mm_s"] == fastest and lcr_true and length > lcr_true
                    and f["time_s"] <= run["stop_time_s"]):
                err = (e - e_true) / e_true
                after.append(err)
                if "basis_limited" not in row["flag"]:
                    after_unflagged.append(err)
    over = sum(1 for s in straight if s > 0.005)
    print(f"straight frames: {over} of {len(straight)} over 0.005 B/l, "
          f"worst {max(straight) if straight else math.nan:.4f} B/l")
    print(f"bent frames: energy RMS relative error {100 * rms(bent):.1f} % over {len(bent)}")
    print(f"after buckling at {fastest:g} mm/s: {100 * rms(after):.1f} % RMS over {len(after)} frames, "
          f"{100 * rms(after_unflagged):.1f} % over the {len(after_unflagged)} not flagged basis_limited")
    for key in sorted(short):
        rel = [v[0] for v in short[key]]
        print(f"  L {0.5 + 0.25 * key:.2f}-{0.75 + 0.25 * key:.2f} l: {len(rel)} frames, energy "
              f"{100 * rms(rel):.1f} % RMS, mean {100 * sum(rel) / len(rel):+.1f} %, "
              f"mean abs {sum(v[1] for v in short[key]) / len(rel):+.4f} B/l")
    every = [v[0] for vs in short.values() for v in vs]
    print(f"0.5-2 l: energy {100 * rms(every):.1f} % RMS over {len(every)} frames")
    print(f"0.5-2 l, exposure clear of the first step (t* 1 to {1 + dt:g}): energy "
          f"{100 * rms(short_steady):.1f} % RMS over {len(short_steady)} frames")
    if short_se:
        covered = sum(1 for err, se, _ in short_se if abs(err) <= 1.96 * se)
        sure = [err for err, _, small in short_se if small]
        print(f"  within 1.96 standard errors: {covered} of {len(short_se)}; "
              f"standard error under 5 %: {len(sure)} frames, energy {100 * rms(sure):.1f} % RMS")
    if mid:
        print(f"2-4 l (before the stop): energy {100 * rms(mid):.1f} % RMS over {len(mid)} frames, "
              f"worst {100 * max(abs(v) for v in mid):.0f} %")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
