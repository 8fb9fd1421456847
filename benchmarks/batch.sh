#!/bin/sh
# Wall time of `fieldcal batch` over simulated devices (each its own seed),
# one device at a time (--jobs 1) against all cores (--jobs 0), in one run;
# each device is calibrated and reported on. Prints a Markdown table with
# the ratio (benchmarks/RESULTS.md, "Batch").
#
#   benchmarks/batch.sh [BUILD_DIR [DEVICES [SAMPLES]]]
#
# Run from the top of the repository; writes under a temporary folder.
set -eu
build=${1:-build}
devices=${2:-100}
samples=${3:-5000}
fieldcal="$(pwd)/$build/apps/fieldcal"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "device,input" > "$work/devices.csv"
i=1
while [ "$i" -le "$devices" ]; do
  "$fieldcal" simulate --samples "$samples" --seed "$i" \
    --output "$work/dev$i.csv" > /dev/null
  echo "dev$i,dev$i.csv" >> "$work/devices.csv"
  i=$((i + 1))
done
echo "| jobs | devices | samples each | wall (s) | per device (s) |"
echo "|---|---|---|---|---|"
for jobs in 1 0; do
  rm -rf "$work/out"
  start=$(date +%s.%N)
  status=0
  "$fieldcal" batch --manifest "$work/devices.csv" --output_dir "$work/out" \
    --jobs "$jobs" > /dev/null 2>&1 || status=$?
  end=$(date +%s.%N)
  [ "$status" -eq 0 ] || { echo "batch --jobs $jobs: exit $status" >&2; exit 1; }
  label=$jobs
  [ "$jobs" = 0 ] && label="0 ($(nproc) cores)"
  echo "$start $end" | awk -v j="$label" -v d="$devices" -v n="$samples" \
    '{ w = $2 - $1; printf "| %s | %d | %d | %.2f | %.3f |\n", j, d, n, w, w / d }'
done
