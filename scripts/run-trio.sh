#!/usr/bin/env bash
# Run the paper's experiment as three processes over iceoryx2:
#   scripts/run-trio.sh [--config F] [--mode realtime|lockstep] [--controller dsmc|pd]
#                       [--out DIR] [--prefix P] [--set SECTION.KEY=VALUE]...
#                       [--foxglove [ADDR]]
# Leaves report.json, trajectory.csv, timing.csv and the figures in DIR
# (default results/run). --foxglove serves the run live to Foxglove on ADDR
# (default 127.0.0.1:8765). Exit 2 on bad flags or config, 1 if a process failed.
# A door into `rrr-lab trio`, the one launcher's run (lab/src/launch.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=run-trio.sh
source scripts/lib.sh
for a in "$@"; do [[ $a == -h || $a == --help ]] && { sed -n '2,9p' "$0"; exit 0; }; done
release_bins
exec "$BIN/rrr-lab" trio "$@"
