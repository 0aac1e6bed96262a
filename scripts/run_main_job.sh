#!/usr/bin/env bash
# Quick start 1: set up, build, and run the main job on the bundled dataset.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
echo
echo "== main job: build/mocap_estimator (no arguments: the bundled data/truck_markers.csv)"
build/mocap_estimator
