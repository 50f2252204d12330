#!/usr/bin/env bash
# A long realtime run of the trio:
#   scripts/soak.sh --minutes M [--out DIR] [--config F] [--csv-every N] [--mcap-every N]
# The move goes forward and back (reference.cycles) for about M minutes;
# soak.json in DIR (default results/soak) gives deadline misses per 10^6
# samples, lost telemetry, each process's RSS at start and end (and once a
# minute), the latency percentiles and the recordings' size. The CSVs keep
# every N-th sample (default 10), the MCAP every N-th (default 1: about
# 0.55 GB an hour; 3 keeps about a third of that).
# Exit 2 on bad flags, 1 if the run failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=soak.sh
source scripts/lib.sh

MINUTES=""
OUT=results/soak
CONFIG=config/default.toml
CSV_EVERY=10
MCAP_EVERY=1
while [[ $# -gt 0 ]]; do
    case "$1" in
        --minutes) need "$@"; MINUTES="$2"; shift 2 ;;
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --config) need "$@"; CONFIG="$2"; shift 2 ;;
        --csv-every) need "$@"; CSV_EVERY="$2"; shift 2 ;;
        --mcap-every) need "$@"; MCAP_EVERY="$2"; shift 2 ;;
        -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ -n "$MINUTES" ]] || die_usage "--minutes M is required"

release_bins
RRR_BIN_DIR="$BIN" exec "$BIN/rrr-lab" soak --minutes "$MINUTES" --config "$CONFIG" \
    --csv-every "$CSV_EVERY" --mcap-every "$MCAP_EVERY" --out "$OUT"
