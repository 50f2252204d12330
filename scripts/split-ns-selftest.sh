#!/usr/bin/env bash
# Prove scripts/split-ns.sh on this machine (root, may create namespaces):
#   scripts/split-ns-selftest.sh
# Prints one line per check; exit 1 if any failed, 2 if not root.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/split-ns.sh

[[ $EUID -eq 0 ]] || { echo "split-ns-selftest.sh: error: needs root" >&2; exit 2; }

A="sta$$"
B="stb$$"
A="${A:0:10}" B="${B:0:10}"
PORT=7447
FAILED=0
trap 'split_down "$A" || true; split_down "$B" || true' EXIT

not() { ! "$@"; }

check() { # check DESCRIPTION CMD...: one line, and remember a failure
    local desc="$1"
    shift
    if "$@"; then echo "ok    $desc"; else echo "FAIL  $desc"; FAILED=1; fi
}

# A TCP server answering "ok" to every connection, until killed.
SERVER='
import socket, sys
s = socket.socket()
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind((sys.argv[1], int(sys.argv[2])))
s.listen(8)
while True:
    c, _ = s.accept()
    c.sendall(b"ok\n")
    c.close()
'
# connect IP PORT TIMEOUT: exit 0 if the server answered "ok".
CLIENT='
import socket, sys
try:
    c = socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=float(sys.argv[3]))
    sys.exit(0 if c.recv(3) == b"ok\n" else 1)
except OSError as e:
    print("    connect:", e, file=sys.stderr)
    sys.exit(1)
'

# tcp_ok IP: operator reaches the robot's server (retrying while it starts).
tcp_ok() {
    local i
    for ((i = 0; i < 30; i++)); do
        split_exec operator python3 -c "$CLIENT" "$1" "$PORT" 1 2>/dev/null && return 0
        sleep 0.1
    done
    split_exec operator python3 -c "$CLIENT" "$1" "$PORT" 1
}

# tcp_fails_fast IP: the connect fails, and within 2 s.
tcp_fails_fast() {
    local ms start end
    start=$(date +%s%N)
    if split_exec operator python3 -c "$CLIENT" "$1" "$PORT" 2; then return 1; fi
    end=$(date +%s%N)
    ms=$(((end - start) / 1000000))
    echo "    connect failed after ${ms} ms"
    ((ms <= 2500))
}

# gone NAME: nothing of run NAME remains (netns, veth, run dir, mounts).
gone() {
    ! ip netns list | grep -q "^rrr-$1-" &&
        [[ ! -e "/run/netns/rrr-$1-robot" && ! -e "/run/netns/rrr-$1-operator" ]] &&
        ! ip -o link show | grep -q "rs-$1-" &&
        [[ ! -e "/run/rrr-split/$1" ]] &&
        ! grep -q -e "/run/rrr-split/$1" -e "/run/netns/rrr-$1-" /proc/self/mountinfo
}

# in_netns NS: some process still lives in netns NS.
in_netns() {
    [[ -n "$(ip netns pids "$1" 2>/dev/null)" ]]
}

split_up "$A"
A_ROBOT_IP=$SPLIT_ROBOT_IP
echo "info  run $A: robot $SPLIT_ROBOT_IP ($SPLIT_ROBOT_IF), operator $SPLIT_OPERATOR_IP ($SPLIT_OPERATOR_IF)"

# 1: the link carries TCP.
split_exec robot python3 -c "$SERVER" "$SPLIT_ROBOT_IP" "$PORT" &
SERVER_PID=$!
check "1 TCP operator -> robot $SPLIT_ROBOT_IP:$PORT" tcp_ok "$SPLIT_ROBOT_IP"
check "1 the host cannot reach the robot (not in its netns)" \
    not timeout 3 python3 -c "$CLIENT" "$SPLIT_ROBOT_IP" "$PORT" 1 2>/dev/null
check "1 robot's /sys/class/net shows its own veth" \
    split_exec robot test -e "/sys/class/net/$SPLIT_ROBOT_IF"

# 2: shared memory is per side, shared within a side.
SHM="rrr-selftest-$$"
touch "/dev/shm/$SHM.host"
split_exec robot sh -c "echo robot > /dev/shm/$SHM && echo robot > /tmp/iceoryx2/$SHM"
check "2 a second robot split_exec sees /dev/shm and /tmp/iceoryx2 files" \
    split_exec robot sh -c "grep -qx robot /dev/shm/$SHM && grep -qx robot /tmp/iceoryx2/$SHM"
