#!/usr/bin/env bash
# Latency benchmark: the trio measured against raw iceoryx2 and a bare timer
# loop, in one invocation, with the same payloads, wake mode, cores and
# scheduling for all three.
#   scripts/bench-latency.sh [--seconds S] [--out DIR] [--load idle|stress]
#                            [--wake waitset|event|busy_poll] [--placement same|cross]
#                            [--all] [--prefix P]
# Per variant (wake x placement x load; --all runs every one) it runs
#   1. rrr-bench-pingpong: ping (plant's core) <-> pong (controller's core), S s;
#   2. rrr-bench-timer: the bare 1 kHz clock_nanosleep loop on the plant's core, S s;
#   3. the trio in realtime for S s (at least the 4.5 s reference motion).
# DIR (default results/bench) gets bench.json, bench.md, baseline-<variant>/ and
# trio-<variant>/ with .hgrm files (values in us). Exit 2 on bad flags, 1 if a run failed.
# RRR_BENCH_BIN=DIR uses prebuilt binaries from DIR instead of building.
set -euo pipefail
cd "$(dirname "$0")/.."
PROGRAM=bench-latency.sh
source scripts/lib.sh

RUN_S=20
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
        --out) need "$@"; OUT="$2"; shift 2 ;;
        --load) need "$@"; LOAD="$2"; shift 2 ;;
        --wake) need "$@"; WAKE="$2"; shift 2 ;;
        --placement) need "$@"; PLACEMENT="$2"; shift 2 ;;
        --prefix) need "$@"; PREFIX="$2"; shift 2 ;;
        --all) ALL=1; shift ;;
        -h|--help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) die_usage "unknown argument '$1' (see --help)" ;;
    esac
done
[[ "$RUN_S" =~ ^[0-9]+([.][0-9]+)?$ ]] && awk "BEGIN{exit !($RUN_S >= 1 && $RUN_S <= 3600)}" \
    || die_usage "--seconds $RUN_S: must be a number in [1, 3600]"
case "$LOAD" in idle|stress) ;; *) die_usage "--load $LOAD: must be idle or stress" ;; esac
case "$WAKE" in waitset|event|busy_poll) ;; *) die_usage "--wake $WAKE: must be waitset, event or busy_poll" ;; esac
case "$PLACEMENT" in same|cross) ;; *) die_usage "--placement $PLACEMENT: must be same or cross" ;; esac
[[ "$PREFIX" =~ ^[A-Za-z0-9._/-]{1,36}$ ]] || die_usage "--prefix $PREFIX: must be 1-36 characters of [A-Za-z0-9-_./]"
# A spinning SCHED_FIFO thread never yields: on a shared core the plant would never run.
[[ $ALL == 1 || "$WAKE-$PLACEMENT" != busy_poll-same ]] \
    || die_usage "--wake busy_poll needs --placement cross (a spinning FIFO controller starves a shared core)"
mkdir -p "$OUT" 2>/dev/null && [[ -w "$OUT" ]] || die_usage "--out $OUT: cannot create or write directory"
command -v python3 >/dev/null || die "python3 is needed to assemble bench.json"
command -v taskset >/dev/null || die "taskset (util-linux) is needed"

if [[ -n "${RRR_BENCH_BIN:-}" ]]; then
    BIN="$RRR_BENCH_BIN"
else
    cargo build --release --quiet -p rrr-bench -p rrr-plant-sim -p rrr-controller -p rrr-supervisor -p rrr-lab \
        || die "cargo build failed"
    BIN="${CARGO_TARGET_DIR:-target}/release"
