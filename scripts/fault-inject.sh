#!/usr/bin/env bash
# Inject one named fault into the trio, or all of them, and judge what the
# system did:  scripts/fault-inject.sh SCENARIO|all|list [--out DIR]
# Prints one row per scenario and writes DIR/faults.json (default results/faults).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet --bin rrr-plant-sim --bin rrr-controller --bin rrr-supervisor --bin rrr-faults
exec target/release/rrr-faults "$@"