bg_sees() { split_exec robot test -f "/dev/shm/$SHM" & wait $!; }
check "2 a backgrounded robot split_exec sees them too" bg_sees
check "2 the operator does not see them" \
    split_exec operator sh -c "! test -e /dev/shm/$SHM && ! test -e /tmp/iceoryx2/$SHM"
check "2 the host does not see them" not test -e "/dev/shm/$SHM" -o -e "/tmp/iceoryx2/$SHM"
check "2 the robot does not see the host's /dev/shm" \
    split_exec robot sh -c "! test -e /dev/shm/$SHM.host"
check "2 the robot's /dev/shm and /tmp/iceoryx2 are tmpfs" \
    split_exec robot sh -c 'findmnt -n -o FSTYPE /dev/shm | grep -qx tmpfs && findmnt -n -o FSTYPE /tmp/iceoryx2 | grep -qx tmpfs'
rm -f "/dev/shm/$SHM.host"
split_exec operator sh -c "echo operator > /dev/shm/$SHM"
check "2 the operator's file stays on its side" \
    split_exec robot grep -qx robot "/dev/shm/$SHM"

# 3: cutting the link.
split_link_down
check "3 after split_link_down a connect fails within 2 s" tcp_fails_fast "$SPLIT_ROBOT_IP"
split_link_up
check "3 after split_link_up it works again" tcp_ok "$SPLIT_ROBOT_IP"

# netem is optional: report, and prove it applies if the kernel has it.
if split_netem_available; then
    check "  netem 20ms 0ms 0% applies" split_netem 20ms 0ms 0%
    check "  TCP still works under netem" tcp_ok "$SPLIT_ROBOT_IP"
else
    echo "info  netem: not available in this kernel (split_netem_available = 1)"
    check "  split_netem refuses without netem" not split_netem 20ms 0ms 0% 2>/dev/null
fi
probe_left() { ip netns list | grep -q "^rrr-probe-"; }
check "  no probe netns left by split_netem_available" not probe_left

# kill $! reaches a command started with split_exec ... &
kill -TERM "$SERVER_PID"
wait "$SERVER_PID" || true
check "  kill \$! stopped the backgrounded robot server" not in_netns "rrr-$A-robot"

# 5: a second run at the same time, torn down without touching the first.
split_exec robot python3 -c "$SERVER" "$A_ROBOT_IP" "$PORT" &
(
    trap 'split_down || true' EXIT
    split_up "$B"
    echo "info  run $B: robot $SPLIT_ROBOT_IP, operator $SPLIT_OPERATOR_IP"
    both_up() { [[ -e /run/netns/rrr-$A-robot && -e /run/netns/rrr-$A-operator &&
        -e /run/netns/rrr-$B-robot && -e /run/netns/rrr-$B-operator ]]; }
    check "5 both runs' namespaces exist at once" both_up
    split_exec robot python3 -c "$SERVER" "$SPLIT_ROBOT_IP" "$PORT" &
    check "5 TCP works in run $B" tcp_ok "$SPLIT_ROBOT_IP"
    check "5 run $B does not see run $A's shared memory" split_exec robot sh -c "! test -e /dev/shm/$SHM"
    check "5 split_down $B" split_down
    check "5 nothing of run $B remains" gone "$B"
    exit "$FAILED"
) || FAILED=1
check "5 run $A still works after split_down $B" tcp_ok "$A_ROBOT_IP"
check "5 run $A keeps its shared memory" split_exec robot grep -qx robot "/dev/shm/$SHM"

# 4: teardown, with processes still running inside.
split_exec robot sleep 600 &
split_exec operator sleep 600 &
sleep 0.2
check "4 split_down $A (with processes running on both sides)" split_down "$A"
check "4 nothing of run $A remains (netns, veth, /run/rrr-split/$A, mounts)" gone "$A"
check "4 split_down $A again is a no-op" split_down "$A"
wait || true

# split_up failing midway tears down what it made.
(
    _SPLIT_MNT_SETUP='exit 1'
    ! split_up "$B" 2>/dev/null
) && check "  a failed split_up left nothing behind" gone "$B" ||
    check "  a failed split_up returned non-zero" false

if ((FAILED)); then echo "split-ns-selftest: FAILED"; exit 1; fi
echo "split-ns-selftest: all checks passed"
