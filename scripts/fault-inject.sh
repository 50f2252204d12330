#!/usr/bin/env bash
# Inject named faults into the trio, one, several or all of them, and judge
# what the system did:
#   scripts/fault-inject.sh SCENARIO[,SCENARIO...]|all|list [--out DIR] [--jobs N]
# Prints one row per scenario and writes DIR/faults.json (default results/faults).
# --jobs N (1 to 64, default: the number of cores): up to N scenarios at once,
# each trio on a core of its own; the lockstep scenarios first, then the
# realtime ones, never the two kinds together. The verdicts are those of --jobs 1.
# Exit 2 on a bad argument, 1 if a scenario failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=fault-inject.sh
source scripts/lib.sh
release_bins
exec "$BIN/rrr-lab" faults "$@"