fi
for b in rrr-bench-pingpong rrr-bench-timer rrr-bench-hgrm rrr-plant-sim rrr-controller rrr-supervisor rrr-lab; do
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
run_variant() { # wake placement load
    local wake=$1 placement=$2 load=$3 v="$1-$2-$3"
    local bdir="$OUT/baseline-$v" tdir="$OUT/trio-$v"
    read -r pc cc sc < <(cores "$wake" "$placement")
    rm -rf "$bdir" "$tdir"
    mkdir -p "$bdir" "$tdir"
    echo "$PROGRAM: $v: baseline ping-pong, timer, then the trio (${RUN_S} s, ${TRIO_S} s)" >&2
    # The variant: the default config with these values (the binaries check them).
    local trio=(--config "$CONFIG" --mode realtime --prefix "$PREFIX-$v"
        --set "timing.controller_wake=\"$wake\"" --set "rt.plant.core=$pc"
        --set "rt.controller.core=$cc" --set "rt.supervisor.core=$sc"
        --set "reference.dwell_after=$TRIO_DWELL_AFTER")
    local hog_s
    hog_s=$(awk "BEGIN{print int(2*$RUN_S + $TRIO_S + 60)}")
    [[ $load == stress ]] && start_hogs "$hog_s"

    local lim pong ping rc_pong rc_ping rc_timer rc_sup rc_ctl rc_plant
    lim=$(awk "BEGIN{print int($RUN_S + 30)}")
    local pp=(--prefix "$PREFIX-$v-pp" --seconds "$RUN_S" --wake "$wake" --ping-core "$pc" --pong-core "$cc" --fifo-priority "$PP_PRIO")
    spawn "$lim" "$bdir/pong.json" "$bdir/pong.log" "$BIN/rrr-bench-pingpong" --role pong "${pp[@]}"; pong=$LAST
    spawn "$lim" "$bdir/pingpong.json" "$bdir/ping.log" "$BIN/rrr-bench-pingpong" --role ping "${pp[@]}" --out "$bdir/rtt.hgrm"; ping=$LAST
    wait_rc "$ping" rc_ping; wait_rc "$pong" rc_pong

    spawn "$lim" "$bdir/timer.json" "$bdir/timer.log" "$BIN/rrr-bench-timer" --seconds "$RUN_S" --core "$pc" \
        --fifo-priority "$PLANT_PRIO" --out "$bdir/tick_lateness.hgrm"
    wait_rc "$LAST" rc_timer

    # The trio, as run-trio.sh starts it: supervisor first, any order works.
    lim=$(awk "BEGIN{print int($TRIO_S + 60)}")
    local sup ctl plant
    spawn "$lim" "$tdir/supervisor.out" "$tdir/supervisor.log" "$BIN/rrr-supervisor" run "${trio[@]}" --out "$tdir"; sup=$LAST
    spawn "$lim" "$tdir/controller.out" "$tdir/controller.log" "$BIN/rrr-controller" run "${trio[@]}"; ctl=$LAST
    spawn "$lim" "$tdir/plant.out" "$tdir/plant.log" "$BIN/rrr-plant-sim" run "${trio[@]}"; plant=$LAST
    wait_rc "$plant" rc_plant; wait_rc "$ctl" rc_ctl; wait_rc "$sup" rc_sup
    [[ $load == stress ]] && stop_hogs
    PIDS=()

    local col
    if [[ -f "$tdir/timing.csv" ]]; then
        for col in tick_lateness_ns rtt_ns; do
            "$BIN/rrr-bench-hgrm" --csv "$tdir/timing.csv" --column "$col" --out "$tdir/${col%_ns}.hgrm" \
                >"$tdir/${col%_ns}.hgrm.json" 2>>"$tdir/hgrm.log" || true
        done
    fi
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$v" "$wake" "$placement" "$load" "$pc $cc $sc" \
        "$rc_ping" "$rc_pong" "$rc_timer" "$rc_plant" "$rc_ctl" "$rc_sup" ok >>"$STATUS"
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

# Assemble bench.json and bench.md (stdlib only).
python3 - "$OUT" "$STATUS" "$SKIPPED" "$RUN_S" "$TRIO_S" "$FIFO_OK" "$HOG_TOOL" "$PLANT_PRIO" "$CTL_PRIO" "$PREFIX" "$OTHERS" <<'EOF'
import json, os, platform, sys, time
out, status_f, skipped_f, run_s, trio_s, fifo_ok, hog, pprio, cprio, prefix, others = sys.argv[1:]

def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None

def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"

def read(path, default=None):
    try:
        return open(path).read().strip()
    except OSError:
        return default

machine = {
    "cpu_model": cpu_model(),
    "cpus": os.cpu_count(),
    "kernel": platform.release(),
    "kernel_version": platform.version(),
    "sched_fifo_permitted": fifo_ok == "true",
    "sched_rt_runtime_us": int(read("/proc/sys/kernel/sched_rt_runtime_us", "-1")),
    "sched_rt_period_us": int(read("/proc/sys/kernel/sched_rt_period_us", "-1")),
    # Other work on the machine shows here: an "idle" run is only as idle as this.
    "loadavg_1m_at_end": round(os.getloadavg()[0], 2),
    "other_rrr_processes_at_start": int(others),
}
settings = {
    "seconds": float(run_s),
    "trio_seconds": float(trio_s),
    "rate_hz": 1000,
    "command_deadline_ns": 500000,
    "plant_fifo_priority": int(pprio),
    "controller_fifo_priority": int(cprio),
    "pingpong_fifo_priority": [int(pprio), int(pprio) + 1 if int(pprio) > 0 else 0],
    "load_hog": hog,
    "prefix": prefix,
    "hgrm_value_unit": "us",
    "percentiles": "hdrhistogram value_at_quantile, 3 significant digits (the supervisor's)",
    "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    "variants": [],
}
baseline, trio, ratios, errors = {}, {}, {}, {}
TRIO_KEYS = ["tick_lateness_ns", "rtt_ns", "controller_compute_ns", "plant_to_controller_ns", "controller_to_plant_ns"]

def g(d, k, q):
    return (d or {}).get(k, {}).get(q) if d else None

def ratio(a, b):
    return round(a / b, 3) if a is not None and b else None

for line in open(status_f):
    v, wake, placement, lo, cores, rc_ping, rc_pong, rc_timer, rc_plant, rc_ctl, rc_sup, _ = line.rstrip("\n").split("\t")
    pc, cc, sc = (int(x) for x in cores.split())
    settings["variants"].append({"name": v, "wake": wake, "placement": placement, "load": lo,
                                 "plant_core": pc, "controller_core": cc, "supervisor_core": sc})
    bdir, tdir = os.path.join(out, f"baseline-{v}"), os.path.join(out, f"trio-{v}")
    rcs = {"ping": rc_ping, "pong": rc_pong, "timer": rc_timer, "plant": rc_plant, "controller": rc_ctl, "supervisor": rc_sup}
    failed = {k: int(r) for k, r in rcs.items() if r != "0"}
    pp, tm, rep = load(f"{bdir}/pingpong.json"), load(f"{bdir}/timer.json"), load(f"{tdir}/report.json")
    baseline[v] = {
        "pingpong": None if pp is None else {k: pp.get(k) for k in
            ["rtt_ns", "tick_lateness_ns", "ping_to_pong_ns", "pong_to_ping_ns", "samples", "answered",
             "deadline_misses", "late_replies", "loop_allocations", "rt"]},
        "timer": None if tm is None else {k: tm.get(k) for k in ["tick_lateness_ns", "samples", "rt"]},
        "files": {"rtt_hgrm": f"baseline-{v}/rtt.hgrm", "tick_lateness_hgrm": f"baseline-{v}/tick_lateness.hgrm"},
    }
    if rep is None:
        trio[v] = None
    else:
        t = rep.get("timing", {})
        trio[v] = {k: t.get(k) for k in TRIO_KEYS}
        trio[v].update({
            "deadline_misses": t.get("deadline_misses"),
            "late_commands": t.get("late_commands"),
            "samples": rep.get("run", {}).get("samples"),
            "planned_samples": rep.get("run", {}).get("planned_samples"),
            "loop_allocations": {p: rep.get("processes", {}).get(p, {}).get("loop_allocations") for p in ("plant", "controller")},
            "files": {"report": f"trio-{v}/report.json", "rtt_hgrm": f"trio-{v}/rtt.hgrm",
                      "tick_lateness_hgrm": f"trio-{v}/tick_lateness.hgrm"},
        })
    ratios[v] = {
        "rtt_p50": ratio(g(trio[v], "rtt_ns", "p50"), g(pp, "rtt_ns", "p50")),
        "rtt_p99": ratio(g(trio[v], "rtt_ns", "p99"), g(pp, "rtt_ns", "p99")),
        "tick_lateness_p99": ratio(g(trio[v], "tick_lateness_ns", "p99"), g(tm, "tick_lateness_ns", "p99")),
    }
    if failed or pp is None or tm is None or rep is None:
        errors[v] = {"exit_codes": failed, "missing": [n for n, x in (("pingpong.json", pp), ("timer.json", tm), ("report.json", rep)) if x is None]}

skipped = [dict(zip(("variant", "reason"), l.rstrip("\n").split("\t"))) for l in open(skipped_f) if l.strip()]
doc = {"machine": machine, "settings": settings, "baseline": baseline, "trio": trio, "ratios": ratios,
       "skipped": skipped, "errors": errors}
with open(os.path.join(out, "bench.json"), "w") as f:
    json.dump(doc, f, indent=2)
    f.write("\n")

def us(d, k, q):
    x = g(d, k, q)
    return "–" if x is None else (f"{x/1000:.1f}" if x < 10_000_000 else f"{x/1e6:.0f} ms")
def cell(b, t, k, q, r=None):
    s = f"{us(b, k, q)} → {us(t, k, q)}"
    return s + (f" ({r:.2f}×)" if r is not None else "")

md = [f"# rrr latency: trio vs raw iceoryx2 and a bare 1 kHz timer", "",
      f"{machine['cpu_model']}, {machine['cpus']} CPUs, kernel {machine['kernel']}, "
      f"SCHED_FIFO {'permitted' if machine['sched_fifo_permitted'] else 'NOT permitted'}; "
      f"{settings['seconds']:g} s per baseline, {settings['trio_seconds']:g} s trio; plant/ping FIFO {pprio}, controller/pong {cprio}; "
      f"stress = one normal-priority CPU hog per core ({hog}). {settings['date']}", "",
      "Times in µs, baseline → trio (trio / baseline). RTT: tick publish → reply received at the plant/ping. "
      "Tick lateness: wake-up after the absolute deadline (timer baseline → plant).", "",
      "| variant (wake, cores, load) | RTT p50 | RTT p99 | RTT max | tick late p99 | tick late max | misses base / trio |",
      "|---|---|---|---|---|---|---|"]
for s in settings["variants"]:
    v = s["name"]; pp = baseline[v]["pingpong"]; tm = baseline[v]["timer"]; t = trio[v]; r = ratios[v]
    cores = "same core" if s["placement"] == "same" else "cross-core"
    miss_b = "–" if pp is None else pp.get("deadline_misses")
    miss_t = "–" if t is None else t.get("deadline_misses")
    md.append(f"| {s['wake']}, {cores}, {s['load']} | {cell(pp, t, 'rtt_ns', 'p50', r['rtt_p50'])} | "
              f"{cell(pp, t, 'rtt_ns', 'p99', r['rtt_p99'])} | {cell(pp, t, 'rtt_ns', 'max')} | "
              f"{cell(tm, t, 'tick_lateness_ns', 'p99', r['tick_lateness_p99'])} | {cell(tm, t, 'tick_lateness_ns', 'max')} | "
              f"{miss_b} / {miss_t} |")
md += ["", "Where the trio's round trip goes (µs, p50 / p99): plant→controller, controller compute, controller→plant; "
       "baseline ping→pong, pong→ping.", "",
       "| variant | trio p→c | trio compute | trio c→p | base ping→pong | base pong→ping |", "|---|---|---|---|---|---|"]
for s in settings["variants"]:
    v = s["name"]; pp = baseline[v]["pingpong"]; t = trio[v]
    pq = lambda d, k: f"{us(d, k, 'p50')} / {us(d, k, 'p99')}"
    md.append(f"| {v} | {pq(t, 'plant_to_controller_ns')} | {pq(t, 'controller_compute_ns')} | {pq(t, 'controller_to_plant_ns')} | "
              f"{pq(pp, 'ping_to_pong_ns')} | {pq(pp, 'pong_to_ping_ns')} |")
for s in skipped:
    md.append(f"\nSkipped {s['variant']}: {s['reason']}.")
for v, e in errors.items():
    md.append(f"\n**{v} failed**: exit codes {e['exit_codes']}, missing {e['missing']} (see the logs in baseline-{v}/, trio-{v}/).")
with open(os.path.join(out, "bench.md"), "w") as f:
    f.write("\n".join(md) + "\n")
print("\n".join(md))
sys.exit(1 if errors else 0)
EOF
