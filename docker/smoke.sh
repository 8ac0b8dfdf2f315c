#!/usr/bin/env bash
# Build the lab image with podman and check a container of it the way docker/compose.yaml runs it.
#
#   bash docker/smoke.sh                 (make container-test: host setup, base image, then this)
#   bash docker/smoke.sh --print-run     (only print the `podman run` arguments, one a line)
#
# 1. Builds docker/Dockerfile (context: the repository root) as grasp-planner:<version>, in the
#    docker format (the OCI format drops HEALTHCHECK). If the machine's CA bundle exists it is
#    mounted read-only into the build and pip is pointed at it (a TLS-intercepting proxy); it
#    does not enter the image. Prints the build time and the image and virtualenv sizes, and
#    fails if the image (its size as `podman image inspect` reports it, in MB of 10^6 bytes) is
#    over IMAGE_BUDGET_MB or the virtualenv over VENV_BUDGET_MB.
# 2. Runs it hardened as the compose file does: an init as PID 1, read-only root, /tmp a 256 MiB
#    tmpfs, all capabilities dropped, no-new-privileges, 2 GiB of memory, 2 CPUs (at most the
#    machine's), a named volume for the mesh store, the compose file's GRASP_* settings (read
#    from it); published on 127.0.0.1 only, on a free port. tests/test_docker.py checks these
#    against the compose file.
# 3. Checks over HTTP (docker/smoke_http.py): readiness (and how long it took), liveness, the
#    docs page and its assets, a plan on the demo mesh with grasps, an STL upload and a plan on
#    it (compared with the host's CLI when .venv exists), the mesh listing, force closure,
#    the demo hand and an uploaded URDF planning the same grasps, every example request of
#    /openapi.json (both friction models, whole grasps, clarabel's contact forces), metrics.
# 4. Checks in the container: every process runs as uid/gid 10001; no capability; no new
#    privileges; the root is read-only and /tmp writable; the memory limit; the image's
#    HEALTHCHECK is there and `podman healthcheck run` passes; SIGTERM stops it cleanly.
# 5. The mesh store: its volume belongs to uid 10001; the container started again serves and
#    lists the mesh uploaded before the stop, and plans on it.
# The container and its volume are removed at the end, whatever happened. Exit status 0 only
# if all passed.
#
# Environment: IMAGE (tag to build), PULL (base image pull policy, default missing), CA_BUNDLE
# (the bundle to mount; empty: none), IMAGE_BUDGET_MB, VENV_BUDGET_MB, NO_CACHE=1 (build without the layer cache).
set -euo pipefail
cd "$(dirname "$0")/.."

version=$(sed -nE 's/^version = "([^"]+)"/\1/p' pyproject.toml | head -n1)
IMAGE=${IMAGE:-grasp-planner:$version}
PULL=${PULL:-missing}
# issue 26 goal 3: the image <= 400 MB; 330 MB measured (docker/README.md, Image size)
VENV_BUDGET_MB=${VENV_BUDGET_MB:-275}
IMAGE_BUDGET_MB=${IMAGE_BUDGET_MB:-345}
NAME=grasp-smoke-$$
STORE=grasp-smoke-store-$$
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
say() { printf '\nsmoke: %s\n' "$*"; }
# podman runs the periodic health checks from systemd timers; on a machine without systemd it
# cannot, and says so on every start and stop (harmless): that one message is filtered out, and
# the check is run by hand below either way.
quiet_timer() { grep -v 'unable to get systemd connection' >&2 || true; }
fail() {
    printf 'smoke: FAILED: %s\n' "$*" >&2
    exit 1
}

# ------------------------------------------------------------------ how the container runs
# The compose file's settings, one source of truth: its `GRASP_NAME: "value"` lines.
mapfile -t settings < <(sed -nE \
    's/^[[:space:]]+(GRASP_[A-Z_]+):[[:space:]]*"?([^"]*)"?[[:space:]]*$/\1=\2/p' docker/compose.yaml)
