#!/usr/bin/env bash
# Latency benchmark: the trio measured against raw iceoryx2 and a bare timer
# loop, in one invocation, with the same payloads, wake mode, cores and
# scheduling for all three.
#   scripts/bench-latency.sh [--rounds R] [--seconds S] [--out DIR] [--load idle|stress]
#                            [--wake waitset|event|busy_poll] [--placement same|cross]
#                            [--all] [--prefix P]
# Per variant (wake x placement x load; --all runs every one) it runs R rounds
# (default 5), each of
#   1. rrr-bench-pingpong: ping (plant's core) <-> pong (controller's core), S s;
#   2. rrr-bench-timer: the bare 1 kHz clock_nanosleep loop on the plant's core, S s;
#   3. the trio in realtime for S s (at least the 4.5 s reference motion),
# baseline first in odd rounds, trio first in even ones. The ratios are judged
# on their median over the rounds; ping and plant count a deadline miss by
# one rule (the plant's command gate). DIR (default results/bench) gets
# bench.json, bench.md and round-<r>/{baseline,trio}-<variant>/ with .hgrm
# files (values in us). Exit 2 on bad flags, 1 if a run failed.
# RRR_BENCH_BIN=DIR uses prebuilt binaries from DIR instead of building.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=bench-latency.sh
source scripts/lib.sh

RUN_S=20
ROUNDS=5
OUT=results/bench
LOAD=idle
WAKE=waitset
PLACEMENT=same
ALL=0
PREFIX="rrr-bench-$$"
CONFIG=config/default.toml
while [[ $# -gt 0 ]]; do
    case "$1" in
        --seconds) need "$@"; RUN_S="$2"; shift 2 ;;
        --rounds) need "$@"; ROUNDS="$2"; shift 2 ;;
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --load) need "$@"; LOAD="$2"; shift 2 ;;
        --wake) need "$@"; WAKE="$2"; shift 2 ;;
        --placement) need "$@"; PLACEMENT="$2"; shift 2 ;;
        --prefix) need "$@"; PREFIX="$2"; shift 2 ;;
        --all) ALL=1; shift ;;
        -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ "$RUN_S" =~ ^[0-9]+([.][0-9]+)?$ ]] && awk "BEGIN{exit !($RUN_S >= 1 && $RUN_S <= 3600)}" \
    || die_usage "--seconds $RUN_S: must be a number in [1, 3600]"
[[ "$ROUNDS" =~ ^[0-9]+$ ]] && (( 10#$ROUNDS >= 1 && 10#$ROUNDS <= 100 )) \
    || die_usage "--rounds $ROUNDS: must be an integer in [1, 100]"
ROUNDS=$((10#$ROUNDS))
case "$LOAD" in idle|stress) ;; *) die_usage "--load $LOAD: must be idle or stress" ;; esac
case "$WAKE" in waitset|event|busy_poll) ;; *) die_usage "--wake $WAKE: must be waitset, event or busy_poll" ;; esac
case "$PLACEMENT" in same|cross) ;; *) die_usage "--placement $PLACEMENT: must be same or cross" ;; esac
[[ "$PREFIX" =~ ^[A-Za-z0-9._/-]{1,36}$ ]] || die_usage "--prefix $PREFIX: must be 1-36 characters of [A-Za-z0-9-_./]"
# A spinning SCHED_FIFO thread never yields: on a shared core the plant would never run.
[[ $ALL == 1 || "$WAKE-$PLACEMENT" != busy_poll-same ]] \
    || die_usage "--wake busy_poll needs --placement cross (a spinning FIFO controller starves a shared core)"
mkdir -p "$OUT" 2>/dev/null && [[ -w "$OUT" ]] || die_usage "--out $OUT: cannot create or write directory"
command -v taskset >/dev/null || die "taskset (util-linux) is needed"

RRR_BIN_DIR="${RRR_BENCH_BIN:-${RRR_BIN_DIR:-}}" release_bins -p rrr-bench
for b in rrr-bench-pingpong rrr-bench-timer rrr-bench-hgrm rrr-bench-report rrr-plant-sim rrr-controller rrr-supervisor rrr-lab; do
    [[ -x "$BIN/$b" ]] || die "$BIN/$b is not built"
done

