#!/usr/bin/env bash
# Off-the-clock speed: the 4.5 s experiment through the three processes in
# lockstep (process start included) and in one process (rrr-lab run),
# each timed as whole processes over N interleaved runs:
#   scripts/bench-lockstep.sh [--runs N] [--out DIR] [--config F]
# DIR (default results/bench, beside bench.json) gets lockstep.json (typed
# LockstepBench: every run, median and range, the targets) and lockstep.md.
# Exit 2 on bad flags, 1 if a run failed. RRR_BENCH_BIN=DIR uses prebuilt binaries.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=bench-lockstep.sh
source scripts/lib.sh

RUNS=5
OUT=results/bench
CONFIG=config/default.toml
while [[ $# -gt 0 ]]; do
    case "$1" in
        --runs) need "$@"; RUNS="$2"; shift 2 ;;
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --config) need "$@"; CONFIG="$2"; shift 2 ;;
        -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ "$RUNS" =~ ^[0-9]+$ ]] && (( 10#$RUNS >= 1 && 10#$RUNS <= 1000 )) \
    || die_usage "--runs $RUNS: must be an integer in [1, 1000]"
[[ -f "$CONFIG" ]] || die_usage "--config $CONFIG: no such file"
mkdir -p "$OUT" 2>/dev/null && [[ -w "$OUT" ]] || die_usage "--out $OUT: cannot create or write directory"

RRR_BIN_DIR="${RRR_BENCH_BIN:-${RRR_BIN_DIR:-}}" release_bins -p rrr-bench
exec "$BIN/rrr-bench-lockstep" --bin-dir "$BIN" --out "$OUT" --runs "$((10#$RUNS))" --config "$CONFIG"
