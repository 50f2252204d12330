#!/usr/bin/env bash
# Reproduce van der Zalm, Kostić, de Jager (CDC 2004) with the trio: the door
# of `rrr-lab paper reproduce` (its --help says the eight steps):
#   scripts/reproduce-paper.sh [--out DIR] [--config FILE] [--compare FILE|none]
#                              [--quick] [--lockstep] [--jobs N]
# Paths are relative to the repository root. Binaries come from $RRR_BIN_DIR
# if set, else target/release (built if needed).
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=reproduce-paper.sh
source scripts/lib.sh
release_bins
exec "$BIN/rrr-lab" paper reproduce "$@"
