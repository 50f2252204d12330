#!/usr/bin/env bash
# Reproduce van der Zalm, Kostić, de Jager (CDC 2004) with the trio:
#   scripts/reproduce-paper.sh [--out DIR] [--config FILE] [--compare FILE|none] [--quick] [--jobs N]
# Steps: 1 PD run (eq. 24, realtime) and μ calibration; 2 DSMC run (realtime);
# 3 Fig. 1; 4 Fig. 3 from a lockstep identification run; 5 the sensitivity;
# 6 Figs. 4-6; 7 a β sweep of lockstep runs; 8 REPORT.md (paper vs measured).
# Everything goes under DIR (default results/paper); FILE is the experiment
# (default config/default.toml, the flexible robot; config/rigid.toml for the
# rigid plant). --compare runs the same pipeline on a second plant (default
# config/rigid.toml) into DIR/compare and sets its verdicts beside FILE's in
# REPORT.md. --quick: a shortened reference and fewer β values (for the
# test suite). --jobs N (1 to 64, default: the number of cores): after the
# two realtime runs, which keep the machine to themselves, up to N lockstep
# runs and tool calls at once (the identification run beside the β sweep),
# each trio on a core of its own; with N > 1 the comparison's realtime runs
# follow ours, and its lockstep work runs beside ours. The results are those
# of --jobs 1. --realtime-done FILE (for that): create FILE after step 2.
# Binaries come from $RRR_BIN_DIR if set, else target/release (built if needed).
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=reproduce-paper.sh
source scripts/lib.sh

