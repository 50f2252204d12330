#!/usr/bin/env bash
# The experiment as two hosts on one machine (root): plant, controller and a
# bridge in the `robot` namespace, a bridge and the supervisor in `operator`,
# joined by a veth pair and zenoh; each side has its own /dev/shm and
# iceoryx2 root, so nothing crosses but what the bridges carry.
#   scripts/run-split.sh [--out DIR] [--impair "delay=5ms,jitter=1ms,loss=1%"]
#       [--config F] [--prefix P] [--set SECTION.KEY=VALUE]... [--seed N]
#       [--cut-at S[:DURATION]] [--stop-at S] [--robot-bridge rrr|upstream] [--live]
# --impair uses netem where the kernel has it, else rrr-bridge's own seeded
# impairment on what each bridge forwards. --cut-at takes the link down S
# seconds after the plant starts (up again after DURATION, if given);
# --stop-at presses the operator's stop (SIGUSR1 to the supervisor).
# --robot-bridge upstream runs iceoryx2's own iox2-link-tunnel-zenoh on the
# robot side ($IOX2_TUNNEL or on PATH) against rrr-bridge on the operator's.
# Leaves report.json (the operator's), trajectory.csv, bridge-*.json and
# the processes' logs in DIR. Everything is torn down at the end, even after
# a failure. Exit 2 on bad flags, 1 if a process failed.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=run-split.sh
source scripts/lib.sh
source scripts/split-ns.sh

CONFIG=config/default.toml
OUT=results/split
IMPAIR=""
SEED=1
PREFIX=""
CUT=""
STOP_AT=""
ROBOT_BRIDGE=rrr
LIVE=()
SETS=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --config) need "$@"; CONFIG="$2"; shift 2 ;;
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --impair) need "$@"; IMPAIR="$2"; shift 2 ;;
        --seed) need "$@"; SEED="$2"; shift 2 ;;
        --prefix) need "$@"; PREFIX="$2"; shift 2 ;;
        --set) need "$@"; SETS+=(--set "$2"); shift 2 ;;
        --cut-at) need "$@"; CUT="$2"; shift 2 ;;
        --stop-at) need "$@"; STOP_AT="$2"; shift 2 ;;
        --robot-bridge) need "$@"; ROBOT_BRIDGE="$2"; shift 2 ;;
        --live) LIVE=(--live); shift ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ -f "$CONFIG" ]] || die_usage "--config $CONFIG: no such file"
[[ "$SEED" =~ ^[0-9]+$ ]] || die_usage "--seed $SEED: must be a non-negative integer"
[[ -z "$CUT" || "$CUT" =~ ^[0-9.]+(:[0-9.]+)?$ ]] || die_usage "--cut-at $CUT: must be S or S:DURATION in seconds"
[[ -z "$STOP_AT" || "$STOP_AT" =~ ^[0-9.]+$ ]] || die_usage "--stop-at $STOP_AT: must be seconds"
[[ "$ROBOT_BRIDGE" == rrr || "$ROBOT_BRIDGE" == upstream ]] || die_usage "--robot-bridge $ROBOT_BRIDGE: must be rrr or upstream"
[[ $EUID == 0 ]] || die "needs root (network and mount namespaces)"
PREFIX=${PREFIX:-split$$}
ARGS=(--config "$CONFIG" --prefix "$PREFIX" --mode realtime "${SETS[@]}")

release_bins
[[ -x "$BIN/rrr-bridge" ]] || { cargo build --release --quiet -p rrr-bridge || die "cargo build failed"; }
# Bad flags or config: one line from the binaries, before anything starts.
"$BIN/rrr-lab" config "${ARGS[@]}" --get timing.ts >/dev/null || exit $?
# Heartbeats cross the network too: the robot's side judges its supervisor
# lost by the network threshold (safety.remote_silence), unless --set says
# otherwise.
REMOTE_SILENCE=$("$BIN/rrr-lab" config "${ARGS[@]}" --get safety.remote_silence) || exit $?
ROBOT_ARGS=(--config "$CONFIG" --prefix "$PREFIX" --mode realtime
    --set "safety.supervisor_silence=$REMOTE_SILENCE" "${SETS[@]}")
if [[ "$ROBOT_BRIDGE" == upstream ]]; then
    TUNNEL=${IOX2_TUNNEL:-$(command -v iox2-link-tunnel-zenoh || true)}
    [[ -x "$TUNNEL" ]] || die "--robot-bridge upstream: no iox2-link-tunnel-zenoh (cargo install iceoryx2-integrations-zenoh-link-tunnel-cli --version 0.10.0, or set IOX2_TUNNEL)"
fi
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
rm -f "$OUT"/report.json "$OUT"/bridge-*.json

NAME=$(printf 's%s' "$$" | tr -cd 'a-z0-9' | cut -c1-10)
PIDS=()
teardown() {
    for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    split_down "$NAME" >/dev/null 2>&1 || split_down "$NAME" || echo "$PROGRAM: teardown left something behind" >&2
}
trap teardown EXIT
trap 'exit 1' INT TERM
split_up "$NAME" || die "cannot create the namespaces"
ENDPOINT="tcp/$SPLIT_ROBOT_IP:7447"

