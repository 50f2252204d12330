# Two emulated hosts, "robot" and "operator", on one Linux machine (root only).
# Source it, then:
#   split_up NAME            namespaces, veth and private shm for run NAME ([a-z0-9]{1,10})
#   split_exec SIDE CMD...   run CMD on SIDE (robot|operator), foreground or with &
#   split_link_down / split_link_up         cut / restore the link (both ends)
#   split_netem_available                   0 if the kernel has the netem qdisc
#   split_netem DELAY JITTER LOSS           e.g. split_netem 20ms 5ms 1%
#   split_down [NAME]        tear down NAME (default: the last split_up); idempotent
# split_up exports SPLIT_NAME, SPLIT_ROBOT_IP, SPLIT_OPERATOR_IP, SPLIT_ROBOT_IF,
# SPLIT_OPERATOR_IF, SPLIT_ROBOT_NS and SPLIT_OPERATOR_NS.
#
# Each side is a network namespace plus a persistent mount namespace (bound to
# a file under /run/rrr-split/NAME) where /dev/shm and /tmp/iceoryx2 are fresh
# tmpfs: iceoryx2 on one side cannot see the other side's or the host's shared
# memory, while every split_exec on a side shares that side's.  Functions
# return non-zero instead of exiting, so they suit `set -euo pipefail` callers,
# `split_up x || die ...` and EXIT traps alike.
#
# One run per shell: the functions act on $SPLIT_NAME, so drive a second run
# from a subshell.  `split_exec SIDE CMD &` then `kill $!` (TERM, INT or HUP)
# reaches CMD; kill -KILL would only hit the wrapper shell, but split_down
# kills whatever still runs inside.  split_down returns 1 if anything of the
# run is left (reported on stderr); it leaves the empty /run/rrr-split itself,
# which another run may be using.

SPLIT_RUN_DIR=/run/rrr-split

_split_err() {
    echo "split-ns: $*" >&2
}

# _split_names NAME: the names of run NAME, without touching anything.
_split_names() {
    _SPLIT_DIR="$SPLIT_RUN_DIR/$1"
    _SPLIT_NS_robot="rrr-$1-robot"
    _SPLIT_NS_operator="rrr-$1-operator"
    # Interface names live inside the run's own netns, so they only need to fit IFNAMSIZ.
    _SPLIT_IF_robot="rs-$1-r"
    _SPLIT_IF_operator="rs-$1-o"
}

_split_valid_name() {
    [[ "$1" =~ ^[a-z0-9]{1,10}$ ]] || { _split_err "bad run name '$1' (want [a-z0-9]{1,10})"; return 1; }
}

_split_valid_side() {
    [[ "$1" == robot || "$1" == operator ]] || { _split_err "bad side '$1' (want robot or operator)"; return 1; }
}

# _split_ns_inode FILE: the namespace inode bound on FILE, if FILE is such a mount.
_split_ns_inode() {
    mountpoint -q "$1" 2>/dev/null && stat -c %i "$1" 2>/dev/null
}

