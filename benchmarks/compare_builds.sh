#!/bin/sh
# Whether a change moved any estimate: runs two builds of the tool on the same
# work and compares what they write, timing fields left aside.
#
#   benchmarks/compare_builds.sh OLD_FIELDCAL NEW_FIELDCAL [OUT_DIR]
#
# The work: calibrate on the bundled hand-held recordings and the walk
# (data/nexus5) with each method on one and two threads, --model auto and
# --acc_model fixed; montecarlo (40 runs, two_step,joint,ml) on seed_paper,
# tilt20, outliers and static_poses. Prints one line per file that differs,
# with the first differing keys, then the count. Needs python3. Run from the
# top of the repository. A refactoring that keeps the estimates leaves only
# relative differences of a few 1e-16 (rounding) and the keys it adds.
set -eu
old=$1
new=$2
out=${3:-/tmp/fieldcal_compare}
n5=data/nexus5
run_all() {
  bin=$1
  dir=$2
  mkdir -p "$dir"
  for rec in calib_mag_Nexus5_d1 calib_mag_Nexus5_d2 Thibaud_Nexus5_NoDist_AR; do
    set -- --input $n5/$rec/magnetometer.txt --acc_input $n5/$rec/accelerometer.txt \
      --mag_columns 1,2,3 --acc_columns 1,2,3 --time_column 0 \
      --field_norm 47.06 --gravity_norm 9.80665
    for method in two_step joint ml; do
      for threads in 1 2; do
        "$bin" calibrate "$@" --method $method --num_threads $threads \
          --output "$dir/${rec}_${method}_t$threads.json" > /dev/null 2>&1 || true
      done
    done
    "$bin" calibrate "$@" --model auto --num_threads 1 \
      --output "$dir/${rec}_auto.json" > /dev/null 2>&1 || true
    "$bin" calibrate "$@" --acc_model fixed --num_threads 1 \
      --output "$dir/${rec}_accfixed.json" > /dev/null 2>&1 || true
  done
  for scenario in seed_paper tilt20 outliers static_poses; do
    "$bin" montecarlo --scenario $scenario --runs 40 \
      --methods two_step,joint,ml --num_threads 2 \
      --output "$dir/mc_$scenario.json" > /dev/null 2>&1 || true
  done
}
run_all "$old" "$out/old"
run_all "$new" "$out/new"
python3 - "$out/old" "$out/new" <<'PY'
import json, os, sys
old, new = sys.argv[1:]
def strip(x):
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items()
                if "second" not in k and k not in ("solver", "threads")}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x
def diffs(a, b, path, out):
    if type(a) != type(b):
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            out.append((path, a, b))
        else:
            out.append((path, a, b))
    elif isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            diffs(a.get(k), b.get(k), path + "." + k, out)
    elif isinstance(a, list):
        if len(a) != len(b):
            out.append((path + "[len]", len(a), len(b)))
        for i, (u, v) in enumerate(zip(a, b)):
            diffs(u, v, "%s[%d]" % (path, i), out)
    elif a != b:
        out.append((path, a, b))
def relative(a, b):
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
               for x in (a, b)):
        return None
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0
count = 0
for name in sorted(os.listdir(old)):
    a, b = os.path.join(old, name), os.path.join(new, name)
    if not os.path.exists(b):
        print("only in the old build:", name)
        count += 1
        continue
    found = []
    diffs(strip(json.load(open(a))), strip(json.load(open(b))), "", found)
    if not found:
        continue
    count += 1
    numbers = [r for r in (relative(x, y) for _, x, y in found) if r is not None]
    other = [p for p, x, y in found if relative(x, y) is None]
    print("%s: %d numbers differ (largest relative difference %.1e); other: %s"
          % (name, len(numbers), max(numbers, default=0.0), other[:4]))
print("files that differ:", count)
PY
