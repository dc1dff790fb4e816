#!/usr/bin/env bash
# A local Ray cluster on loopback (a head and N worker nodes on this machine), for trying
# `ray job submit` and multi-node placement without a cloud. Everything stays on 127.0.0.0/8
# (shared/RAY.md). Usage:
#   cluster/local_cluster.sh start                # the head alone (RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0), in a
#                                                 # PID namespace where allowed, so `stop` ends its processes only
#   cluster/local_cluster.sh start N [RES...]     # a head and N workers in a fresh network namespace;
#                                                 # RES: each node's custom resources as JSON, head first,
#                                                 # e.g. '{"learner":2}' '{"sampler":1}' '{"verifier":1}'
#   cluster/local_cluster.sh submit [--no-wait] [--no-upload] -- python -m dextog_dist.loop --config configs/debug.yaml
#   cluster/local_cluster.sh exec -- CMD...       # CMD where the cluster's clients can reach it
#   cluster/local_cluster.sh stop
# Why a namespace for workers: Ray 2.6x refuses a second node while the variable above is 0, and
# with it at 1 it probes the external interface. A namespace that holds only loopback has no route
# out, so the probes fail and every node binds 127.0.0.1 (the shared/RAY.md recipe). Needs root or
# unprivileged user namespaces (`unshare -r`); without either, `start N` fails saying so.
# Stop with `stop`: it ends the namespace and with it every process of the cluster.
set -euo pipefail
STATE="${DEXTOG_RAY_STATE:-/tmp/dextog-ray-local}"
export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 RAY_USAGE_STATS_REPORT_URL=http://127.0.0.1:9/
export HOME="$STATE/home" RAY_AUTH_MODE=token TMPDIR="$STATE/tmp"
RAY="${RAY:-ray}"
NSPID="$STATE/ns.pid"  # the namespace's first process (its PID 1), as the host sees it
NONE='{}'
HEAD=(start --head --port=6390 --temp-dir="$STATE/t" --dashboard-host=127.0.0.1 --disable-usage-stats)

in_ns() {  # run "$@" inside the cluster's namespace when there is one
  if [ -e "$STATE/ready" ] && [ ! -s "$NSPID" ]; then
    echo "local_cluster.sh: the namespace of $STATE is gone; run stop, then start" >&2; exit 2
  elif [ -s "$NSPID" ]; then
    if [ "$(cat "$STATE/ns.mode" 2>/dev/null)" = pid ]; then  # the host's network: its loopback rules
      nsenter -t "$(cat "$NSPID")" -p -m --wd="$PWD" --preserve-credentials -- env RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 "$@"
    else  # inside a network namespace the cluster variable is 1: nothing there can reach past loopback
      nsenter -t "$(cat "$NSPID")" -n -p -m --wd="$PWD" --preserve-credentials -- env RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=1 "$@"
    fi
  else
    "$@"
  fi
}

