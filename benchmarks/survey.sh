#!/bin/sh
# Calibrates each survey instrument of data/sap6 (README there) with its
# same-direction groups fitted and without them (scored only), and prints a
# Markdown table: per instrument, the within-group spread of the pointing
# direction (mean over its two groups, degrees) fitted on all shots and with
# each group held out, and the pointing axis's estimated tilt from the
# accelerometer's -x axis; the medians last (benchmarks/RESULTS_real.md).
#
#   benchmarks/survey.sh [BUILD_DIR [OUT_DIR]]
#
# Needs python3 for the table. Run from the top of the repository.
set -eu
build=${1:-build}
out=${2:-/tmp/fieldcal_survey}
mkdir -p "$out"
for device in BB CF FG HC HC_improved IB JG; do
  for fit in true false; do
    "$build/apps/fieldcal" calibrate --input data/sap6/shots.csv \
      --where "device=$device" --group_column group --pointing_axis -x \
      --acc_reads_gravity --mag_columns mag_x,mag_y,mag_z \
      --acc_columns grav_x,grav_y,grav_z --num_threads 1 \
      --fit_groups=$fit --output "$out/$device-$fit.json" \
      > "$out/$device-$fit.txt"
  done
done
python3 - "$out" <<'PY'
import json, statistics, sys
out = sys.argv[1]
devices = ["BB", "CF", "FG", "HC", "HC_improved", "IB", "JG"]
print("| instrument | groups fitted: spread | held out | axis tilt (deg) "
      "| groups scored only: spread | held out |")
print("|---|---|---|---|---|---|")
columns = {k: [] for k in ("ft", "fh", "st", "sh")}
for d in devices:
    f = json.load(open(f"{out}/{d}-true.json"))["survey"]
    s = json.load(open(f"{out}/{d}-false.json"))["survey"]
    tilt = ", ".join(f"{t:.2f} ± {e:.2f}" for t, e in
                     zip(f["axis_tilt_deg"], f["axis_tilt_sigma_deg"]))
    row = (f["spread_deg"], f["held_out_spread_deg"],
           s["spread_deg"], s["held_out_spread_deg"])
    for k, v in zip(("ft", "fh", "st", "sh"), row):
        columns[k].append(v)
    print(f"| {d} | {row[0]:.3f} | {row[1]:.3f} | {tilt} | {row[2]:.3f} "
          f"| {row[3]:.3f} |")
m = {k: statistics.median(v) for k, v in columns.items()}
print(f"| median | {m['ft']:.3f} | {m['fh']:.3f} | | {m['st']:.3f} "
      f"| {m['sh']:.3f} |")
PY
