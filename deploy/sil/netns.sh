#!/usr/bin/env bash
# Network namespaces for distributed sim-in-the-loop: three hosts and a router.
#
#   netns.sh up PREFIX        create PREFIX-router, PREFIX-fw, PREFIX-plant, PREFIX-tools
#   netns.sh down PREFIX      kill what runs in them and delete them (idempotent)
#   netns.sh cut PREFIX HOST  take HOST's link down (HOST: fw, plant or tools)
#   netns.sh restore PREFIX HOST
#   netns.sh status PREFIX    one line per namespace: links and addresses
#
# Topology: each host has one veth link to the router namespace, its own /24:
#
#   PREFIX-fw    eth0 10.77.1.2 ---- fw0    10.77.1.1 \
#   PREFIX-plant eth0 10.77.2.2 ---- plant0 10.77.2.1  PREFIX-router (Zenoh router on .1:7447)
#   PREFIX-tools eth0 10.77.3.2 ---- tools0 10.77.3.1 /
#
# The router namespace does not forward IP (a new namespace starts with ip_forward=0), so a
# host reaches nothing but the router: the router + client topology the ACL needs is also
# the only one the network allows. Only these namespaces and loopback are ever addressed.
# Needs root (ip netns).
set -euo pipefail

HOSTS=(fw plant tools)
declare -A NET=([fw]=1 [plant]=2 [tools]=3)

die() { echo "netns.sh: $*" >&2; exit 2; }

[[ $# -ge 2 ]] || die "usage: netns.sh up|down|cut|restore|status PREFIX [HOST]"
CMD="$1"; P="$2"
[[ "$P" =~ ^[a-z][a-z0-9-]{0,30}$ ]] || die "prefix $P: expected lowercase letters, digits and -, up to 31"
R="$P-router"

host_arg() {
    local h="${1:-}"
    [[ -n "$h" && -n "${NET[$h]:-}" ]] || die "host ${h:-(none)}: expected one of ${HOSTS[*]}"
    echo "$h"
}

down() {
    for ns in "$R" "${HOSTS[@]/#/$P-}"; do
        ip netns list | grep -qw "^$ns" || continue
        # Only the processes started inside our own namespaces, by pid.
        for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -TERM "$pid" 2>/dev/null || true; done
    done
    sleep 0.2
    for ns in "$R" "${HOSTS[@]/#/$P-}"; do
        ip netns list | grep -qw "^$ns" || continue
        for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$pid" 2>/dev/null || true; done
        ip netns del "$ns"
    done
}

up() {
    if ip netns list | grep -qw "^$R"; then die "namespaces $P-* exist already: netns.sh down $P first"; fi
    trap 'down' ERR  # a half-built topology is removed, never left behind
    ip netns add "$R"
    ip -n "$R" link set lo up
    for h in "${HOSTS[@]}"; do
        local ns="$P-$h" n="${NET[$h]}"
        ip netns add "$ns"
        ip -n "$ns" link set lo up
        # Made inside the router namespace with the peer moved straight into the host's:
        # no interface ever appears in the caller's namespace.
        ip -n "$R" link add "${h}0" type veth peer name eth0 netns "$ns"
        ip -n "$R" addr add "10.77.$n.1/24" dev "${h}0"
        ip -n "$ns" addr add "10.77.$n.2/24" dev eth0
        ip -n "$R" link set "${h}0" up
        ip -n "$ns" link set eth0 up
    done
    # veth carrier comes up asynchronously: return once every link is really up
    for _ in $(seq 50); do
        local waiting=0
        for h in "${HOSTS[@]}"; do
            ip -n "$P-$h" -br link show eth0 | grep -q ' UP ' || waiting=1
            ip -n "$R" -br link show "${h}0" | grep -q ' UP ' || waiting=1
        done
        [[ $waiting -eq 0 ]] && break
        sleep 0.1
    done
    trap - ERR
}

case "$CMD" in
    up) up ;;
    down) down ;;
    cut) h="$(host_arg "${3:-}")"; ip -n "$R" link set "${h}0" down ;;
    restore) h="$(host_arg "${3:-}")"; ip -n "$R" link set "${h}0" up ;;
    status)
        for ns in "$R" "${HOSTS[@]/#/$P-}"; do
            if ip netns list | grep -qw "^$ns"; then
                echo "$ns: $(ip -n "$ns" -br addr | grep -v '^lo' | tr -s ' ' | tr '\n' ';')"
            else
                echo "$ns: absent"
            fi
        done ;;
    *) die "unknown command $CMD (up, down, cut, restore, status)" ;;
esac
