#!/usr/bin/env python3
"""The floor `magloc eval` says on an IPIN walk against its reference points.

IPIN's ground truth is sparse reference points (`POSI`, each with a floor).
Between two points on different floors the walker is on the stairs, and the
truth's floor is a convention: the nearer point's in time (`magloc import`'s).
This splits the windows of `magloc eval`'s predictions.csv into those between
two points on the same floor and those in transit between floors, gives the
share on the truth's floor in each, and, as a bound on any rule that says
the floor from the height alone, the share that the best pair of fixed
height thresholds chosen with hindsight on this very walk would get
(a bound, not a method: it reads the walk's ground truth).

    magloc eval --model W --input TRACE.txt --format ipin --seed 1 --output E
    tools/floors.py E/predictions.csv TRACE.txt
"""
import csv
import sys


def reference_points(path):
    """(time, floor) of each POSI record."""
    out = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.startswith("POSI;"):
                v = line.split(";")
                out.append((float(v[1]), int(v[5])))
    return out


def truth(points, t):
    """The nearer point's floor at `t`, and whether the walker is in transit
    between points on two floors (None outside the points' span)."""
    for (t0, f0), (t1, f1) in zip(points, points[1:]):
        if t0 <= t <= t1:
            return (f0 if t - t0 <= t1 - t else f1), f0 != f1
    return None


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    pred, trace = sys.argv[1], sys.argv[2]
    points = reference_points(trace)
    if len(points) < 2:
        sys.exit(f"{trace}: fewer than two POSI records")
    rows = []
    with open(pred, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            if r["floor"] == "" or r["height_m"] == "":
                continue
            tt = truth(points, float(r["t"]))
            if tt is not None:
                rows.append((float(r["height_m"]), int(r["floor"]), tt[0], tt[1]))
    if not rows:
        sys.exit(f"{pred}: no window with a floor and a height inside the points' span")
    floors = sorted({p[1] for p in points}, reverse=True)

    def share(sel, pick):
        n = [r for r in rows if sel(r)]
        ok = sum(1 for r in n if pick(r) == r[2])
        return ok, len(n)

    for name, sel in [
        ("between points on one floor", lambda r: not r[3]),
        ("in transit between floors", lambda r: r[3]),
        ("every window", lambda r: True),
    ]:
        ok, n = share(sel, lambda r: r[1])
        pct = 100.0 * ok / n if n else float("nan")
        print(f"{name}: {n} windows, on the truth's floor {ok} ({pct:.1f}%)")
    # The best fixed thresholds between consecutive floors, with hindsight.
    if len(floors) == 3:
        best = (0, None)
        grid = [x / 20.0 for x in range(-200, 21)]
        for a in grid:
            for b in grid:
                if b >= a:
                    continue
                pick = lambda r: floors[0] if r[0] > a else (floors[1] if r[0] > b else floors[2])
                ok, n = share(lambda r: True, pick)
                if ok > best[0]:
                    best = (ok, (a, b))
        ok, (a, b) = best
        print(
            f"the best fixed height thresholds with hindsight ({a:.2f} m, {b:.2f} m): "
            f"{ok} of {len(rows)} ({100.0 * ok / len(rows):.1f}%)"
        )


if __name__ == "__main__":
    main()
