#!/usr/bin/env bash
# `make docker-check`: build the image and run the stack on a container engine, then stop it.
# Where no engine answers it says "no container engine: skipped" and exits 0; it is not part
# of `make test`.
#
# The containers share the host's network (--network host): that needs no bridge, so it runs
# on an engine started with --bridge=none as well, and the ground tools reach every service on
# 127.0.0.1. The processes, their flags and the mounts are those of compose.yaml; the ports
# are the compose defaults (override with AUV_CHECK_* below if they are taken here).
#
#   ENGINE          the engine's CLI (default docker; podman works the same)
#   BUILD_FLAGS     extra `build` flags (default --network host)
#   BUILD=0         run an image already built as auv-stack:check instead of building it
set -euo pipefail
cd "$(dirname "$0")/.."

ENGINE=${ENGINE:-docker}
BUILD_FLAGS=${BUILD_FLAGS:---network host}
TAG=auv-stack:check
NAME=auv-check
GROUND=${AUV_CHECK_GROUND_PORT:-14550}
VEHICLE=${AUV_CHECK_VEHICLE_PORT:-14560}
WEB=${AUV_CHECK_WEB_PORT:-9090}
GRPC=${AUV_CHECK_GRPC_PORT:-9876}
HEALTHY_S=${AUV_CHECK_HEALTHY_S:-600}   # a cold container compiles every numba kernel first

if ! command -v "$ENGINE" >/dev/null 2>&1 || ! "$ENGINE" info >/dev/null 2>&1; then
    echo "docker-check: no container engine: skipped"
    exit 0
fi

say() { echo "docker-check: $*"; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }'; }
cleanup() {
    "$ENGINE" rm -f "$NAME-viewer" "$NAME-sim" "$NAME-controller" >/dev/null 2>&1 || true
    "$ENGINE" volume rm -f "$NAME-data" >/dev/null 2>&1 || true
}
trap cleanup EXIT
cleanup

if [ "${BUILD:-1}" != 0 ]; then
    t0=$(now)
    # shellcheck disable=SC2086  # BUILD_FLAGS is a list of flags
    "$ENGINE" build $BUILD_FLAGS -f docker/Dockerfile -t "$TAG" .
    say "built $TAG in $(since "$t0") s"
fi
say "$TAG: $("$ENGINE" image inspect -f '{{.Size}}' "$TAG" | awk '{ printf "%.2f GB", $1 / 1e9 }')"

run() {  # run NAME HEALTH-PORT-OR-NONE COMMAND...: a detached service like compose's
    local name=$1 port=$2
    shift 2
    local health=()
    if [ "$port" != none ]; then
        health=(--health-cmd "auv-ground ping --connect 127.0.0.1:$port --timeout 5"
                --health-interval 5s --health-timeout 10s --health-retries 3)
    fi
    "$ENGINE" run -d --name "$NAME-$name" --network host -v "$NAME-data:/data" \
        -v "$PWD/docker/config:/config:ro" "${health[@]}" "$TAG" "$@" >/dev/null
}
ground() {  # auv-ground beside the controller (a new container per command costs a copy of
    # the image on some storage drivers; the one-shot container is run once, for the upload)
    "$ENGINE" exec "$NAME-controller" auv-ground "$@"
}
wait_healthy() {
    local name=$NAME-$1 t=$(now) state
    while true; do
        state=$("$ENGINE" inspect -f '{{.State.Health.Status}}' "$name")
        [ "$state" = healthy ] && { say "$1 healthy after $(since "$t") s"; return; }
        if [ "$("$ENGINE" inspect -f '{{.State.Running}}' "$name")" != true ] ||
            awk -v a="$t" -v b="$(now)" -v m="$HEALTHY_S" 'BEGIN { exit !(b - a > m) }'; then
            say "$1 is $state; its log:"
            "$ENGINE" logs --tail 30 "$name" >&2
            exit 1
        fi
        sleep 2
    done
}

run viewer none rerun --serve-web --bind 127.0.0.1 --port "$GRPC" --web-viewer-port "$WEB"
# No health check on the simulator: it serves its one controller only (vehicle_sim/node.py,
# link/binding.py) and ignores a ground station's ping, so compose.yaml's `auv-ground ping`
# check of the sim never passes. That the sim steps is seen below: the controller is healthy
# and its status shows simulated time.
run sim none auv-sim --listen "127.0.0.1:$VEHICLE" --realtime --scenario 2 \
    --initial-state 0,0,2,0,0,0 --duration 86400 --seed 1 --control-rate 100 \
    --truth-log /data/truth.arrows
run controller "$GROUND" auv-controller --vehicle "127.0.0.1:$VEHICLE" \
    --ground "127.0.0.1:$GROUND" --realtime --control-rate 100 --method aftfontsmc --sysid 1 \
    --home 43.2,5.3,0 --gains /config/gains.toml --save-gains /data/gains.toml \
    --mission-store /data/mission.waypoints \
    --rerun "connect:rerun+http://127.0.0.1:$GRPC/proxy" --flight-log /data/flight.arrows
wait_healthy controller

at="--connect 127.0.0.1:$GROUND"
# shellcheck disable=SC2086  # $at is two words
{
    # compose.yaml's "ground" profile: a one-shot container that uploads the mission
    "$ENGINE" run --rm --network host "$TAG" \
        auv-ground mission upload /opt/auv/missions/scenario2.toml $at
    ground arm $at
    ground start $at
    ground status --once $at
    ground param get GDN_UMAX $at
}
"$ENGINE" exec "$NAME-viewer" python -c \
    "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$WEB', timeout=10)"
say "the viewer's page answers on $WEB"

for svc in viewer controller sim; do
    t=$(now)
    "$ENGINE" stop -t 30 "$NAME-$svc" >/dev/null
    took=$(since "$t")
    code=$("$ENGINE" inspect -f '{{.State.ExitCode}}' "$NAME-$svc")
    say "docker stop $svc: $took s, exit code $code"
    if [ "$svc" = viewer ] && awk -v s="$took" 'BEGIN { exit !(s >= 1.0) }'; then
        say "the viewer took $took s to stop (more than a second)"
        exit 1
    fi
    if [ "$code" = 137 ]; then
        say "$svc was killed (137): it did not stop on SIGTERM"
        exit 1
    fi
done
say "passed"
