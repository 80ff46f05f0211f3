#!/usr/bin/env python3
"""Where an IPIN walk's heading error comes from: the compass or the gyroscope.

For each IPIN logfile, over every 10 s stretch (one a second) from the first
reference point on in which the ground truth (the POSI points, linearly
interpolated) moves at least 2 m, the signed angle from the true direction
of travel to the mean heading of the phone's forward axis (+y, the top of
the screen), by two headings:

- the phone's own orientation (its AHRS records: a fused heading that the
  magnetometer pulls toward magnetic north, as ours does);
- the gyroscope alone: the world-vertical rate (the AHRS's tilt) integrated
  from the first reference point, with the one constant offset that fits
  the walk best (the circular mean of its errors: an oracle start heading,
  which no board has; it says what the gyroscope alone gets wrong);
- the walking direction from the acceleration: the principal axis of the
  stretch's world-frame horizontal acceleration (through the AHRS), its
  sign the one nearer the phone's forward axis (a phone turned in the hand
  would show here as a heading that the acceleration does not share).

Prints a Markdown row a walk: stretches, the AHRS heading's median |error|
and its mean (signed) error over the walk, the gyroscope's median |error|
about its best offset, and the acceleration's axis's median |error|; then
the pooled medians and p90.

    tools/heading_sources.py LOGFILE...
"""
import math
import sys

import numpy as np


def load(path):
    """The GYRO, ACCE, AHRS and POSI records of one IPIN logfile."""
    gyro, acce, ahrs, posi = [], [], [], []
    for line in open(path):
        p = line.strip().split(";")
        if p[0] == "ACCE":
            acce.append([float(p[1])] + [float(x) for x in p[3:6]])
        elif p[0] == "GYRO":
            gyro.append([float(p[1])] + [float(x) for x in p[3:6]])
        elif p[0] == "AHRS":
            ahrs.append([float(p[1])] + [float(x) for x in p[6:9]])
        elif p[0] == "POSI":
            posi.append([float(p[1]), float(p[3]), float(p[4])])
    return np.array(gyro), np.array(acce), np.array(ahrs), np.array(posi)


def rotation(q):
    """Device-to-world rotation of Android's rotation vector (x, y, z)."""
    x, y, z = q
    w = math.sqrt(max(0.0, 1.0 - x * x - y * y - z * z))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def circular_mean(a):
    return math.atan2(np.sin(a).mean(), np.cos(a).mean())


def walk(path):
    """Signed errors (radians) of the AHRS heading, the gyroscope's and the
    acceleration's axis."""
    gyro, acce, ahrs, posi = load(path)
    lat0, lon0 = posi[0, 1], posi[0, 2]
    x = (posi[:, 2] - lon0) * 111320.0 * math.cos(math.radians(lat0))
    y = (posi[:, 1] - lat0) * 110540.0
    t = gyro[:, 0]
    q = np.stack([np.interp(t, ahrs[:, 0], ahrs[:, i]) for i in (1, 2, 3)], 1)
    rate = np.empty(len(t))
    forward = np.empty(len(t))
    for i in range(len(t)):
        r = rotation(q[i])
        rate[i] = (r @ gyro[i, 1:])[2]
        forward[i] = math.atan2(r[1, 1], r[0, 1])
    ta = acce[:, 0]
    qa = np.stack([np.interp(ta, ahrs[:, 0], ahrs[:, i]) for i in (1, 2, 3)], 1)
    horizontal = np.empty((len(ta), 2))
    forward_a = np.empty(len(ta))
    for i in range(len(ta)):
        r = rotation(qa[i])
        horizontal[i] = (r @ acce[i, 1:])[:2]
        forward_a[i] = math.atan2(r[1, 1], r[0, 1])
    dt = np.diff(t, prepend=t[0])
    start = np.searchsorted(t, posi[0, 0])
    integrated = np.cumsum(rate * dt)
    integrated -= integrated[start]
    e_ahrs, e_gyro, e_axis = [], [], []
    t0 = posi[0, 0]
    while t0 + 10.0 <= posi[-1, 0]:
        x0, y0 = np.interp(t0, posi[:, 0], x), np.interp(t0, posi[:, 0], y)
        x1, y1 = np.interp(t0 + 10.0, posi[:, 0], x), np.interp(t0 + 10.0, posi[:, 0], y)
        if math.hypot(x1 - x0, y1 - y0) >= 2.0:
            truth = math.atan2(y1 - y0, x1 - x0)
            s = (t >= t0) & (t < t0 + 10.0)
            e_ahrs.append(wrap(circular_mean(forward[s]) - truth))
            e_gyro.append(wrap(circular_mean(integrated[s]) - truth))
            sa = (ta >= t0) & (ta < t0 + 10.0)
            h = horizontal[sa] - horizontal[sa].mean(0)
            axis = np.linalg.eigh(h.T @ h)[1][:, 1]
            along = math.atan2(axis[1], axis[0])
            if abs(wrap(along - circular_mean(forward_a[sa]))) > math.pi / 2:
                along = wrap(along + math.pi)
            e_axis.append(wrap(along - truth))
        t0 += 1.0
    e_gyro = np.array(e_gyro)
    e_gyro = np.array([wrap(e - circular_mean(e_gyro)) for e in e_gyro])
    return np.array(e_ahrs), e_gyro, np.array(e_axis)


def main():
    paths = sys.argv[1:]
    if not paths:
        sys.exit(__doc__)
    deg = np.degrees
    print("| walk | stretches | AHRS: median abs error | AHRS: mean error | gyroscope about its best offset: median abs error | acceleration's axis: median abs error |")
    print("|---|---:|---:|---:|---:|---:|")
    pooled_a, pooled_g, pooled_x = [], [], []
    for p in paths:
        a, g, x = walk(p)
        name = p.rsplit("/", 1)[-1].removesuffix(".txt").replace("IPIN2023_T3_Training", "")
        print(f"| {name} | {len(a)} | {deg(np.median(abs(a))):.1f} deg | {deg(circular_mean(a)):+.1f} deg | {deg(np.median(abs(g))):.1f} deg | {deg(np.median(abs(x))):.1f} deg |")
        pooled_a.extend(abs(a))
        pooled_g.extend(abs(g))
        pooled_x.extend(abs(x))
    print(f"| all | {len(pooled_a)} | {deg(np.median(pooled_a)):.1f} deg (p90 {deg(np.percentile(pooled_a, 90)):.1f}) | | {deg(np.median(pooled_g)):.1f} deg (p90 {deg(np.percentile(pooled_g, 90)):.1f}) | {deg(np.median(pooled_x)):.1f} deg (p90 {deg(np.percentile(pooled_x, 90)):.1f}) |")


if __name__ == "__main__":
    main()
