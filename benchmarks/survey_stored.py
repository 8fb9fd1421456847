#!/usr/bin/env python3
"""Score the SAP6 cave-survey instruments' OWN stored calibrations on their calibration shots.

Provenance: the instruments' stored calibrations (<device>.cfg), applied as the instrument's
library applies them (furbrain/CircuitPython_mag_cal, the library whose tests/fixtures/SAP6 the
data come from), re-implemented here from reading that library; none of its code is copied.

The figure is the one survey users quote and the library's Calibration.accuracy computes: for
each same-direction group (8 shots, laser at one target, instrument rolled about the laser), the
spread of the laser direction in world coordinates, in degrees; then the mean over the groups.

Conventions verified against furbrain/CircuitPython_mag_cal at acf6b5fe (HEAD, 2024-03-13; the
commit the fixtures are taken from). Sensor.apply, Axes.fix_axes and RBF have had the same math
since the first commit 1fb675a (later commits only changed ulab workarounds), so the firmware
that wrote the .cfg files applied them this way too:
  * axes (mag_cal/axes.py): for device axis i, the string's i-th "+X"/"-Y"/... names the sensor
    axis and sign that feed it: device[i] = sign_i * raw[index_i].
  * order (mag_cal/sensor.py, Sensor.apply): fix axes, THEN subtract `centre` (centre is in
    device axes), then the RBF correction (if `rbfs` is non-empty), then multiply by `transform`
    as a row vector: out = v @ transform (transform is not symmetric after axis alignment).
  * RBF (sensor.py _apply_non_linear, mag_cal/rbf.py): s = transform[0][0];
    v[k] += rbf_k(s * v[k]) / s for each axis k, every axis using the uncorrected v;
    rbf(x) = sum_j p_j exp(-((x - c_j) / eps)^2), c = linspace(-1, 1, n), eps = 1.5 / n
    (n == 1: c = [0], eps = 0.5). Here n = 3 and the Y (roll axis) RBF is all zeros.
  * orientation (mag_cal/calibration.py, get_orientation_matrix): m = unit(mag), up = -unit(grav),
    east = unit(m x up), north = unit(up x east); the matrix rows are (east, north, up), so its
    column 1 (get_orientation_vector) is the device Y axis in world coordinates. Device Y is the
    laser: the mag chip's +Y and the accelerometer's -X, matching the data README.
  * figure (Calibration.accuracy): per group, np.std(vectors, axis=0, ddof=1), its Euclidean
    norm, then the mean over groups, then np.degrees (radians of a unit vector -> degrees).
  * groups: the library's tests use shots 8:16 and 16:24 (utils.read_fixture); here the CSV's
    `same_direction_A` / `same_direction_B` labels, which are exactly those shots.

Usage: python3 benchmarks/survey_stored.py data/sap6
"""
import csv
import json
import os
import sys

try:
    import numpy as np
except ImportError:
    sys.exit("survey_stored.py needs numpy (e.g. run it with /usr/bin/python3)")

GROUPS = ("same_direction_A", "same_direction_B")
CFG_OF = {"HC_improved": "HC"}  # second session of HC: no cfg of its own


def axes_matrix(axes):
    """3x3 M with device = M @ raw, from an axes string such as "-Y-X+Z"."""
    m = np.zeros((3, 3))
    for i in range(3):
        sign, letter = axes[2 * i], axes[2 * i + 1].upper()
        m[i, "XYZ".index(letter)] = -1.0 if sign == "-" else 1.0
    return m


def rbf(params, x):
    p = np.asarray(params, dtype=float).ravel()
    n = len(p)
    centres, eps = (np.zeros(1), 0.5) if n == 1 else (np.linspace(-1, 1, n), 1.5 / n)
    return np.exp(-(((x[:, None] - centres[None, :]) / eps) ** 2)) @ p


def apply_sensor(sensor, raw, linear=False):
    """Stored calibration of one sensor applied to (N,3) raw readings."""
    transform = np.array(sensor["transform"], dtype=float)
    v = raw @ axes_matrix(sensor["axes"]).T - np.array(sensor["centre"], dtype=float)
    if sensor["rbfs"] and not linear:
        s = transform[0, 0]
        v = v + np.column_stack([rbf(sensor["rbfs"][k], s * v[:, k]) / s for k in range(3)])
    return v @ transform


def unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def laser_directions(calib, mag, grav, linear=False):
    """Device Y (laser) axis in world (east, north, up) coordinates, one row per shot."""
    m = unit(apply_sensor(calib["mag"], mag, linear))
    up = -unit(apply_sensor(calib["grav"], grav, linear))
    east = unit(np.cross(m, up))
    north = unit(np.cross(up, east))
    return np.column_stack([east[:, 1], north[:, 1], up[:, 1]])


def spread_deg(dirs):
    return float(np.degrees(np.linalg.norm(np.std(dirs, axis=0, ddof=1))))


def main(data_dir):
    shots = {}
    with open(os.path.join(data_dir, "shots.csv"), newline="") as f:
        for row in csv.DictReader(f):
            shots.setdefault(row["device"], []).append(row)

    print("| device | stored calibration | group A spread (deg) | group B spread (deg) | mean (deg) "
          "| A, no RBF (deg) | B, no RBF (deg) | mean, no RBF (deg) |")
    print("|---|---|---|---|---|---|---|---|")
    means, means_lin = [], []
    for device in sorted(shots):
        cfg_name = CFG_OF.get(device, device)
        with open(os.path.join(data_dir, cfg_name + ".cfg")) as f:
            calib = json.load(f)["calib"]
        if cfg_name != device:
            print(f"assumption: {device} has no cfg of its own; scored with {cfg_name}.cfg "
                  f"(it is a second session of {cfg_name})", file=sys.stderr)
        res = {}
        for linear in (False, True):
            spreads = []
            for g in GROUPS:
                rows = [r for r in shots[device] if r["group"] == g]
                mag = np.array([[float(r[f"mag_{a}"]) for a in "xyz"] for r in rows])
                grav = np.array([[float(r[f"grav_{a}"]) for a in "xyz"] for r in rows])
                spreads.append(spread_deg(laser_directions(calib, mag, grav, linear)))
            res[linear] = spreads + [float(np.mean(spreads))]
        means.append(res[False][2])
        means_lin.append(res[True][2])
        label = f"{cfg_name}.cfg" + (f" (session 2 of {cfg_name})" if cfg_name != device else "")
        cells = " | ".join(f"{x:.3f}" for x in res[False] + res[True])
        print(f"| {device} | {label} | {cells} |")
    print(f"\nMedian over devices of the mean: {np.median(means):.3f} deg "
          f"(RBF left out: {np.median(means_lin):.3f} deg; {len(means)} rows, "
          f"HC_improved counted as a device)")
    print("assumption: the group spread is the library's small-angle figure, the norm of the "
          "per-component sample std (ddof=1) of the unit laser vectors, in degrees; "
          "'no RBF' drops only the stored rbfs (centre and transform kept)", file=sys.stderr)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__.strip().splitlines()[-1])
    main(sys.argv[1])
