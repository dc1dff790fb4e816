#!/usr/bin/env bash
# A local multi-node Ray cluster on loopback (a head and N worker nodes on this machine), for
# trying `ray job submit` and multi-node placement without a cloud. Everything stays on
# 127.0.0.0/8 (shared/RAY.md): the cluster variable, a private HOME with a local provider, a
# usage-stats URL on loopback. Usage:
#   cluster/local_cluster.sh start [WORKERS]   # default 0 workers: the head alone
# Worker nodes: with RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 (needed to keep Ray off the external
# interface) Ray 2.60 refuses to let a second node join ("multi-node clusters are not
# supported"); setting it to 1 lets them join but brings back the external-address probes. So
# WORKERS > 0 also needs DEXTOG_ALLOW_EXTERNAL_PROBES=1 and is not for tests or CI.
#   cluster/local_cluster.sh submit -- python -m dextog_dist.loop --config configs/debug.yaml
#   cluster/local_cluster.sh stop
set -euo pipefail
STATE="${DEXTOG_RAY_STATE:-/tmp/dextog-ray-local}"
export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 RAY_USAGE_STATS_REPORT_URL=http://127.0.0.1:9/
export HOME="$STATE/home" RAY_AUTH_MODE=token TMPDIR="$STATE/tmp"
RAY="${RAY:-ray}"
case "${1:-}" in
  start)
    if [ "${2:-0}" -gt 0 ] && [ "${DEXTOG_ALLOW_EXTERNAL_PROBES:-0}" != 1 ]; then
      echo "worker nodes need DEXTOG_ALLOW_EXTERNAL_PROBES=1 (see the comment at the top)" >&2; exit 2
    fi
    mkdir -p "$HOME" "$TMPDIR" "$STATE/t"
    echo 'provider: {type: local}' > "$HOME/ray_bootstrap_config.yaml"
    "$RAY" get-auth-token --generate >/dev/null
    "$RAY" start --head --num-cpus=2 --temp-dir="$STATE/t" --dashboard-host=127.0.0.1 --disable-usage-stats \
      --port=6390 >/dev/null
    for _ in $(seq 1 "${2:-0}"); do
      RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=1 "$RAY" start --address=127.0.0.1:6390 --num-cpus=1 >/dev/null
    done
    echo "export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 RAY_AUTH_MODE=token HOME=$HOME TMPDIR=$TMPDIR"
    ;;
  submit)
    shift; [ "${1:-}" = "--" ] && shift
    # Right after `start` the head's job agent may not have registered yet (Ray answers 500 "No
    # available agent to submit job"; seen on a loaded machine): try again for up to a minute.
    err="$STATE/submit.err"
    for try in $(seq 1 20); do
      set +e
      "$RAY" job submit --address http://127.0.0.1:8265 --working-dir . -- "$@" 2> >(tee "$err" >&2)
      rc=$?
      set -e
      wait  # the tee
      grep -q "No available agent" "$err" 2>/dev/null || exit "$rc"
      echo "local_cluster.sh: the job agent is not up yet (try $try of 20); waiting 3 s" >&2
      sleep 3
    done
    exit "$rc"
    ;;
  stop)
    "$RAY" stop >/dev/null 2>&1 || true
    rm -f "$STATE/t/ray_current_cluster"
    ;;
  *) echo "usage: $0 start [WORKERS] | submit -- CMD... | stop" >&2; exit 2 ;;
esac
