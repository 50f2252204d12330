#!/usr/bin/env bash
# Latency benchmark: the trio against raw iceoryx2 ping-pong and a bare
# 1 kHz timer loop, in rounds (rrr-bench-latency does the work):
#   scripts/bench-latency.sh [--rounds R] [--seconds S] [--out DIR] [--load idle|stress]
#                            [--wake waitset|event|busy_poll] [--placement same|cross]
#                            [--all] [--prefix P]
# DIR (default results/bench) gets bench.json, bench.md and
# round-<r>/{baseline,trio}-<variant>/ with .hgrm files; --help says more.
# Exit 2 on bad flags, 1 if a run failed. RRR_BENCH_BIN=DIR uses prebuilt binaries.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=bench-latency.sh
source scripts/lib.sh

RRR_BIN_DIR="${RRR_BENCH_BIN:-${RRR_BIN_DIR:-}}" release_bins -p rrr-bench
RRR_BIN_DIR="$BIN" exec "$BIN/rrr-bench-latency" "$@"
