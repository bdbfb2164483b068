#!/usr/bin/env bash
# The test suite as a loaded, shared CI runner sees it: pinned to one CPU core, with a
# busy loop on that same core. Run from an activated virtual environment:
#   tests/stress.sh            (extra arguments go to pytest, e.g. -x or -k lockstep)
set -euo pipefail
cd "$(dirname "$0")/.."
core="${STRESS_CORE:-0}"
taskset -c "$core" python -c 'while True: pass' &
hog=$!
trap 'kill "$hog"' EXIT
taskset -c "$core" python -m pytest -p no:cacheprovider "$@"
