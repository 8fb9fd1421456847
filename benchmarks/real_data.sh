#!/bin/sh
# Calibrates every bundled real recording (data/nexus5) with the default
# models and with explicit ones, and prints one Markdown table row per run:
# exit code, verdict, field-norm spread, field-gravity angle spread, the
# accelerometer's scale factors and the rotation between the two sensors
# (misalignment) with one sigma, and each sensor's norm pull (bold: beyond
# chance; benchmarks/RESULTS_real.md).
#
#   benchmarks/real_data.sh [BUILD_DIR [OUT_DIR]]
#
# Needs python3 for the table. Run from the top of the repository.
set -eu
build=${1:-build}
out=${2:-/tmp/fieldcal_real}
mkdir -p "$out"
n5=data/nexus5
echo "| recording | models | exit | verdict | field-norm spread | angle spread (deg) | acc scales | misalignment (deg) | norm pull mag, acc |"
echo "|---|---|---|---|---|---|---|---|---|"
for rec in calib_mag_Nexus5_d1 calib_mag_Nexus5_d2 calib_acc_Nexus5_d1 \
           calib_acc_Nexus5_d2 Thibaud_Nexus5_NoDist_AR; do
  for models in default "--model auto" "--acc_model fixed"; do
    name=$rec-$(echo "$models" | tr -c 'a-z0-9\n' '_')
    flags=""
    [ "$models" = default ] || flags=$models
    # shellcheck disable=SC2086
    if "$build/apps/fieldcal" calibrate --input $n5/$rec/magnetometer.txt \
        --acc_input $n5/$rec/accelerometer.txt --mag_columns 1,2,3 \
        --acc_columns 1,2,3 --time_column 0 --field_norm 47.06 \
        --gravity_norm 9.80665 --num_threads 1 $flags \
        --output "$out/$name.json" > "$out/$name.txt" 2> "$out/$name.err"; then
      code=0
    else
      code=$?
    fi
    python3 - "$out/$name.json" "$rec" "$models" "$code" "$out/$name.err" <<'PY'
import json, os, sys
path, rec, models, code, err = sys.argv[1:]
if code != "0" or not os.path.exists(path):
    message = open(err).read().strip().replace("|", "/")[:90]
    print(f"| {rec} | {models} | {code} | {message} | | | | | |")
    sys.exit()
c = json.load(open(path))
d = c["derived"]
def q(name, digits):
    v = d[name]
    s = v.get("stddev")
    if s is not None and abs(s) < 1e-9:
        return f"{v['value']:.{digits}f} (held)"
    return f"{v['value']:.{digits}f}" + (f" ± {s:.{digits}f}" if s is not None else "")
cons = c["diagnosis"]["consistency"]
scales = ", ".join(q(f"acc.scale_{a}", 4) for a in "xyz")
mis = ", ".join(q(f"misalignment_{a}_deg", 2) for a in "xyz")
pull = c["diagnosis"]["norm_pull"]
def p(sensor):
    v = pull[sensor]
    text = "-" if v["statistic"] is None else f"{v['statistic']:.3g}"
    return f"**{text}**" if v["significant"] else text
pulls = f"{p('mag')}, {p('acc')}"
print(f"| {rec} | {models} | 0 | {c['diagnosis']['verdict']} | "
      f"{100 * cons['field_norm_spread']:.2f} % | {cons['angle_spread_deg']:.2f} | "
      f"{scales} | {mis} | {pulls} |")
PY
  done
done
