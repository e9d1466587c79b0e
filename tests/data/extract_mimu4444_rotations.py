#!/usr/bin/env python3
"""Provenance of mimu4444_rotations.csv.gz (tests of `vgyro align`).

Source: the shared OpenShoe MIMU4444 record exp_1_counts.csv.gz (Carlsson, Skog, Jalden 2021, MIT licence,
github hcarlsso/Self-Calibration-Inertial-Sensor-Arrays-BCD.jl commit 2f2a8b1, see its README/LICENSE).
Kept: epochs where IMU 1's gyro vector exceeds 328 counts (20 deg/s, i.e. the board is rotating), every 3rd
of them; the 24 gyro columns only, raw int16 counts (deg/s = counts / 16.4), renamed imu<k>_<axis> in
each chip's own frame. No time column (the kept epochs are not uniform in time; alignment does not use it).
Usage: extract_mimu4444_rotations.py tests/data/mimu4444_exp1/exp_1_counts.csv.gz OUT.csv.gz
"""
import csv, gzip, math, sys

src, out = sys.argv[1], sys.argv[2]
with gzip.open(src, 'rt') as f, gzip.open(out, 'wt', compresslevel=9) as g:
    r = csv.reader(f)
    h = next(r)
    cols = [(k, a) for k in range(1, 9) for a in 'xyz']
    idx = [h.index('imu%d_gyro_%s' % c) for c in cols]
    g.write(','.join('imu%d_%s' % c for c in cols) + '\n')
    moving = 0
    for row in r:
        v = [int(row[i]) for i in idx]
        if math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) > 328:
            if moving % 3 == 0:
                g.write(','.join(str(x) for x in v) + '\n')
            moving += 1