# The shell run (inside the new netns and mount ns) that makes a side's mount ns.
# Mounts are private there: nothing below propagates back to the host.
# shellcheck disable=SC2016
_SPLIT_MNT_SETUP='
set -e
mount -t tmpfs -o mode=1777,nosuid,nodev rrr-shm /dev/shm
mkdir -p /tmp/iceoryx2
mount -t tmpfs -o mode=0755,nosuid,nodev rrr-iox2 /tmp/iceoryx2
# A sysfs mounted from inside the netns shows its interfaces (as ip netns exec does);
# it drops /sys submounts such as /sys/fs/cgroup.
umount -l /sys
mount -t sysfs rrr-sys /sys
# Our copies of other namespace files would keep those namespaces (other runs,
# other netns) alive after their owners delete them: drop the copies.
if mountpoint -q /run/netns; then umount -R -l /run/netns; fi
for d in /run/rrr-split/*/; do
    if mountpoint -q "$d"; then umount -R -l "$d"; fi
done
'

# split_up NAME: create run NAME; on failure, undo what was done and return 1.
split_up() {
    [[ $# -eq 1 ]] || { _split_err "usage: split_up NAME"; return 1; }
    _split_valid_name "$1" || return 1
    local name="$1"
    _split_names "$name"
    if [[ -e "/run/netns/$_SPLIT_NS_robot" || -e "/run/netns/$_SPLIT_NS_operator" || -e "$_SPLIT_DIR" ]]; then
        _split_err "run '$name' already exists (split_down $name first)"
        return 1
    fi
    export SPLIT_NAME="$name"
    # 10.R.0.0/24 with R in 100..199; a collision between two runs is harmless
    # (the addresses only exist inside each run's namespaces) but unlikely anyway.
    local r=$(( $(printf %s "$name" | cksum | cut -d' ' -f1) % 100 + 100 ))
    export SPLIT_ROBOT_IP="10.$r.0.1" SPLIT_OPERATOR_IP="10.$r.0.2"
    export SPLIT_ROBOT_IF="$_SPLIT_IF_robot" SPLIT_OPERATOR_IF="$_SPLIT_IF_operator"
    export SPLIT_ROBOT_NS="$_SPLIT_NS_robot" SPLIT_OPERATOR_NS="$_SPLIT_NS_operator"

    if ! _split_up_steps "$r"; then
        _split_err "split_up $name failed; tearing down"
        split_down "$name"
        return 1
    fi
}

_split_up_steps() {
    local r="$1" side
    ip netns add "$_SPLIT_NS_robot" && ip netns add "$_SPLIT_NS_operator" || return 1
    # Created straight inside the namespaces: the host never holds the veth.
    ip -n "$_SPLIT_NS_robot" link add "$_SPLIT_IF_robot" type veth \
        peer name "$_SPLIT_IF_operator" netns "$_SPLIT_NS_operator" || return 1
    ip -n "$_SPLIT_NS_robot" addr add "$SPLIT_ROBOT_IP/24" dev "$_SPLIT_IF_robot" || return 1
    ip -n "$_SPLIT_NS_operator" addr add "$SPLIT_OPERATOR_IP/24" dev "$_SPLIT_IF_operator" || return 1
    for side in robot operator; do
        ip -n "rrr-$SPLIT_NAME-$side" link set lo up || return 1
    done
    split_link_up || return 1

    # The ns files must sit on a private mount, or unshare cannot bind them.
    mkdir -p "$_SPLIT_DIR" || return 1
    mount --bind "$_SPLIT_DIR" "$_SPLIT_DIR" && mount --make-private "$_SPLIT_DIR" || return 1
    for side in robot operator; do
        touch "$_SPLIT_DIR/$side.mnt" || return 1
        nsenter --net="/run/netns/rrr-$SPLIT_NAME-$side" \
            unshare --mount="$_SPLIT_DIR/$side.mnt" --propagation private \
            sh -c "$_SPLIT_MNT_SETUP" || { _split_err "mount namespace for $side failed"; return 1; }
    done
}

# split_exec SIDE CMD...: CMD in SIDE's netns and mount ns, in the caller's
# directory (nsenter --mount would otherwise start it in /), with its exit status.
split_exec() {
    [[ $# -ge 2 ]] || { _split_err "usage: split_exec robot|operator CMD..."; return 1; }
    _split_valid_side "$1" || return 1
    [[ -n "${SPLIT_NAME:-}" ]] || { _split_err "split_exec: no run (split_up first)"; return 1; }
    local cmd=(nsenter --net="/run/netns/rrr-$SPLIT_NAME-$1"
        --mount="$SPLIT_RUN_DIR/$SPLIT_NAME/$1.mnt" --wd="$PWD" -- "${@:2}")
    if [[ "$BASHPID" == "$$" ]]; then
        "${cmd[@]}"
        return
    fi
    # In a subshell (`split_exec ... &`, `$(split_exec ...)`) $! names this
    # shell, not CMD: pass TERM, INT and HUP on so `kill $!` stops CMD.
    # (kill -KILL $! cannot be passed on; split_down kills whatever is left.)
    local saved rc=""
    saved=$(trap -p TERM INT HUP)
    "${cmd[@]}" <&0 &
    _SPLIT_CHILD=$!
    trap 'kill -TERM "$_SPLIT_CHILD" 2>/dev/null' TERM
    trap 'kill -INT "$_SPLIT_CHILD" 2>/dev/null' INT
    trap 'kill -HUP "$_SPLIT_CHILD" 2>/dev/null' HUP
    while [[ -z "$rc" ]]; do
        wait "$_SPLIT_CHILD" && rc=0 || rc=$?
        # A status above 128 may only mean a trap interrupted wait.
        if ((rc > 128)) && kill -0 "$_SPLIT_CHILD" 2>/dev/null; then rc=""; fi
    done
    trap - TERM INT HUP
    eval "$saved"
    return "$rc"
}

split_link_down() {
    [[ -n "${SPLIT_NAME:-}" ]] || { _split_err "split_link_down: no run"; return 1; }
    _split_names "$SPLIT_NAME"
    ip -n "$_SPLIT_NS_robot" link set "$_SPLIT_IF_robot" down &&
        ip -n "$_SPLIT_NS_operator" link set "$_SPLIT_IF_operator" down
}

# split_link_up: both ends up, then the multicast route again (link down
# deletes it), and wait for carrier so a caller can connect at once.
split_link_up() {
    [[ -n "${SPLIT_NAME:-}" ]] || { _split_err "split_link_up: no run"; return 1; }
    _split_names "$SPLIT_NAME"
    local side ns ifc i
    for side in robot operator; do
        ns="rrr-$SPLIT_NAME-$side" ifc="rs-$SPLIT_NAME-${side:0:1}"
        ip -n "$ns" link set "$ifc" up || return 1
    done
    for side in robot operator; do
        ns="rrr-$SPLIT_NAME-$side" ifc="rs-$SPLIT_NAME-${side:0:1}"
        # zenoh's multicast scouting needs a route for 224.0.0.0/4 (there is no default route).
        ip -n "$ns" route replace 224.0.0.0/4 dev "$ifc" || return 1
        for ((i = 0; i < 40; i++)); do
            [[ "$(ip -n "$ns" -o link show dev "$ifc")" == *"state UP"* ]] && break
            sleep 0.05
        done
    done
}

# split_netem_available: try netem on a throwaway veth in a throwaway netns.
split_netem_available() {
    local ns="rrr-probe-$$-$RANDOM" ok=1
    ip netns add "$ns" 2>/dev/null || return 1
    if ip -n "$ns" link add p0 type veth peer name p1 2>/dev/null &&
        tc -n "$ns" qdisc add dev p0 root netem delay 1ms 2>/dev/null; then
        ok=0
    fi
    ip netns del "$ns" 2>/dev/null || true
    return "$ok"
}

# split_netem DELAY JITTER LOSS: e.g. 20ms 5ms 1%, on both ends (so the round
# trip sees twice the delay).  Returns 1 if netem is not available.
split_netem() {
    [[ $# -eq 3 ]] || { _split_err "usage: split_netem DELAY JITTER LOSS"; return 1; }
    [[ -n "${SPLIT_NAME:-}" ]] || { _split_err "split_netem: no run"; return 1; }
    split_netem_available || { _split_err "split_netem: the kernel has no netem qdisc"; return 1; }
    _split_names "$SPLIT_NAME"
    tc -n "$_SPLIT_NS_robot" qdisc replace dev "$_SPLIT_IF_robot" root netem delay "$1" "$2" loss "$3" &&
        tc -n "$_SPLIT_NS_operator" qdisc replace dev "$_SPLIT_IF_operator" root netem delay "$1" "$2" loss "$3"
}

# _split_pids NAME: processes in any of NAME's net or mount namespaces
# (ip netns pids would miss one that left the netns but kept the mount ns).
_split_pids() {
    local inodes=() f ino p link
    for f in "/run/netns/rrr-$1-robot" "/run/netns/rrr-$1-operator" \
        "$SPLIT_RUN_DIR/$1/robot.mnt" "$SPLIT_RUN_DIR/$1/operator.mnt"; do
        ino=$(_split_ns_inode "$f") && inodes+=("[$ino]")
    done
    [[ ${#inodes[@]} -gt 0 ]] || return 0
    for p in /proc/[0-9]*; do
        for link in "$p/ns/net" "$p/ns/mnt"; do
            link=$(readlink "$link" 2>/dev/null) || continue
            for ino in "${inodes[@]}"; do
                if [[ "$link" == *"$ino" ]]; then echo "${p#/proc/}"; continue 3; fi
            done
        done
    done
}

# split_down [NAME]: kill, unmount and delete everything of NAME, and nothing
# else.  Every step checks what exists, so any partial state is fine.
split_down() {
    local name="${1:-${SPLIT_NAME:-}}" pids i side f
    [[ -n "$name" ]] || return 0
    _split_valid_name "$name" || return 1
    _split_names "$name"

    pids=$(_split_pids "$name")
    if [[ -n "$pids" ]]; then
        # shellcheck disable=SC2086
        kill -TERM $pids 2>/dev/null || true
        for ((i = 0; i < 20; i++)); do
            pids=$(_split_pids "$name")
            [[ -z "$pids" ]] && break
            sleep 0.1
        done
        # shellcheck disable=SC2086
        [[ -z "$pids" ]] || kill -KILL $pids 2>/dev/null || true
        for ((i = 0; i < 20; i++)); do
            [[ -z "$(_split_pids "$name")" ]] && break
            sleep 0.1
        done
    fi

    for side in robot operator; do
        f="$_SPLIT_DIR/$side.mnt"
        if mountpoint -q "$f" 2>/dev/null; then
            # Free the tmpfs now, even if something still pins the namespace.
            nsenter --mount="$f" umount -l /dev/shm /tmp/iceoryx2 2>/dev/null || true
            umount "$f" 2>/dev/null || umount -l "$f" 2>/dev/null || true
        fi
    done
    if [[ -d "$_SPLIT_DIR" ]]; then
        mountpoint -q "$_SPLIT_DIR" && { umount "$_SPLIT_DIR" 2>/dev/null || umount -l "$_SPLIT_DIR" 2>/dev/null || true; }
        rm -f "$_SPLIT_DIR/robot.mnt" "$_SPLIT_DIR/operator.mnt"
        rmdir "$_SPLIT_DIR" 2>/dev/null || _split_err "split_down: $_SPLIT_DIR not removed"
    fi

    for side in robot operator; do
        local ns="rrr-$name-$side" ifc="rs-$name-${side:0:1}"
        if [[ -e "/run/netns/$ns" ]]; then
            # Deleting the veth now, not when the kernel reaps the netns, so its name is free at once.
            ip -n "$ns" link del "$ifc" 2>/dev/null || true
            ip netns del "$ns" 2>/dev/null || _split_err "split_down: netns $ns not deleted"
        fi
        # Never expected in the host netns; removed should an interrupted split_up have left it.
        if ip link show dev "$ifc" >/dev/null 2>&1; then ip link del "$ifc" 2>/dev/null || true; fi
    done
    [[ ! -e "$_SPLIT_DIR" && ! -e "/run/netns/$_SPLIT_NS_robot" && ! -e "/run/netns/$_SPLIT_NS_operator" ]]
}
