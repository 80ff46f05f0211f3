#!/usr/bin/env python3
"""Dead reckoning's heading against the truth's, from `magloc localise --csv`.

Over every stretch of 10 s in which the truth moved at least 2 m: the signed
angle from the true displacement to dead reckoning's (positive: dead
reckoning turned anticlockwise of the truth), and the ratio of their
lengths. Per walk: the median of |angle|, the mean of the signed angle over
the walk's first and second halves; with --along, the signed angle of each
successive 10 s stretch with the true position it starts at.

    magloc localise --config configs/ipin-floor0.toml --seeds 1 --csv P.csv
    tools/heading.py P.csv [--along TRACE]
"""
import csv
import math
import sys
from collections import defaultdict


def stretches(v, step):
    """(start time, signed angle in degrees, length ratio, start) of 10 s stretches."""
    out = []
    i = 0
    while i < len(v):
        j = i
        while j < len(v) and v[j][0] - v[i][0] < 10.0:
            j += 1
        if j == len(v):
            break
        a, b = v[i], v[j]
        tx, ty = b[3] - a[3], b[4] - a[4]
        dx, dy = b[1] - a[1], b[2] - a[2]
        if math.hypot(tx, ty) >= 2.0 and math.hypot(dx, dy) > 0.0:
            e = math.degrees(math.atan2(dx * ty - dy * tx, dx * tx + dy * ty))
            out.append((a[0], -e, math.hypot(dx, dy) / math.hypot(tx, ty), (a[3], a[4])))
        i += step if step else 1
    return out


def median(x):
    x = sorted(x)
    return x[len(x) // 2] if x else float("nan")


def main():
    path = sys.argv[1]
    along = sys.argv[sys.argv.index("--along") + 1] if "--along" in sys.argv else None
    walks = defaultdict(list)
    for r in csv.DictReader(open(path)):
        walks[r["trace"]].append(
            tuple(float(r[k]) for k in ("t", "dr_x", "dr_y", "true_x", "true_y"))
        )
    every = []
    for name, v in walks.items():
        s = stretches(v, 0)
        if not s:
            continue
        h = len(s) // 2
        first = sum(e for _, e, _, _ in s[:h]) / max(h, 1)
        second = sum(e for _, e, _, _ in s[h:]) / max(len(s) - h, 1)
        print(
            f"{name}: {len(s)} stretches, |angle| median {median([abs(e) for _, e, _, _ in s]):.1f} deg, "
            f"signed mean {first:+.1f} (first half) {second:+.1f} (second half), "
            f"length ratio median {median([r for _, _, r, _ in s]):.2f}"
        )
        every += s
    a = sorted(abs(e) for _, e, _, _ in every)
    print(
        f"all: {len(a)} stretches, |angle| median {median(a):.1f} deg, p90 {a[int(0.9 * len(a))]:.1f} deg, "
        f"length ratio median {median([r for _, _, r, _ in every]):.2f}"
    )
    if along:
        print(" ".join(f"{e:+.0f}@({p[0]:.0f},{p[1]:.0f})" for _, e, _, p in stretches(walks[along], 10)))


if __name__ == "__main__":
    main()