OUT=results/paper
SRC=config/default.toml
COMPARE=config/rigid.toml
QUICK=0
CUE=
NCORES=$(nproc)
JOBS=$(( NCORES < 64 ? NCORES : 64 ))
while [[ $# -gt 0 ]]; do
    case "$1" in
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --config) need "$@"; SRC="$2"; shift 2 ;;
        --compare) need "$@"; COMPARE="$2"; shift 2 ;;
        --quick) QUICK=1; shift ;;
        --jobs) need "$@"; JOBS="$2"; shift 2 ;;
        --realtime-done) need "$@"; CUE="$2"; shift 2 ;;
        -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ "$JOBS" =~ ^[0-9]{1,3}$ ]] && (( 10#$JOBS >= 1 && 10#$JOBS <= 64 )) \
    || die_usage "--jobs $JOBS: must be an integer from 1 to 64"
JOBS=$(( 10#$JOBS ))

release_bins
for b in rrr-plant-sim rrr-controller rrr-supervisor rrr-lab; do
    [[ -x "$BIN/$b" ]] || die "$BIN/$b is not built"
done
command -v python3 >/dev/null || die "python3 is needed to read the JSON results"

mkdir -p "$OUT/config" "$OUT/logs"
OUT=$(cd "$OUT" && pwd)
PREFIX="rrr-paper-$$"
T0=$(date +%s.%N)
TIMES=()
PIDS=()

# Every child is bounded in time, and killed when we exit for any reason:
# the trio processes of this shell (PIDS), the background jobs (SLOT_OF),
# whose own trap stops theirs, and the comparison run (CMP).
declare -A SLOT_OF=() NAME_OF=() DONE=()
CMP=()
cleanup() {
    local p
    for p in "${PIDS[@]}" "${!SLOT_OF[@]}" "${CMP[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${PIDS[@]}" "${!SLOT_OF[@]}" "${CMP[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
trap 'echo "reproduce-paper.sh: interrupted" >&2; exit 130' INT TERM

elapsed() { py -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$T0" "$(date +%s.%N)"; }
step() {
    local e; e=$(elapsed)
    TIMES+=("| $1 | $2 | $e |")
    printf '[%6s s] step %s: %s\n' "$e" "$1" "$2"
}
# A tool call (not a trio process), bounded in time too.
tool() { timeout -k 2 120 "$@"; }
py() { timeout -k 2 30 python3 "$@"; }

# ------------------------------------------------------------ jobs
# Up to JOBS functions at once in the background, each in a slot 0..JOBS-1
# that gives its trio a core of its own (PLACE). A job's failure ends the script.
FREE=()
for ((i = 0; i < JOBS; i++)); do FREE+=("$i"); done
PLACE=()

# place SLOT: PLACE = the --set flags that pin job SLOT's plant, controller
# and supervisor to core SLOT mod cores (a wake across cores costs 2-3x one
# on the same core), the loop under normal scheduling: a lockstep loop keeps
# its core busy, and at SCHED_FIFO it would starve the supervisor beside it
# and the sidecars of the job on the next core (their telemetry is the
# loop's credit). Lockstep results do not depend on scheduling. One job at
# a time keeps the config's layout.
place() {
    PLACE=()
    (( JOBS > 1 )) || return 0
    local c=$(( $1 % NCORES )) r
    for r in plant controller supervisor; do PLACE+=(--set "rt.$r.core=$c"); done
    PLACE+=(--set rt.plant.fifo_priority=0 --set rt.controller.fifo_priority=0)
}

# job NAME FUNCTION ARGS...: run FUNCTION ARGS as job NAME once a slot is free.
job() {
    local name=$1; shift
    while (( ${#FREE[@]} == 0 )); do reap; done
    local slot=${FREE[0]}
    FREE=("${FREE[@]:1}")
    (
        PIDS=() SLOT_OF=() NAME_OF=() CMP=()
        trap cleanup EXIT
        trap 'exit 143' TERM
        place "$slot"
        "$@"
    ) &
    SLOT_OF[$!]=$slot
    NAME_OF[$!]=$name
}

# reap: wait for any job to end; its slot is free again, its failure fatal.
# Polled: `wait -n` misses a job that ended before it was called.
reap() {
    local pid status name
    (( ${#SLOT_OF[@]} > 0 )) || die "no job is running"
    while :; do
        for pid in "${!SLOT_OF[@]}"; do
            kill -0 "$pid" 2>/dev/null && continue
            status=0
            wait "$pid" || status=$?
            name=${NAME_OF[$pid]}
            FREE+=("${SLOT_OF[$pid]}")
            unset "SLOT_OF[$pid]" "NAME_OF[$pid]"
            (( status == 0 )) || die "job $name failed (exit $status)"
            DONE[$name]=1
            return 0
        done
        sleep 0.02
    done
}

# await_jobs NAME...: wait until these jobs are done.
await_jobs() {
    local n
    for n in "$@"; do
        while [[ -z "${DONE[$n]:-}" ]]; do reap; done
    done
}

# run_trio CONFIG MODE LAW DIR NAME LIMIT: the three processes of one run
# (placed by PLACE).
run_trio() {
    local cfg=$1 mode=$2 law=$3 dir=$4 name=$5 limit=$6
    local args=(--config "$cfg" --mode "$mode" --controller "$law" --prefix "$PREFIX-$name" "${PLACE[@]}")
    local log="$OUT/logs/$name"
    mkdir -p "$dir"
    rm -f "$dir/report.json"
    timeout -k 2 "$limit" "$BIN/rrr-supervisor" run "${args[@]}" --out "$dir" >"$log.supervisor.log" 2>&1 & local sup=$!
    PIDS+=("$sup")
    timeout -k 2 "$limit" "$BIN/rrr-controller" run "${args[@]}" >"$log.controller.log" 2>&1 & local ctl=$!
    PIDS+=("$ctl")
    timeout -k 2 "$limit" "$BIN/rrr-plant-sim" run "${args[@]}" >"$log.plant.log" 2>&1 & local plant=$!
    PIDS+=("$plant")
    local status=0
    wait "$plant" || { echo "reproduce-paper.sh: $name: rrr-plant-sim failed (exit $?), see $log.plant.log" >&2; status=1; }
    wait "$ctl" || { echo "reproduce-paper.sh: $name: rrr-controller failed (exit $?), see $log.controller.log" >&2; status=1; }
    wait "$sup" || { echo "reproduce-paper.sh: $name: rrr-supervisor failed (exit $?), see $log.supervisor.log" >&2; status=1; }
    PIDS=()
    [[ -f "$dir/report.json" ]] || die "$name: no report.json in $dir"
    return $status
}

# config SRC DST SECTION.KEY=VALUE...: DST = SRC with these values (comments kept), checked.
config() {
    local src=$1 dst=$2 kv sets=()
    shift 2
    for kv in "$@"; do sets+=(--set "$kv"); done
    tool "$BIN/rrr-lab" config --config "$src" "${sets[@]}" --out "$dst" || die "cannot write $dst"
}

# sweep_config SRC DST BETA: λp = β, λd = 1, supervisor only watches; μ from
# the PD run again (the same μ as SRC's) and σ_i = factor·(0.5Ts·β + 1)·μ_i
# by condition (vi): the calibration of step 1 for these λ.
sweep_config() {
    tool "$BIN/rrr-controller" calibrate --run "$OUT/pd" --config "$1" --out "$2" \
        --set "controller.dsmc.lambda_p=[$3, $3, $3]" --set "controller.dsmc.lambda_d=[1.0, 1.0, 1.0]" \
        --set "safety.supervisor_policy=false" >"$OUT/logs/sweep_config_$3.log" 2>&1 \
        || die "cannot write $2, see $OUT/logs/sweep_config_$3.log"
}

if [[ $QUICK == 1 ]]; then
    RT_LIMIT=30; LS_LIMIT=30
    BETAS=(0.5 5 50 10000); BISECT=1
    ID_DISTANCE=6.283185307179586; ID_DURATION=6.0
else
    RT_LIMIT=60; LS_LIMIT=60
    BETAS=(0.5 1 2 5 12 20 30 50 100 1000 10000); BISECT=3
    ID_DISTANCE=6.283185307179586; ID_DURATION=60.0
fi

# The identification run (Fig. 3): a slow move, so that friction stays on one
# branch, with a Schroeder multisine on q_r small enough to keep s_1 inside
# S^rs (the loop stays the linear PD (21)).
ID_RMS=1.0e-5

# ------------------------------------------------------------ configs
BASE="$OUT/config/base.toml"
if [[ $QUICK == 1 ]]; then
    config "$SRC" "$BASE" \
        "reference.distance=[0.7853981633974483, 0.7853981633974483, 0.7853981633974483]" \
        "reference.duration=1.0" "reference.dwell_before=0.2" "reference.dwell_after=0.3"
else
    cp "$SRC" "$BASE" || die "cannot read --config $SRC"
fi

# ------------------------------------------------------------ 1. PD and calibration
run_trio "$BASE" realtime pd "$OUT/pd" pd "$RT_LIMIT" || die "the PD run failed"
DSMC_CFG="$OUT/config/dsmc.toml"
tool "$BIN/rrr-controller" calibrate --run "$OUT/pd" --config "$BASE" --out "$DSMC_CFG" >"$OUT/logs/calibrate.log" 2>&1 \
    || die "calibration failed, see $OUT/logs/calibrate.log"
step 1 "PD experiment (eq. 24, realtime) in $OUT/pd; μ calibrated into $DSMC_CFG"

# ------------------------------------------------------------ 2. DSMC
run_trio "$DSMC_CFG" realtime dsmc "$OUT/dsmc" dsmc "$RT_LIMIT" || die "the DSMC run failed"
step 2 "DSMC experiment (λp = 5, λd = 1, ρ = 0, realtime) in $OUT/dsmc"
[[ -z "$CUE" ]] || : >"$CUE" || die "cannot write --realtime-done $CUE"

# ------------------------------------------------------------ 8. (started) the comparison
# The whole pipeline again on the comparison plant, bounded like a step.
# With more than one job, it starts now: its realtime runs keep the machine
# to themselves, after ours; then its lockstep work runs beside ours.
QFLAG=()
[[ $QUICK == 1 ]] && QFLAG=(--quick)
COMPARE_RUN=(timeout -k 2 600 "$0" --config "$COMPARE" --out "$OUT/compare" --compare none --jobs "$JOBS" "${QFLAG[@]}")
if [[ "$COMPARE" != none ]] && (( JOBS > 1 )); then
    cue="$OUT/logs/compare.realtime-done"
    rm -f "$cue"
    # A simple command: $! is timeout itself, which passes SIGTERM on.
    "${COMPARE_RUN[@]}" --realtime-done "$cue" >"$OUT/logs/compare.log" 2>&1 &
    CMP=("$!")
    while [[ ! -e "$cue" ]] && kill -0 "${CMP[0]}" 2>/dev/null; do sleep 0.05; done
    [[ -e "$cue" ]] || { wait "${CMP[0]}" || true; die "the comparison run ($COMPARE) failed, see $OUT/logs/compare.log"; }
fi
# No realtime run follows: from here on, up to JOBS jobs at once. The longest
# (the identification run) starts first.

# ------------------------------------------------------------ 4. (job) Fig. 3
ID_CFG="$OUT/config/ident.toml"
config "$DSMC_CFG" "$ID_CFG" "reference.excitation_rms=$ID_RMS" \
    "reference.distance=[$ID_DISTANCE, $ID_DISTANCE, $ID_DISTANCE]" "reference.duration=$ID_DURATION" \
    "reference.dwell_before=0.5" "reference.dwell_after=0.5" "safety.supervisor_policy=false"
ident() {
    run_trio "$ID_CFG" lockstep dsmc "$OUT/ident" ident "$LS_LIMIT" || die "the identification run failed"
    tool "$BIN/rrr-controller" gains --config "$OUT/ident/config.toml" >"$OUT/ident/gains.json"
    tool "$BIN/rrr-lab" paper frf --run "$OUT/ident" --gains "$OUT/ident/gains.json" --out "$OUT" >/dev/null
}
job ident ident

# ------------------------------------------------------------ 2, 3, 6 (jobs): plots, Fig. 1
plot() { tool "$BIN/rrr-lab" plot --run "$OUT/$1" >/dev/null || die "plotting the $1 run failed"; }
fig1() {
    tool "$BIN/rrr-controller" gains --beta-sweep --json >"$OUT/fig1_gains.json"
    tool "$BIN/rrr-lab" paper fig1 --out "$OUT" --gains "$OUT/fig1_gains.json" >/dev/null
}
fig6() {
    plot dsmc
    cp "$OUT/dsmc/reference.png" "$OUT/fig4.png"
    cp "$OUT/dsmc/errors.png" "$OUT/fig5.png"
    tool "$BIN/rrr-lab" paper fig6 --run "$OUT/dsmc" --out "$OUT" >/dev/null
}
job fig6 fig6
job plot-pd plot pd
job fig1 fig1

# ------------------------------------------------------------ 7. (jobs) β sweep
rm -rf "$OUT/sweep"
mkdir -p "$OUT/sweep"
sweep_run() {
    local beta=$1
    local dir="$OUT/sweep/beta_$beta"
    sweep_config "$DSMC_CFG" "$OUT/config/sweep_beta_$beta.toml" "$beta"
    run_trio "$OUT/config/sweep_beta_$beta.toml" lockstep dsmc "$dir" "sweep-$beta" "$LS_LIMIT" || die "the sweep run β = $beta failed"
}
summarize() {
    tool "$BIN/rrr-lab" paper sweep --runs "$OUT"/sweep/beta_* --out "$OUT" >/dev/null || die "summarizing the sweep failed"
    cat "$OUT/beta_sweep.json"
}
for b in "${BETAS[@]}"; do job "sweep-$b" sweep_run "$b"; done

# ------------------------------------------------------------ 3. Fig. 1
await_jobs fig1
step 3 "Fig. 1: fig1.png, fig1.csv (crossing κd = 2√κp at β = $(py -c "import json; print(round(json.load(open('$OUT/fig1.json'))['crossing_beta_from_table'], 2))"))"

# ------------------------------------------------------------ 4. Fig. 3
await_jobs ident
step 4 "Fig. 3: FRF of joint 1 from the identification run (lockstep, multisine $ID_RMS rad rms, $ID_DURATION s move) in $OUT/ident"

# ------------------------------------------------------------ 5. sensitivity
step 5 "sensitivity.png: $(py -c "
import json
s = json.load(open('$OUT/frf.json'))['sensitivity']
print('; '.join(f\"{k} peak {v['value']:.2f} at {v['f_hz']:.0f} Hz\" for k, v in s.items() if v and k in ('S_obs', 'S_meas', 'S_pd')))")"

# ------------------------------------------------------------ 6. Figs. 4-6
await_jobs fig6 plot-pd
step 6 "Figs. 4, 5, 6 of the DSMC run: fig4.png, fig5.png, fig6.png"

# ------------------------------------------------------------ 7. β sweep
for b in "${BETAS[@]}"; do await_jobs "sweep-$b"; done
# The bisection: each β from the runs before it, one run at a time.
for ((n = 0; n < BISECT; n++)); do
    next=$(summarize | py -c "
import json, math, sys
s = json.loads(sys.stdin.read())
a, b = s['stable_max'], s['unstable_min']
print(f'{math.sqrt(a * b):.4g}' if a and b else '')")
    [[ -n "$next" && ! -d "$OUT/sweep/beta_$next" ]] || break
    job "sweep-$next" sweep_run "$next"
    await_jobs "sweep-$next"
done
limit=$(summarize | py -c "import json, sys; s = json.loads(sys.stdin.read()); print(f\"inside S^rs up to β = {s['stable_max']}, first out at {s['unstable_min']}\")")
# The linear loop's prediction beside it (rrr-lab loop, with Fig. 3's FRF).
tool "$BIN/rrr-lab" loop --config "$BASE" --beta-sweep --frf "$OUT/frf.csv" --json >"$OUT/loop.json" \
    || die "the loop analysis failed"
step 7 "β sweep ($(ls -d "$OUT"/sweep/beta_* | wc -l) lockstep runs): $limit; linear loop: unstable from β = $(py -c "import json; v = json.load(open('$OUT/loop.json'))['predicted_unstable_min']; print('none' if v is None else f'{v:.3g}')")"

# ------------------------------------------------------------ 8. report
CFLAG=()
if [[ "$COMPARE" != none ]]; then
    status=0
    if (( ${#CMP[@]} > 0 )); then
        wait "${CMP[0]}" || status=$?
        CMP=()
    else
        "${COMPARE_RUN[@]}" >"$OUT/logs/compare.log" 2>&1 || status=$?
    fi
    (( status == 0 )) || die "the comparison run ($COMPARE) failed, see $OUT/logs/compare.log"
    CFLAG=(--compare "$OUT/compare")
fi
tool "$BIN/rrr-lab" paper report --pd "$OUT/pd" --dsmc "$OUT/dsmc" --out "$OUT" "${QFLAG[@]}" "${CFLAG[@]}" >/dev/null
step 8 "REPORT.md: $(sed -n 's/^\([0-9]* of [0-9]* statements hold\)\.$/\1/p' "$OUT/REPORT.md")${CFLAG:+ (beside $COMPARE)}"

{
    echo
    echo "## Steps and elapsed time"
    echo
    echo "| step | what | elapsed [s] |"
    echo "|---|---|---|"
    printf '%s\n' "${TIMES[@]}"
    echo
    echo "Total: $(elapsed) s on $(nproc) cores."
} >>"$OUT/REPORT.md"
echo "done in $(elapsed) s: $OUT/REPORT.md"
