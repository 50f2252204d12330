#!/usr/bin/env bash
# Inject one named fault into the trio, or all of them, and judge what the
# system did:  scripts/fault-inject.sh SCENARIO|all|list [--out DIR]
# Prints one row per scenario and writes DIR/faults.json (default results/faults).
# Exit 2 on a bad argument, 1 if a scenario failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=fault-inject.sh
source scripts/lib.sh
cargo build --release --quiet -p rrr-plant-sim -p rrr-controller -p rrr-supervisor -p rrr-lab \
    || die "cargo build failed"
exec target/release/rrr-lab faults "$@"