TMP=$(mktemp -d "${TMPDIR:-/tmp}/rrr-bench.XXXXXX")
PIDS=()
HOGS=()
cleanup() {
    for p in "${PIDS[@]}" "${HOGS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${PIDS[@]}" "${HOGS[@]}"; do wait "$p" 2>/dev/null || true; done
    rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# The defaults every variant starts from.
DEFAULTS=$("$BIN/rrr-lab" config --config "$CONFIG" --get rt.plant.fifo_priority \
    --get rt.controller.fifo_priority --get reference.dwell_before --get reference.duration \
    --get reference.dwell_after) || die "cannot read $CONFIG"
{ read -r PLANT_PRIO; read -r CTL_PRIO; read -r DWELL_BEFORE; read -r MOVE; read -r DWELL_AFTER; } <<<"$DEFAULTS"
# The trio runs S seconds, but never shorter than the paper's motion.
TRIO_DWELL_AFTER=$(awk "BEGIN{d=$RUN_S-$DWELL_BEFORE-$MOVE; if (d<$DWELL_AFTER) d=$DWELL_AFTER; print d}")
TRIO_S=$(awk "BEGIN{print $DWELL_BEFORE+$MOVE+$TRIO_DWELL_AFTER}")
# ping-pong runs pong at ping + 1, as the controller above the plant.
PP_PRIO=$PLANT_PRIO
[[ $PLANT_PRIO -gt 0 && $CTL_PRIO -ne $((PLANT_PRIO + 1)) ]] \
    && echo "$PROGRAM: warning: controller priority $CTL_PRIO is not plant + 1: the ping-pong baseline uses $PLANT_PRIO/$((PLANT_PRIO + 1))" >&2
if chrt -f 1 true 2>/dev/null; then FIFO_OK=true; else FIFO_OK=false; fi
if command -v stress-ng >/dev/null; then HOG_TOOL=stress-ng; else HOG_TOOL=builtin; fi
# Another trio or benchmark on the machine competes at the same FIFO priorities.
OTHERS=0
for n in rrr-plant-sim rrr-controller rrr-supervisor rrr-bench-pingp rrr-bench-timer; do
    OTHERS=$((OTHERS + $(pgrep -c -x "$n" || true)))
done
[[ $OTHERS -gt 0 ]] && echo "$PROGRAM: warning: $OTHERS other rrr real-time processes are running: numbers will suffer" >&2

# Cores: the plant (and ping, and the timer) on 0; the controller (pong) on 0
# (same) or 1 (cross); the supervisor on the other core, or on the plant's
# core when a busy-polling controller owns core 1.
cores() { # wake placement -> "plant ctl sup"
    if [[ $2 == same ]]; then echo "0 0 1"; elif [[ $1 == busy_poll ]]; then echo "0 1 0"; else echo "0 1 1"; fi
}

start_hogs() { # seconds
    local c
    for c in 0 1; do
        if [[ $HOG_TOOL == stress-ng ]]; then
            timeout -k 2 "$1" taskset -c "$c" stress-ng --quiet --cpu 1 --timeout "$1" >/dev/null 2>&1 & HOGS+=($!)
        else
            taskset -c "$c" timeout -k 2 "$1" sh -c 'while :; do :; done' & HOGS+=($!)
        fi
    done
}
stop_hogs() {
    local p
    for p in "${HOGS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${HOGS[@]}"; do wait "$p" 2>/dev/null || true; done
    HOGS=()
}

# Start a bounded child, remember it for the trap.
spawn() { # limit stdout stderr cmd...
    local lim=$1 out=$2 err=$3; shift 3
    timeout -k 5 "$lim" "$@" >"$out" 2>"$err" & PIDS+=($!)
    LAST=$!
}
# Exit status of a child into variable $2 (no subshell: it must be our child).
wait_rc() { local rc=0; wait "$1" || rc=$?; printf -v "$2" '%s' "$rc"; }

STATUS="$TMP/status.tsv"
: >"$STATUS"
# One round of a variant: the baselines and the trio back to back, in the
# order the round asks for.
run_round() { # wake placement load round
    local wake=$1 placement=$2 load=$3 round=$4 v="$1-$2-$3"
    local bdir="$OUT/round-$round/baseline-$v" tdir="$OUT/round-$round/trio-$v"
    local trio_first=false
    (( round % 2 == 0 )) && trio_first=true
    read -r pc cc sc < <(cores "$wake" "$placement")
    rm -rf "$bdir" "$tdir"
    mkdir -p "$bdir" "$tdir"
    echo "$PROGRAM: $v round $round/$ROUNDS: $($trio_first && echo "trio, then ping-pong and timer" || echo "ping-pong and timer, then the trio") (${RUN_S} s, ${TRIO_S} s)" >&2
    local hog_s
    hog_s=$(awk "BEGIN{print int(2*$RUN_S + $TRIO_S + 60)}")
    [[ $load == stress ]] && start_hogs "$hog_s"
    local rc_pong=- rc_ping=- rc_timer=- rc_sup=- rc_ctl=- rc_plant=-
    if $trio_first; then
        trio_side; baseline_side
    else
        baseline_side; trio_side
    fi
    [[ $load == stress ]] && stop_hogs
    PIDS=()

    local col
    if [[ -f "$tdir/timing.csv" ]]; then
        for col in tick_lateness_ns rtt_ns; do
            "$BIN/rrr-bench-hgrm" --csv "$tdir/timing.csv" --column "$col" --out "$tdir/${col%_ns}.hgrm" \
                >"$tdir/${col%_ns}.hgrm.json" 2>>"$tdir/hgrm.log" || true
        done
    fi
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$v" "$wake" "$placement" "$load" "$pc $cc $sc" \
        "$round" "$trio_first" "$rc_ping" "$rc_pong" "$rc_timer" "$rc_plant" "$rc_ctl" "$rc_sup" ok >>"$STATUS"
}

# The two sides of a round; they read run_round's locals.
baseline_side() {
    local lim pong ping
    lim=$(awk "BEGIN{print int($RUN_S + 30)}")
    local pp=(--prefix "$PREFIX-$v-r$round-pp" --seconds "$RUN_S" --wake "$wake" --ping-core "$pc" --pong-core "$cc" --fifo-priority "$PP_PRIO")
    spawn "$lim" "$bdir/pong.json" "$bdir/pong.log" "$BIN/rrr-bench-pingpong" --role pong "${pp[@]}"; pong=$LAST
    spawn "$lim" "$bdir/pingpong.json" "$bdir/ping.log" "$BIN/rrr-bench-pingpong" --role ping "${pp[@]}" --out "$bdir/rtt.hgrm"; ping=$LAST
    wait_rc "$ping" rc_ping; wait_rc "$pong" rc_pong

    spawn "$lim" "$bdir/timer.json" "$bdir/timer.log" "$BIN/rrr-bench-timer" --seconds "$RUN_S" --core "$pc" \
        --fifo-priority "$PLANT_PRIO" --out "$bdir/tick_lateness.hgrm"
    wait_rc "$LAST" rc_timer
}
trio_side() {
    # The variant: the default config with these values (the binaries check them).
    local trio=(--config "$CONFIG" --mode realtime --prefix "$PREFIX-$v-r$round"
        --set "timing.controller_wake=\"$wake\"" --set "rt.plant.core=$pc"
        --set "rt.controller.core=$cc" --set "rt.supervisor.core=$sc"
        --set "reference.dwell_after=$TRIO_DWELL_AFTER")
    # As run-trio.sh starts it: supervisor first, any order works.
    local lim sup ctl plant
    lim=$(awk "BEGIN{print int($TRIO_S + 60)}")
    spawn "$lim" "$tdir/supervisor.out" "$tdir/supervisor.log" "$BIN/rrr-supervisor" run "${trio[@]}" --out "$tdir"; sup=$LAST
    spawn "$lim" "$tdir/controller.out" "$tdir/controller.log" "$BIN/rrr-controller" run "${trio[@]}"; ctl=$LAST
    spawn "$lim" "$tdir/plant.out" "$tdir/plant.log" "$BIN/rrr-plant-sim" run "${trio[@]}"; plant=$LAST
    wait_rc "$plant" rc_plant; wait_rc "$ctl" rc_ctl; wait_rc "$sup" rc_sup
}

run_variant() { # wake placement load
    local r
    for ((r = 1; r <= ROUNDS; r++)); do run_round "$1" "$2" "$3" "$r"; done
}

SKIPPED="$TMP/skipped.tsv"
: >"$SKIPPED"
if [[ $ALL == 1 ]]; then
    for load in idle stress; do
        for wake in waitset event busy_poll; do
            for placement in same cross; do
                if [[ $wake-$placement == busy_poll-same ]]; then
                    printf '%s\t%s\n' "$wake-$placement-$load" "a spinning SCHED_FIFO controller starves the plant on a shared core" >>"$SKIPPED"
                    continue
                fi
                run_variant "$wake" "$placement" "$load"
            done
        done
    done
else
    run_variant "$WAKE" "$PLACEMENT" "$LOAD"
fi

# bench.json and bench.md from every variant's results; exits 1 if one failed.
"$BIN/rrr-bench-report" --out "$OUT" --status "$STATUS" --skipped "$SKIPPED" --rounds "$ROUNDS" \
    --seconds "$RUN_S" --trio-seconds "$TRIO_S" --fifo-permitted "$FIFO_OK" --load-hog "$HOG_TOOL" \
    --plant-priority "$PLANT_PRIO" --controller-priority "$CTL_PRIO" --prefix "$PREFIX" --other-processes "$OTHERS"
