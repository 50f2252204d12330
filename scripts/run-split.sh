#!/usr/bin/env bash
# The experiment as two hosts on one machine (root): plant, controller and a
# bridge in the `robot` namespaces, a bridge and the supervisor in `operator`
# (scripts/split-ns.sh), joined only by the bridges over zenoh.
#   scripts/run-split.sh [--out DIR] [--impair "delay=5ms,jitter=1ms,loss=1%"]
#       [--config F] [--prefix P] [--set SECTION.KEY=VALUE]... [--seed N]
#       [--cut-at S[:DURATION]] [--stop-at S] [--robot-bridge rrr|upstream] [--live]
#       [--foxglove [ADDR]] (the operator's supervisor serves Foxglove on ADDR)
# Leaves report.json, trajectory.csv, bridge-*.json and the logs in DIR; see
# `rrr-lab split --help`. Exit 2 on bad flags, 1 if a process failed.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/lib.sh
release_bins -p rrr-bridge
exec "$BIN/rrr-lab" split "$@"
