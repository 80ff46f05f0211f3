#!/usr/bin/env python3
"""magloc's transforms against pyts, on the same windows, in one run.

Runs the criterion benchmark `cargo bench -p magloc-shared --bench transforms`
(unless --no-cargo, which reuses its last results), then times pyts (+ scipy
for the canberra recurrence plot, which pyts does not offer) on the same 20
real windows: the paper's 12-channel stack (RP canberra, GASF, GADF, MTF
Q=8 of x, y, z) of a 7 s window at 50 Hz (350 samples) reduced to 32 x 32.
pyts is timed two ways: one call per window (how a streaming localiser uses
it) and one call for all 20 windows at once (numba's best case). Everything is
single-threaded (NUMBA_NUM_THREADS=1). Prints a Markdown table.

Usage: python3 tools/bench_vs_pyts.py [--no-cargo] [--data DIR]
"""
import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from pyts.approximation import PiecewiseAggregateApproximation  # noqa: E402
from pyts.image import GramianAngularField, MarkovTransitionField  # noqa: E402
from scipy.spatial.distance import cdist  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
WINDOW, STEP, WINDOWS, SIZE, FIRST = 350, 50, 20, 32, 2000  # as in shared/benches/transforms.rs
IPIN = "ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)/IPIN2023_T3_TrainingTrial01_repetition01.txt"


def windows(data):
    rows = []
    with open(os.path.join(data, IPIN), encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("MAGN;"):
                p = line.split(";")
                rows.append([float(p[3]), float(p[4]), float(p[5])])
    m = np.array(rows)
    return np.stack([m[FIRST + w * STEP : FIRST + w * STEP + WINDOW] for w in range(WINDOWS)])  # (20, 350, 3)


PAA = PiecewiseAggregateApproximation(window_size=None, output_size=SIZE, overlapping=False)
GASF = GramianAngularField(image_size=SIZE, sample_range=(-1, 1), method="summation")
GADF = GramianAngularField(image_size=SIZE, sample_range=(-1, 1), method="difference")
MTF = MarkovTransitionField(image_size=SIZE, n_bins=8, strategy="quantile")


def stack(series):
    """12-channel images of `series`, shape (k, 350): k windows x 3 projections."""
    reduced = PAA.fit_transform(series)
    rp = []
    for r in reduced:
        d = cdist(r[:, None], r[:, None], metric="canberra")
        m = d.max()
        rp.append(np.ones_like(d) if m == 0 else 1.0 - d / m)
    return np.stack(rp), GASF.fit_transform(series), GADF.fit_transform(series), MTF.fit_transform(series)


def time_it(fn, seconds=3.0):
    fn()  # numba JIT and caches
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(times) < 5:
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def criterion_ns(group, name):
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    path = os.path.join(target, "criterion", group, name, "new", "estimates.json")
    with open(path) as f:
        return json.load(f)["median"]["point_estimate"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-cargo", action="store_true", help="reuse the last criterion results")
    ap.add_argument("--data", default=os.environ.get("MAGLOC_DATA", os.path.join(ROOT, "..", "shared", "data")))
    args = ap.parse_args()
    env = dict(os.environ, MAGLOC_DATA=os.path.abspath(args.data))
    if not args.no_cargo:
        subprocess.run(
            ["cargo", "bench", "-p", "magloc-shared", "--bench", "transforms", "--", "--noplot", "stack12"],
            cwd=ROOT, env=env, check=True,
        )
    w = windows(args.data)
    per_window = [w[i].T.copy() for i in range(WINDOWS)]  # each (3, 350)
    batch = np.concatenate(per_window)  # (60, 350)
    t_single = time_it(lambda: [stack(x) for x in per_window]) / WINDOWS
    t_batch = time_it(lambda: stack(batch)) / WINDOWS
    rows = [("pyts + scipy, one call per window (f64)", t_single), ("pyts + scipy, 20 windows per call (f64)", t_batch)]
    for label in ("f32", "f64"):
        rows.append((f"magloc-shared ({label})", criterion_ns("stack12_350_to_32", label) * 1e-9 / WINDOWS))
    best_pyts = min(t_single, t_batch)
    print()
    print("| implementation | per window | windows/s | vs pyts batch | vs pyts per window |")
    print("|---|---:|---:|---:|---:|")
    for name, t in rows:
        print(f"| {name} | {t * 1e6:,.0f} us | {1 / t:,.0f} | {t_batch / t:.1f}x | {t_single / t:.1f}x |")
    ours = min(t for n, t in rows if n.startswith("magloc"))
    print(f"\nmagloc's best is {best_pyts / ours:.1f}x pyts' best; goal 20x.", file=sys.stderr)


if __name__ == "__main__":
    main()
