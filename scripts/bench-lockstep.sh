#!/usr/bin/env bash
# Off-the-clock speed: the 4.5 s experiment through the three processes in
# lockstep (process start included) and in one process (rrr-lab run),
# each timed as whole processes over N interleaved runs (rrr-bench-lockstep):
#   scripts/bench-lockstep.sh [--runs N] [--out DIR] [--config F]
# DIR (default results/bench, beside bench.json) gets lockstep.json (typed
# LockstepBench) and lockstep.md. Exit 2 on bad flags, 1 if a run failed.
# RRR_BENCH_BIN=DIR uses prebuilt binaries.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=bench-lockstep.sh
source scripts/lib.sh

RRR_BIN_DIR="${RRR_BENCH_BIN:-${RRR_BIN_DIR:-}}" release_bins -p rrr-bench
RRR_BIN_DIR="$BIN" exec "$BIN/rrr-bench-lockstep" "$@"
