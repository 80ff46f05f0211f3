#!/usr/bin/env python3
"""Golden vectors for magloc's image transforms, computed with pyts and scipy.

The references are the libraries themselves, never magloc's own output:
  PAA   pyts.approximation.PiecewiseAggregateApproximation(window_size=None,
        output_size=S, overlapping=...)
  RP    PAA (pyts) to S points, time-delay vectors by plain indexing,
        scipy.spatial.distance.cdist(metric), then the paper's
        RP = 1 - d / max(d) (all ones when max(d) == 0). For euclidean with
        dimension 1 the distances are also checked against pyts' RecurrencePlot.
  GASF/GADF  pyts.image.GramianAngularField(image_size=S, sample_range=(-1, 1))
  MTF   pyts.image.MarkovTransitionField(image_size=S, n_bins=Q, strategy='quantile')

Inputs: seeded random windows, windows of real magnetometer recordings from
../shared/data (IPIN 2023 MAGN records, Aalto robot magnetometer CSVs), a
constant window and two-valued windows.

Usage: python3 tools/golden.py [--data DIR] [--output tests/fixtures/golden.json]
"""
import argparse
import json
import os
import sys
import warnings

import numpy as np
import pyts
import scipy
from pyts.approximation import PiecewiseAggregateApproximation
from pyts.image import GramianAngularField, MarkovTransitionField, RecurrencePlot
from scipy.spatial.distance import cdist

METRICS = ["euclidean", "sqeuclidean", "canberra", "braycurtis", "chebyshev", "cityblock"]
IPIN = "ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)"


def ipin_magn(data, name, start, n):
    """n consecutive MAGN readings (x, y, z in uT) from an IPIN logfile."""
    path = os.path.join(data, IPIN, name)
    rows = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("MAGN;"):
                p = line.strip().split(";")
                rows.append([float(p[3]), float(p[4]), float(p[5])])
    if len(rows) < start + n:
        sys.exit(f"{path}: only {len(rows)} MAGN records, need {start + n}")
    return np.array(rows[start : start + n])


def aalto_mag(data, sensor, seq, start, n):
    path = os.path.join(data, "aalto-solin2018-robot-magnetic/data", sensor, f"{seq}-mag.csv")
    m = np.loadtxt(path, delimiter=",")
    return m[start : start + n]


def rp_reference(x, size, metric, dimension, delay):
    xp = PiecewiseAggregateApproximation(window_size=None, output_size=size, overlapping=False).fit_transform(
        x[None, :]
    )[0]
    t = size - (dimension - 1) * delay
    traj = np.stack([xp[np.arange(t) + k * delay] for k in range(dimension)], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = cdist(traj, traj, metric=metric)
    if np.isnan(d).any():
        return None  # scipy leaves 0/0 undefined for braycurtis; not a golden case
    if metric == "euclidean" and dimension == 1:
        d_pyts = RecurrencePlot(dimension=1).fit_transform(xp[None, :])[0]
        assert np.allclose(d, d_pyts, rtol=1e-12, atol=1e-12), "pyts and scipy disagree"
    m = d.max()
    return np.ones_like(d) if m == 0 else 1.0 - d / m


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--data", default=os.environ.get("MAGLOC_DATA", os.path.join(here, "..", "..", "shared", "data")))
    ap.add_argument("--output", default=os.path.join(here, "..", "tests", "fixtures", "golden.json"))
    args = ap.parse_args()

    rng = np.random.default_rng(20211)
    series = {}
    series["random_normal_350"] = rng.normal(0.0, 1.0, 350)
    series["random_uniform_97"] = rng.uniform(-3.0, 5.0, 97)
    series["random_walk_500"] = np.cumsum(rng.normal(0.0, 0.3, 500)) + 40.0
    series["constant_350"] = np.full(350, 42.5)
    series["two_valued_350"] = np.where(rng.uniform(size=350) < 0.3, -12.0, 31.0)
    series["two_valued_alternating_64"] = np.tile([1.5, -0.5], 32)
    series["short_equal_32"] = rng.normal(0.0, 2.0, 32)
    m = ipin_magn(args.data, "IPIN2023_T3_TrainingTrial01_repetition01.txt", 2000, 350)
    series["ipin_t01r01_x"] = m[:, 0]
    series["ipin_t01r01_z"] = m[:, 2]
    series["ipin_t01r01_norm"] = np.sqrt((m**2).sum(axis=1))
    m = ipin_magn(args.data, "IPIN2023_T3_TrainingTrial21_repetition02.txt", 5000, 500)
    series["ipin_t21r02_y"] = m[:, 1]
    m = aalto_mag(args.data, "invensense", 1, 1000, 350)
    series["aalto_invensense1_norm"] = np.sqrt((m**2).sum(axis=1))
    series["aalto_invensense1_xy"] = np.sqrt((m[:, :2] ** 2).sum(axis=1))

    # The board's readings are f32: every input is rounded to f32 first, so
    # the f64 references below are exact answers for the inputs both the
    # f64 and the f32 paths of magloc see.
    series = {k: np.asarray(v, dtype=np.float32).astype(np.float64) for k, v in series.items()}

    cases = []

    def add(name, method, x, expected, **params):
        cases.append(dict(name=name, method=method, series=name.split("/")[0],
                          expected=[float(v) for v in np.asarray(expected).ravel()], **params))

    for sname, x in series.items():
        n = len(x)
        real = sname.startswith(("ipin", "aalto"))
        # Every transform at a small side; the board's side (32) on real windows.
        sizes = sorted({s for s in (16, 7) if s <= n} | ({n} if n <= 64 else set()) | ({32} if real else set()))
        for s in sorted(set(sizes) | {1}):
            for overlapping in (False, True):
                e = PiecewiseAggregateApproximation(window_size=None, output_size=s, overlapping=overlapping)
                add(f"{sname}/paa{s}{'o' if overlapping else ''}", "paa", x, e.fit_transform(x[None, :])[0],
                    size=s, overlapping=overlapping)
        for s in [v for v in sizes if v >= 2]:
            for method in ("summation", "difference"):
                e = GramianAngularField(image_size=s, sample_range=(-1, 1), method=method)
                add(f"{sname}/{method[:4]}{s}", "gasf" if method == "summation" else "gadf", x,
                    e.fit_transform(x[None, :])[0], size=s)
            for q in ((8,) if s == 32 else (2, 4, 8, 16)):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    e = MarkovTransitionField(image_size=s, n_bins=q, strategy="quantile")
                    add(f"{sname}/mtf{s}q{q}", "mtf", x, e.fit_transform(x[None, :])[0], size=s, bins=q)
            for metric in (("canberra", "euclidean") if s == 32 else METRICS):
                for dim, delay in ((1, 1), (3, 2)):
                    if s - (dim - 1) * delay < 1:
                        continue
                    r = rp_reference(x, s, metric, dim, delay)
                    if r is None:
                        continue
                    add(f"{sname}/rp{s}-{metric}-d{dim}t{delay}", "rp", x, r, size=s, metric=metric,
                        dimension=dim, time_delay=delay)

    out = dict(
        generator="tools/golden.py",
        versions=dict(pyts=pyts.__version__, scipy=scipy.__version__, numpy=np.__version__),
        series={k: [float(v) for v in x] for k, x in series.items()},
        cases=cases,
    )
    os.makedirs(os.path.dirname(args.output), exist_ok=True)
    tmp = args.output + ".tmp"
    with open(tmp, "w") as f:
        json.dump(out, f, separators=(",", ":"))
    os.replace(tmp, args.output)
    print(f"{len(cases)} cases -> {args.output}")


if __name__ == "__main__":
    main()
