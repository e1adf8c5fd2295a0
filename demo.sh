#!/usr/bin/env bash
# The main job on built-in defaults: train (paper and best presets), evaluate small and large
# against every baseline, export the int8 blob, simulate the swarm of cores; writes ./report.
# Extra arguments go to formica-demo (see `./demo.sh --help`).
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
cargo run --release -p formica-demo -- "$@"
