#!/bin/sh
# Regenerates the numbers and figures of benchmarks/RESULTS.md.
#
#   benchmarks/reproduce.sh [BUILD_DIR [OUT_DIR [PART]]]
#
# BUILD_DIR: a Release build with the benchmarks (default build); OUT_DIR:
# where the Monte Carlo JSON / Markdown and the benchmark JSON go (default
# /tmp/fieldcal_results); PART: montecarlo, figures, speed or all (default).
# Run from the top of the repository: the figures go to benchmarks/figures/.
set -eu
build=${1:-build}
out=${2:-/tmp/fieldcal_results}
part=${3:-all}
mkdir -p "$out"

if [ "$part" = all ] || [ "$part" = montecarlo ]; then
  for scenario in seed_paper tilt45 tilt20 noise05 noise10 outliers equator \
                  raw_units static_poses static_poses_scale20; do
    "$build/apps/fieldcal" montecarlo --scenario "$scenario" --runs 500 \
      --num_threads 2 --output "$out/$scenario.json" \
      --markdown "$out/$scenario.md" > /dev/null
  done
  # The latent ML does not take survey groups yet.
  "$build/apps/fieldcal" montecarlo --scenario survey --runs 2000 \
    --methods two_step,joint --num_threads 2 --output "$out/survey.json" \
    --markdown "$out/survey.md" > /dev/null
  "$build/apps/fieldcal" montecarlo --scenario outliers --loss cauchy \
    --runs 500 --num_threads 2 --output "$out/outliers_cauchy.json" \
    --markdown "$out/outliers_cauchy.md" > /dev/null
  "$build/apps/fieldcal" montecarlo --samples 30000 --runs 40 \
    --methods two_step,joint,ml --known_noise --num_threads 2 \
    --output "$out/seed_paper_n30000.json" \
    --markdown "$out/seed_paper_n30000.md" > /dev/null
fi

if [ "$part" = all ] || [ "$part" = figures ]; then
  "$build/benchmarks/paper_figures" --num_threads 2 \
    --output_dir benchmarks/figures
fi

if [ "$part" = all ] || [ "$part" = speed ]; then
  "$build/benchmarks/speed_benchmark" --benchmark_min_time=0.2 \
    --benchmark_out="$out/speed.json" --benchmark_out_format=json
fi
