#!/usr/bin/env bash
# Installs the build tree BUILD_DIR into a scratch prefix, builds the
# consumer project against it and runs it (ctest: install_consumer); with
# the Python module built, imports it from the prefix with PYTHON and
# calibrates a simulation.
#   tests/install/run.sh BUILD_DIR [PYTHON PYTHON_INSTALL_DIR]
set -euo pipefail
build=$(cd "$1" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
cmake --install "$build" --prefix "$scratch/prefix" >/dev/null
# The installed headers must not reach back into the source tree.
if grep -rn '"\(residuals\|estimator\|io\|plot\)/' "$scratch/prefix/include"; then
  echo "installed headers include a path without the fieldcal/ prefix" >&2
  exit 1
fi
cmake -S "$here" -B "$scratch/build" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$scratch/prefix" >/dev/null
cmake --build "$scratch/build" -j2 >/dev/null
"$scratch/build/fieldcal_consumer"
if (($# == 3)); then
  (cd "$scratch" && PYTHONPATH="$scratch/prefix/$3" "$2" -c '
import fieldcal
assert fieldcal.__file__.startswith("'"$scratch/prefix/"'"), fieldcal.__file__
sim = fieldcal.simulate(samples=300)
assert len(fieldcal.calibrate(sim["mag"], sim["acc"]).names) == 22')
fi
