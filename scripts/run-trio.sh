#!/usr/bin/env bash
# Run the paper's experiment as three processes over iceoryx2:
#   scripts/run-trio.sh [--config F] [--mode realtime|lockstep] [--controller dsmc|pd]
#                       [--out DIR] [--prefix P] [--set SECTION.KEY=VALUE]...
# Leaves report.json, trajectory.csv and timing.csv in DIR (default results/run).
# Exit 2 on bad flags or config, 1 if a process failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=run-trio.sh
source scripts/lib.sh

CONFIG=config/default.toml
OUT=results/run
ARGS=()
PREFIX=""
while [[ $# -gt 0 ]]; do
    case "$1" in
        --config) need "$@"; CONFIG="$2"; shift 2 ;;
        --mode|--controller|--set) need "$@"; ARGS+=("$1" "$2"); shift 2 ;;
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --prefix) need "$@"; PREFIX="$2"; shift 2 ;;
        -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ -f "$CONFIG" ]] || die_usage "--config $CONFIG: no such file"
[[ -n "$PREFIX" ]] && ARGS+=(--prefix "$PREFIX")

release_bins
# A bad flag or config: one line from the binary, before any process starts.
"$BIN/rrr-lab" config --config "$CONFIG" "${ARGS[@]}" --get timing.ts >/dev/null || exit $?
mkdir -p "$OUT"

# Every process is bounded in time: the experiment plus start-up margin.
LIMIT=${RRR_TRIO_TIMEOUT:-120}
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done; }
trap cleanup INT TERM

# The supervisor starts first so that it records from k = 0; any order works.
timeout -k 5 "$LIMIT" "$BIN/rrr-supervisor" run --config "$CONFIG" "${ARGS[@]}" --out "$OUT" & SUP=$!; PIDS+=($SUP)
timeout -k 5 "$LIMIT" "$BIN/rrr-controller" run --config "$CONFIG" "${ARGS[@]}" & CTL=$!; PIDS+=($CTL)
timeout -k 5 "$LIMIT" "$BIN/rrr-plant-sim" run --config "$CONFIG" "${ARGS[@]}" & PLANT=$!; PIDS+=($PLANT)

status=0
wait "$PLANT" || { echo "run-trio.sh: rrr-plant-sim failed (exit $?)" >&2; status=1; }
wait "$CTL" || { echo "run-trio.sh: rrr-controller failed (exit $?)" >&2; status=1; }
wait "$SUP" || { echo "run-trio.sh: rrr-supervisor failed (exit $?)" >&2; status=1; }
[[ -f "$OUT/report.json" ]] || { echo "run-trio.sh: no report in $OUT" >&2; status=1; }
if [[ -f "$OUT/trajectory.csv" ]]; then
    "$BIN/rrr-lab" plot --run "$OUT" >/dev/null || { echo "run-trio.sh: plotting failed" >&2; status=1; }
    echo "figures: $OUT/{reference,errors,torques,sliding,latency}.png"
fi
[[ $status == 0 ]] || die "the run failed (see above)"
