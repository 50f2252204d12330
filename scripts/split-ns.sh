#!/usr/bin/env bash
# Two emulated hosts, "robot" and "operator", on one Linux machine (root):
#   split-ns.sh up NAME     run NAME ([a-z0-9]{1,10}); prints SIDE_ip, SIDE_ns, SIDE_mnt (key=value)
#   split-ns.sh down NAME   kill, unmount, delete all of NAME (only); exit 1 if any is left
#   split-ns.sh link-down|link-up NAME;  netem NAME DELAY JITTER LOSS (e.g. 20ms 5ms 1%, both ends)
#   split-ns.sh netem-available         exit 0 if the kernel has the netem qdisc
# Each side is a netns and a persistent mount ns (bound on SIDE_mnt) with fresh
# tmpfs on /dev/shm and /tmp/iceoryx2: iceoryx2 on one side sees neither the
# other's shared memory nor the host's. Run CMD on a side with
#   nsenter --net=/run/netns/SIDE_ns --mount=SIDE_mnt --wd="$PWD" -- CMD...
set -uo pipefail
err() { echo "split-ns: $*" >&2; }
[[ $# -ge 1 ]] || { err "usage: split-ns.sh up|down|link-down|link-up|netem|netem-available [NAME ...]"; exit 2; }
CMD=$1 NAME=${2:-}
DIR=/run/rrr-split/$NAME NS_robot=rrr-$NAME-robot NS_operator=rrr-$NAME-operator
IF_robot=rs-$NAME-r IF_operator=rs-$NAME-o # inside the run's netns: need only fit IFNAMSIZ
# Run inside a side's new netns and mount ns, whose mounts are private: nothing
# propagates back. RRR_SPLIT_FAIL_MOUNT=1 makes it fail (to test that `up` undoes).
# shellcheck disable=SC2016
MNT_SETUP='
set -e
[ -z "${RRR_SPLIT_FAIL_MOUNT:-}" ] || exit 1
mount -t tmpfs -o mode=1777,nosuid,nodev rrr-shm /dev/shm
mkdir -p /tmp/iceoryx2 && mount -t tmpfs -o mode=0755,nosuid,nodev rrr-iox2 /tmp/iceoryx2
# A sysfs mounted inside the netns shows its interfaces (as ip netns exec does).
umount -l /sys && mount -t sysfs rrr-sys /sys
# Our copies of other namespace files would keep those namespaces alive: drop them.
if mountpoint -q /run/netns; then umount -R -l /run/netns; fi
for d in /run/rrr-split/*/; do if mountpoint -q "$d"; then umount -R -l "$d"; fi; done
'
# link up|down: both ends; up also restores the multicast route zenoh's
# scouting needs (link down deletes it) and waits for carrier.
link() {
    local ns ifc i
    ip -n "$NS_robot" link set "$IF_robot" "$1" && ip -n "$NS_operator" link set "$IF_operator" "$1" || return 1
    [[ $1 == up ]] || return 0
    for ns in robot operator; do
        ifc=IF_$ns ns=NS_$ns
        ip -n "${!ns}" route replace 224.0.0.0/4 dev "${!ifc}" || return 1
        for ((i = 0; i < 40; i++)); do
            [[ "$(ip -n "${!ns}" -o link show dev "${!ifc}")" == *"state UP"* ]] && break || sleep 0.05
        done
    done
}
# netem_available: netem on a throwaway veth in a throwaway netns.
netem_available() {
    local ns="rrr-probe-$$-$RANDOM" ok=1
    ip netns add "$ns" 2>/dev/null || return 1
    ip -n "$ns" link add p0 type veth peer name p1 2>/dev/null &&
        tc -n "$ns" qdisc add dev p0 root netem delay 1ms 2>/dev/null && ok=0
    ip netns del "$ns" 2>/dev/null
    return "$ok"
}
up_steps() { # 10.R.0.0/24: the addresses exist only inside the run's namespaces.
    local r=$(($(printf %s "$NAME" | cksum | cut -d' ' -f1) % 100 + 100)) side ns
    ip netns add "$NS_robot" && ip netns add "$NS_operator" || return 1
    # Created straight inside the namespaces: the host never holds the veth.
    ip -n "$NS_robot" link add "$IF_robot" type veth peer name "$IF_operator" netns "$NS_operator" &&
        ip -n "$NS_robot" addr add "10.$r.0.1/24" dev "$IF_robot" && ip -n "$NS_robot" link set lo up &&
        ip -n "$NS_operator" addr add "10.$r.0.2/24" dev "$IF_operator" && ip -n "$NS_operator" link set lo up &&
        link up || return 1
    # The ns files must sit on a private mount, or unshare cannot bind them.
    mkdir -p "$DIR" && mount --bind "$DIR" "$DIR" && mount --make-private "$DIR" || return 1
    for side in robot operator; do
        ns=NS_$side
        touch "$DIR/$side.mnt" && nsenter --net="/run/netns/${!ns}" \
            unshare --mount="$DIR/$side.mnt" --propagation private sh -c "$MNT_SETUP" ||
            { err "mount namespace for $side failed"; return 1; }
    done
    printf '%s\n' "robot_ip=10.$r.0.1" "operator_ip=10.$r.0.2" "robot_ns=$NS_robot" \
        "operator_ns=$NS_operator" "robot_mnt=$DIR/robot.mnt" "operator_mnt=$DIR/operator.mnt"
}
# pids: processes in any of the run's net or mount namespaces (ip netns pids
# would miss one that left the netns but kept the mount ns).
pids() {
    local inodes=() f p link
    for f in "/run/netns/$NS_robot" "/run/netns/$NS_operator" "$DIR/robot.mnt" "$DIR/operator.mnt"; do
        mountpoint -q "$f" 2>/dev/null && inodes+=("[$(stat -c %i "$f")]")
    done
    for p in /proc/[0-9]*; do
        for link in "$p/ns/net" "$p/ns/mnt"; do
            link=$(readlink "$link" 2>/dev/null) || continue
            for f in "${inodes[@]}"; do [[ $link == *"$f" ]] && { echo "${p#/proc/}"; continue 3; }; done
        done
    done
}
down() { # every step checks what exists, so any partial state is fine
    local p i side ns ifc sig
    for sig in TERM KILL; do
        for ((i = 0; i < 20; i++)); do
            p=$(pids); [[ -z $p ]] && break
            ((i == 0)) && kill "-$sig" $p 2>/dev/null
            sleep 0.1
        done
    done
    for side in robot operator; do
        if mountpoint -q "$DIR/$side.mnt" 2>/dev/null; then
            # Free the tmpfs now, even if something still pins the namespace.
            nsenter --mount="$DIR/$side.mnt" umount -l /dev/shm /tmp/iceoryx2 2>/dev/null
            umount "$DIR/$side.mnt" 2>/dev/null || umount -l "$DIR/$side.mnt"
        fi
    done
    if [[ -d $DIR ]]; then
        mountpoint -q "$DIR" && { umount "$DIR" 2>/dev/null || umount -l "$DIR"; }
        rm -f "$DIR/robot.mnt" "$DIR/operator.mnt"
        rmdir "$DIR" || err "down: $DIR not removed"
    fi
    for side in robot operator; do
        ns=NS_$side ifc=IF_$side
        if [[ -e /run/netns/${!ns} ]]; then
            # The veth deleted now, not when the kernel reaps the netns: its name is free at once.
            ip -n "${!ns}" link del "${!ifc}" 2>/dev/null
            ip netns del "${!ns}" || err "down: netns ${!ns} not deleted"
        fi
        ip link show dev "${!ifc}" >/dev/null 2>&1 && ip link del "${!ifc}" # never expected on the host
    done
    [[ ! -e $DIR && ! -e /run/netns/$NS_robot && ! -e /run/netns/$NS_operator ]]
}
[[ $CMD == netem-available ]] && { netem_available; exit; }
[[ $NAME =~ ^[a-z0-9]{1,10}$ ]] || { err "bad run name '$NAME' (want [a-z0-9]{1,10})"; exit 2; }
case "$CMD" in
    up)
        [[ -e /run/netns/$NS_robot || -e /run/netns/$NS_operator || -e $DIR ]] &&
            { err "run '$NAME' already exists (split-ns.sh down $NAME first)"; exit 1; }
        up_steps || { err "up $NAME failed; tearing down"; down; exit 1; } ;;
    down) down ;;
    link-down | link-up) link "${CMD#link-}" ;;
    netem)
        [[ $# -eq 5 ]] || { err "usage: split-ns.sh netem NAME DELAY JITTER LOSS"; exit 2; }
        netem_available || { err "netem: the kernel has no netem qdisc"; exit 1; }
        tc -n "$NS_robot" qdisc replace dev "$IF_robot" root netem delay "$3" "$4" loss "$5" &&
            tc -n "$NS_operator" qdisc replace dev "$IF_operator" root netem delay "$3" "$4" loss "$5" ;;
    *) err "unknown command '$CMD'"; exit 2 ;;
esac
