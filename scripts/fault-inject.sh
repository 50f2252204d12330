#!/usr/bin/env bash
# Inject named faults into the real trio and judge the response:
#   scripts/fault-inject.sh SCENARIO|all|list [--out DIR]
# Prints one row per scenario and writes faults.json in DIR (default results/faults).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet -p rrr-plant-sim -p rrr-controller -p rrr-supervisor -p rrr-lab
exec target/release/rrr-lab faults "$@"