case "${1:-}" in
  start)
    workers="${2:-0}"
    case "$workers" in ''|*[!0-9]*) echo "start: WORKERS must be a count, got '$workers'" >&2; exit 2 ;; esac
    if [ -e "$STATE/running" ]; then
      echo "start: a cluster of $STATE is running; stop it first" >&2; exit 2
    fi
    mkdir -p "$HOME" "$TMPDIR" "$STATE/t"
    touch "$STATE/running"
    rm -f "$NSPID" "$STATE/ready" "$STATE/failed"
    echo 'provider: {type: local}' > "$HOME/ray_bootstrap_config.yaml"
    # The head alone: in a PID namespace of its own where one is allowed (`ray stop` inside sees
    # only this cluster, never another Ray of the machine), else as a plain `ray start`.
    mode=net; [ "$workers" -eq 0 ] && mode=pid
    flags=(-p -f --mount-proc); [ "$mode" = net ] && flags=(-n "${flags[@]}")
    if unshare "${flags[@]}" true 2>/dev/null; then ns=(unshare "${flags[@]}")
    elif unshare -r "${flags[@]}" true 2>/dev/null; then ns=(unshare -r "${flags[@]}")
    elif [ "$mode" = pid ]; then
      "$RAY" get-auth-token --generate >/dev/null
      "$RAY" "${HEAD[@]}" --num-cpus=2 --resources="${3:-$NONE}" >/dev/null
      echo "export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 RAY_AUTH_MODE=token HOME=$HOME TMPDIR=$TMPDIR"
      exit 0
    else
      echo "start: worker nodes need a network namespace (root, or unprivileged user namespaces for" \
           "'unshare -r'); neither is allowed here" >&2; exit 2
    fi
    shift; [ $# -gt 0 ] && shift
    echo "$mode" > "$STATE/ns.mode"
    # The namespace lives as long as its first process: detached, it holds the cluster until `stop`.
    setsid "${ns[@]}" bash "$0" _in_namespace "$workers" "$mode" "$@" >"$STATE/cluster.log" 2>&1 < /dev/null &
    holder=$!
    touch "$STATE/namespace"  # from here on `stop` ends the namespace, never a `ray stop` outside it
    # The namespace's PID 1 is unshare's child (setsid may have forked once more above it).
    p="$holder"
    for _ in $(seq 1 100); do
      tr '\0' ' ' < "/proc/$p/cmdline" 2>/dev/null | grep -q "^bash .*_in_namespace" && break
      c="$(cat "/proc/$p/task/$p/children" 2>/dev/null || true)"; [ -n "$c" ] && p="${c%% *}"
      sleep 0.05
    done
    echo "$p" > "$STATE/ns.starting"
    fail() {
      echo "start: the cluster did not come up: $1" >&2; tail -20 "$STATE/cluster.log" >&2
      kill -9 "$p" 2>/dev/null || true  # ends the namespace and whatever started in it
      rm -f "$STATE/running" "$STATE/namespace" "$STATE/ns.starting" "$STATE/ns.mode"; exit 1
    }
    for _ in $(seq 1 900); do  # up to 3 minutes: four `ray start` on two busy cores take ~30-40 s
      [ -e "$STATE/ready" ] && break
      if [ -e "$STATE/failed" ] || ! kill -0 "$holder" 2>/dev/null; then fail "a node failed to start"; fi
      sleep 0.2
    done
    [ -e "$STATE/ready" ] || fail "not up in 3 minutes"
    mv "$STATE/ns.starting" "$NSPID"
    echo "cluster up: $((workers + 1)) nodes; run clients with: $0 exec -- CMD"
    ;;
  _in_namespace)  # the namespace's PID 1 (started by `start N`)
    workers="$2"; mode="$3"; shift 3
    res() { local i="$1"; shift; local a=("$@"); echo "${a[$i]:-$NONE}"; }
    trap 'touch "$STATE/failed"' ERR
    "$RAY" get-auth-token --generate >/dev/null
    if [ "$mode" = pid ]; then  # the host's network, as a plain `ray start --head`
      "$RAY" "${HEAD[@]}" --num-cpus=2 --resources="$(res 0 "$@")" >/dev/null
    else
      ip link set lo up
      export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=1
      # A small object store per node: the defaults (30% of memory each) would overcommit /dev/shm.
      common=(--node-ip-address=127.0.0.1 --num-cpus=2 --object-store-memory=200000000 --disable-usage-stats)
      "$RAY" "${HEAD[@]}" --resources="$(res 0 "$@")" "${common[@]}" >/dev/null
      # One after another: started side by side on two busy cores, workers missed their
      # registration deadline ("The current node timed out during startup") or never came up.
      for i in $(seq 1 "$workers"); do
        "$RAY" start --address=127.0.0.1:6390 --resources="$(res "$i" "$@")" "${common[@]}" >/dev/null
      done
    fi
    # `ray start` returns before its node has registered: ready means every node alive in the
    # head's state API (which the job submissions go through as well).
    alive=0
    for _ in $(seq 1 120); do
      alive="$("$RAY" list nodes --format json --filter state=ALIVE 2>/dev/null \
        | python3 -c 'import json, sys; print(len(json.load(sys.stdin)))' 2>/dev/null || echo 0)"
      [ "$alive" -eq $((workers + 1)) ] && break
      sleep 1
    done
    if [ "$alive" -ne $((workers + 1)) ]; then
      echo "$alive of $((workers + 1)) nodes alive after 2 minutes" >&2; touch "$STATE/failed"; exit 1
    fi
    touch "$STATE/ready"
    trap - ERR
    sleep infinity &
    wait
    ;;
  submit)
    shift
    nowait=() upload=(--working-dir .)
    [ "${1:-}" = "--no-wait" ] && { nowait=(--no-wait); shift; }
    # --no-upload: the code the nodes import is the installed project (every node here shares this
    # machine's files), not a working-dir package; paths in CMD must then be absolute.
    [ "${1:-}" = "--no-upload" ] && { upload=(); shift; }
    [ "${1:-}" = "--" ] && shift
    # Right after `start` the head's job agent may not have registered yet (Ray answers 500 "No
    # available agent to submit job"; seen on a loaded machine): try again for up to a minute.
    err="$STATE/submit.err"
    for try in $(seq 1 20); do
      set +e
      in_ns "$RAY" job submit "${nowait[@]}" --address http://127.0.0.1:8265 "${upload[@]}" -- "$@" \
        2> >(tee "$err" >&2)
      rc=$?
      set -e
      wait  # the tee
      grep -q "No available agent" "$err" 2>/dev/null || exit "$rc"
      echo "local_cluster.sh: the job agent is not up yet (try $try of 20); waiting 3 s" >&2
      sleep 3
    done
    exit "$rc"
    ;;
  exec)
    shift; [ "${1:-}" = "--" ] && shift
    in_ns "$@"
    ;;
  stop)
    if [ -s "$NSPID" ]; then
      in_ns "$RAY" stop >/dev/null 2>&1 || true
      kill -9 "$(cat "$NSPID")" 2>/dev/null || true  # the namespace's PID 1: the kernel ends the rest
      rm -f "$NSPID" "$STATE/namespace" "$STATE/ns.mode"
    elif [ -e "$STATE/namespace" ]; then  # a namespace start cut short: end it, touch nothing else
      [ -s "$STATE/ns.starting" ] && kill -9 "$(cat "$STATE/ns.starting")" 2>/dev/null || true
      rm -f "$STATE/namespace" "$STATE/ns.starting" "$STATE/ns.mode"
    else
      RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 "$RAY" stop >/dev/null 2>&1 || true
    fi
    rm -f "$STATE/t/ray_current_cluster" "$STATE/ready" "$STATE/failed" "$STATE/running"
    ;;
  *) echo "usage: $0 start [WORKERS [RESOURCES_JSON...]] | submit [--no-wait] [--no-upload] -- CMD... | exec -- CMD... | stop" >&2
     exit 2 ;;
esac