# signal_in SIDE COMM SIGNAL: to the processes named COMM on SIDE (not to
# their `timeout` wrappers, which would report the signal as a failure).
signal_in() {
    local ns=$SPLIT_ROBOT_NS p
    [[ $1 == operator ]] && ns=$SPLIT_OPERATOR_NS
    for p in $(ip netns pids "$ns"); do
        [[ "$(cat /proc/"$p"/comm 2>/dev/null)" == "$2" ]] && kill "-$3" "$p" 2>/dev/null
    done
    return 0
}

BRIDGE_IMPAIR=()
LINK="no impairment"
if [[ -n "$IMPAIR" ]]; then
    delay=$(sed -n 's/.*delay=\([^,]*\).*/\1/p' <<<"$IMPAIR"); jitter=$(sed -n 's/.*jitter=\([^,]*\).*/\1/p' <<<"$IMPAIR")
    loss=$(sed -n 's/.*loss=\([^,]*\).*/\1/p' <<<"$IMPAIR")
    if split_netem_available && split_netem "${delay:-0ms}" "${jitter:-0ms}" "${loss:-0%}"; then
        LINK="netem $IMPAIR"
    else
        BRIDGE_IMPAIR=(--impair "$IMPAIR" --seed "$SEED")
        LINK="rrr-bridge --impair $IMPAIR (no netem in this kernel)"
    fi
fi
echo "$PROGRAM: robot $SPLIT_ROBOT_IP, operator $SPLIT_OPERATOR_IP, prefix $PREFIX, $LINK"

LIMIT=${RRR_TRIO_TIMEOUT:-120}
start() { # start SIDE LOG CMD...: bounded in time, logged, remembered
    local side=$1 log=$2; shift 2
    split_exec "$side" timeout -k 5 "$LIMIT" "$@" >"$OUT/$log.log" 2>&1 &
    PIDS+=($!)
}
if [[ "$ROBOT_BRIDGE" == upstream ]]; then
    cat >"$OUT/zenoh-robot.json5" <<EOF
{ mode: "peer", listen: { endpoints: ["$ENDPOINT"] }, scouting: { multicast: { enabled: false } } }
EOF
    start robot bridge-robot "$TUNNEL" -z "$OUT/zenoh-robot.json5" \
        --allow "$PREFIX/telemetry/*" --allow "$PREFIX/supervisor" \
        --reactive --listener "$PREFIX/telemetry/event" --poll 10
else
    start robot bridge-robot "$BIN/rrr-bridge" --side robot --listen "$ENDPOINT" "${ARGS[@]}" \
        "${BRIDGE_IMPAIR[@]}" --report "$OUT/bridge-robot.json"
fi
BRIDGE_R=${PIDS[-1]}
start operator bridge-operator "$BIN/rrr-bridge" --side operator --connect "$ENDPOINT" "${ARGS[@]}" \
    "${BRIDGE_IMPAIR[@]}" --report "$OUT/bridge-operator.json"
BRIDGE_O=${PIDS[-1]}
start operator supervisor "$BIN/rrr-supervisor" run --remote "${ARGS[@]}" --out "$OUT" "${LIVE[@]}"
SUP=${PIDS[-1]}
start robot controller "$BIN/rrr-controller" run "${ROBOT_ARGS[@]}"
CTL=${PIDS[-1]}
start robot plant "$BIN/rrr-plant-sim" run "${ROBOT_ARGS[@]}"
PLANT=${PIDS[-1]}

# The link and the operator act at times counted from the plant's start.
if [[ -n "$CUT" ]]; then
    ( sleep "${CUT%%:*}"; split_link_down; echo "$PROGRAM: link down at +${CUT%%:*} s" >&2
      if [[ "$CUT" == *:* ]]; then sleep "${CUT#*:}"; split_link_up; echo "$PROGRAM: link up again" >&2; fi ) &
fi
if [[ -n "$STOP_AT" ]]; then
    ( sleep "$STOP_AT"; signal_in operator rrr-supervisor USR1
      echo "$PROGRAM: operator stop at +$STOP_AT s" >&2 ) &
fi

status=0
wait "$PLANT" || { echo "$PROGRAM: rrr-plant-sim failed (exit $?), see $OUT/plant.log" >&2; status=1; }
wait "$CTL" || { echo "$PROGRAM: rrr-controller failed (exit $?), see $OUT/controller.log" >&2; status=1; }
wait "$SUP" || { echo "$PROGRAM: rrr-supervisor failed (exit $?), see $OUT/supervisor.log" >&2; status=1; }
signal_in robot "$(basename "${TUNNEL:-rrr-bridge}" | cut -c1-15)" TERM
signal_in operator rrr-bridge TERM
wait "$BRIDGE_R" || { echo "$PROGRAM: the robot's bridge failed, see $OUT/bridge-robot.log" >&2; status=1; }
wait "$BRIDGE_O" || { echo "$PROGRAM: the operator's bridge failed, see $OUT/bridge-operator.log" >&2; status=1; }
[[ -f "$OUT/report.json" ]] || { echo "$PROGRAM: no report in $OUT" >&2; status=1; }
cat "$OUT/supervisor.log"
[[ $status == 0 ]] || die "the run failed (see above)"