((${#settings[@]})) || fail "no GRASP_ settings found in docker/compose.yaml"
envs=()
for kv in "${settings[@]}"; do envs+=(--env "$kv"); done
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cpus=$(($(nproc) < 2 ? $(nproc) : 2))
# shellcheck disable=SC2054  # the comma is tmpfs's option separator, not an array separator
run=(run --detach --name "$NAME" --init
    --read-only --tmpfs /tmp:size=256m,mode=1777
    --cap-drop ALL --security-opt no-new-privileges:true
    --memory 2g --cpus "$cpus"
    --volume "$STORE:/var/lib/grasp-planner"
    --publish "127.0.0.1:$port:8000" "${envs[@]}" "$IMAGE")
if [[ ${1:-} == --print-run ]]; then
    printf '%s\n' "${run[@]}"
    exit 0
fi

command -v podman >/dev/null || fail "podman not found (make container-test installs it on Debian)"
if [[ -z ${CA_BUNDLE+set} ]]; then
    CA_BUNDLE=
    for ca in "${PIP_CERT:-}" "${SSL_CERT_FILE:-}" /etc/ssl/certs/ca-certificates.crt; do
        if [[ -n $ca && -f $ca ]]; then
            CA_BUNDLE=$ca
            break
        fi
    done
fi

cleanup() {
    local rc=$?
    if podman container exists "$NAME" 2>/dev/null; then
        if ((rc != 0)); then
            echo "--- last log lines of $NAME" >&2
            podman logs --tail 40 "$NAME" >&2 || true
        fi
        podman rm --force --time 0 "$NAME" >/dev/null 2>&1 || true
    fi
    podman volume rm --force "$STORE" >/dev/null 2>&1 || true
    rm -f "/tmp/$NAME.build.log" "/tmp/$NAME.id"
    if ((rc == 0)); then echo "smoke: all checks passed"; else echo "smoke: FAILED (exit $rc)" >&2; fi
}
trap cleanup EXIT

# ------------------------------------------------------------------------------------- build
build=(build --pull="$PULL" --format docker --file docker/Dockerfile --tag "$IMAGE"
    --build-arg "VERSION=$version")
if [[ -n $CA_BUNDLE ]]; then
    build+=(--volume "$CA_BUNDLE:/run/host-ca.crt:ro" --build-arg PIP_CERT=/run/host-ca.crt)
fi
cache=cached
if [[ ${NO_CACHE:-0} == 1 ]]; then
    build+=(--no-cache)
    cache="no cache"
fi
say "build $IMAGE (${CA_BUNDLE:+CA bundle $CA_BUNDLE mounted, }pull=$PULL, $cache)"
previous=$(podman image inspect --format '{{.Id}}' "$IMAGE" 2>/dev/null || true)
t0=$(date +%s.%N)
podman "${build[@]}" . >"/tmp/$NAME.build.log" 2>&1 || {
    tail -n 40 "/tmp/$NAME.build.log" >&2
    fail "build failed"
}
t1=$(date +%s.%N)
# the image this build replaced (its own copy of the virtualenv, 250 MB) would only fill the disk
current=$(podman image inspect --format '{{.Id}}' "$IMAGE")
if [[ -n $previous && $previous != "$current" ]]; then podman rmi "$previous" >/dev/null 2>&1 || true; fi
size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
venv_mb=$(podman run --rm --network none --no-healthcheck --entrypoint du "$IMAGE" -sm /opt/venv | cut -f1)
base_ref=$(sed -nE 's/^FROM ([^ ]+) AS root/\1/p' docker/Dockerfile)
base_size=$(podman image inspect --format '{{.Size}}' "$base_ref" 2>/dev/null || echo 0)
echo "  built in $(elapsed "$t0" "$t1") s; image $((size / 1000000)) MB" \
    "(base $((base_size / 1000000)) MB, /opt/venv $venv_mb MB)"
((venv_mb <= VENV_BUDGET_MB)) || fail "/opt/venv is $venv_mb MB, over VENV_BUDGET_MB=$VENV_BUDGET_MB"
((size <= IMAGE_BUDGET_MB * 1000000)) ||
    fail "the image is $((size / 1000000)) MB (podman image inspect), over IMAGE_BUDGET_MB=$IMAGE_BUDGET_MB"
# the packages' data files (vendored assets under service/static) made it into the image; the
# re-vendor scripts (*.sh) are kept out of the wheel on purpose (pyproject exclude-package-data)
# shellcheck disable=SC2016  # expanded by the container's shell
shipped=$(podman run --rm --network none --no-healthcheck --entrypoint sh "$IMAGE" -c \
    'cd /opt/venv/lib/python3.11/site-packages && find planner service -type f ! -name "*.py" ! -name "*.pyc" | sort')
wanted=$(find planner service -type f ! -name '*.py' ! -name '*.pyc' ! -name '*.sh' ! -path '*/__pycache__/*' | sort)
lost=$(comm -23 <(echo "$wanted") <(echo "$shipped") | grep -v '^$' || true)
[[ -z $lost ]] || fail "package data missing from the image: $lost"
echo "  package data in the image: $(echo "$wanted" | grep -c . || true) files of planner/ and service/, all there"
health=$(podman image inspect --format '{{json .Config.Healthcheck}}' "$IMAGE")
[[ $health == *healthz* ]] || fail "the image has no HEALTHCHECK (built in OCI format?): $health"

# ------------------------------------------------------------------------------------ run it
say "podman ${run[*]}"
started=$(date +%s.%N)
podman "${run[@]}" >/dev/null 2> >(quiet_timer)

say "HTTP checks on 127.0.0.1:$port"
py=python3
[[ -x .venv/bin/python ]] && py=.venv/bin/python
"$py" docker/smoke_http.py --url "http://127.0.0.1:$port" --wait 120 --started "$started" \
    --id-file "/tmp/$NAME.id" || fail "HTTP checks"

# ---------------------------------------------------------------------- inside the container
say "container checks"
cexec() { podman exec "$NAME" "$@"; }

# every process of the container (the init as PID 1, the server, its workers, this exec) as 10001
# shellcheck disable=SC2016  # expanded by the container's shell
ids=$(cexec sh -c 'for f in /proc/[0-9]*/status; do grep -E "^(Uid|Gid):" "$f"; done' |
    awk '{ print $2, $3, $4, $5 }' | sort -u)
[[ $ids == "10001 10001 10001 10001" ]] || fail "processes not all uid/gid 10001: $ids"
count=$(cexec sh -c 'ls -d /proc/[0-9]* | wc -l')
echo "  uid and gid 10001 (real, effective, saved, fs) for all $count processes"

caps=$(cexec sh -c 'grep -E "^Cap(Inh|Prm|Eff|Bnd|Amb):" /proc/1/status' | awk '{ print $2 }' | sort -u)
[[ $caps == 0000000000000000 ]] || fail "capabilities left: $caps"
nnp=$(cexec sh -c 'grep ^NoNewPrivs: /proc/1/status' | awk '{ print $2 }')
[[ $nnp == 1 ]] || fail "NoNewPrivs is $nnp"
echo "  no capability (inheritable, permitted, effective, bounding, ambient); NoNewPrivs 1"

if cexec sh -c 'touch /opt/venv/x' 2>/dev/null; then fail "the root file system is writable"; fi
cexec sh -c 'touch /tmp/x && rm /tmp/x' || fail "/tmp is not writable"
tmpfs=$(cexec sh -c 'grep " /tmp " /proc/mounts')
[[ $tmpfs == *tmpfs*size=262144k* ]] || fail "/tmp is not a 256 MiB tmpfs: $tmpfs"
echo "  root read-only; /tmp a writable 256 MiB tmpfs"

mem=$(podman inspect --format '{{.HostConfig.Memory}}' "$NAME")
cg=$(cexec sh -c 'cat /sys/fs/cgroup/memory.max 2>/dev/null || cat /sys/fs/cgroup/memory/memory.limit_in_bytes')
[[ $mem == 2147483648 && $cg == 2147483648 ]] || fail "memory limit $mem (cgroup: $cg), expected 2 GiB"
echo "  memory limit 2 GiB (the container's cgroup: $cg)"

# the kernels are the ones compiled ahead of time (docker/aot.py): numba cannot be imported, and
# the processes that planned above (the server's planning workers) have the AOT module mapped
# and no LLVM
if cexec python -c "import numba" 2>/dev/null; then fail "numba is importable in the image"; fi
# shellcheck disable=SC2016  # expanded by the container's shell
aot=$(cexec sh -c 'grep -l "planner/_aot_kernels" /proc/[0-9]*/maps 2>/dev/null | wc -l')
# shellcheck disable=SC2016
llvm=$(cexec sh -c 'grep -l "llvmlite" /proc/[0-9]*/maps 2>/dev/null | wc -l')
((aot >= 1)) || fail "no process of the container has planner/_aot_kernels mapped"
((llvm == 0)) || fail "$llvm processes have llvmlite mapped"
echo "  numba not importable; the AOT kernels mapped in $aot processes, llvmlite in none"

podman healthcheck run "$NAME" >/dev/null || fail "podman healthcheck run: unhealthy"
state=$(podman inspect --format '{{.State.Health.Status}}' "$NAME")
[[ $state == healthy ]] || fail "health status $state after a passing check"
echo "  the image's HEALTHCHECK (GET /healthz): podman healthcheck run -> $state"

t=$(date +%s.%N)
podman stop --time 45 "$NAME" >/dev/null 2> >(quiet_timer)
code=$(podman inspect --format '{{.State.ExitCode}}' "$NAME")
echo "  SIGTERM: stopped in $(elapsed "$t" "$(date +%s.%N)") s, exit code $code"
[[ $code == 0 ]] || fail "exit code $code after SIGTERM, expected 0 (a clean drain)"

# ------------------------------------------------------------------ the store after a restart
say "restart: the uploaded mesh is still there (volume $STORE)"
owner=$(podman run --rm --network none --no-healthcheck --volume "$STORE:/var/lib/grasp-planner" \
    --entrypoint stat "$IMAGE" -c %u:%g /var/lib/grasp-planner)
[[ $owner == 10001:10001 ]] || fail "the store's volume belongs to $owner, not 10001:10001"
started=$(date +%s.%N)
podman start "$NAME" >/dev/null 2> >(quiet_timer)
"$py" docker/smoke_http.py --url "http://127.0.0.1:$port" --wait 120 --started "$started" \
    --stored-id "$(cat "/tmp/$NAME.id")" || fail "the mesh store after a restart"
podman stop --time 45 "$NAME" >/dev/null 2> >(quiet_timer)
