#!/usr/bin/env bash
# Prepare a Debian machine to build and run docker/Dockerfile with podman, as root.
#
#   sudo bash docker/podman-host.sh      (make container-test runs it)
#
# 1. apt-get installs what is missing of: podman buildah debootstrap fuse-overlayfs slirp4netns
#    uidmap runc catatonit, with their recommended packages (netavark, aardvark-dns, iptables:
#    what podman's networking uses); nothing when all are there, no apt-get update then either.
# 2. Container engine settings, only where the machine has none of its own:
#    - runtime = "runc": crun refuses the cgroup setup of some hosts (cgroup v1 here);
#    - default_ulimits: podman's default raises nofile/nproc to the host maximum, which needs
#      CAP_SYS_RESOURCE that a nested or restricted host does not have.
#    If /etc/containers/containers.conf is missing it is written with both; if it exists, a
#    setting it already has is left alone and a missing one goes into a drop-in,
#    /etc/containers/containers.conf.d/50-grasp-planner.conf.
# Idempotent: a second run changes nothing.
set -euo pipefail

# catatonit: the init of `podman run --init` (a Recommends of podman, listed so it is never missed)
PACKAGES=(podman buildah debootstrap fuse-overlayfs slirp4netns uidmap runc catatonit)
CONF=/etc/containers/containers.conf
DROPIN=/etc/containers/containers.conf.d/50-grasp-planner.conf
RUNTIME_LINE='runtime = "runc"'
ULIMITS_LINE='default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]'

say() { printf 'podman-host: %s\n' "$*" >&2; }

missing=()
for pkg in "${PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
        missing+=("$pkg")
    fi
done

if ((${#missing[@]})) || [[ ! -f $CONF ]] || ! grep -Eq '^[[:space:]]*runtime[[:space:]]*=' "$CONF" ||
    ! grep -Eq '^[[:space:]]*default_ulimits[[:space:]]*=' "$CONF"; then
    if [[ $(id -u) -ne 0 ]]; then
        say "needs root to install ${missing[*]:-nothing} and to write $CONF; run it with sudo"
        exit 1
    fi
fi

if ((${#missing[@]})); then
    say "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q "${missing[@]}"
else
    say "packages present: ${PACKAGES[*]}"
fi

if [[ ! -f $CONF ]]; then
    say "writing $CONF"
    mkdir -p "$(dirname "$CONF")"
    cat >"$CONF" <<EOF
# Written by grasp-planner's docker/podman-host.sh.
[containers]
# podman's default raises nofile/nproc to the maximum, which needs CAP_SYS_RESOURCE
$ULIMITS_LINE

[engine]
# crun refuses the cgroup setup of this kind of host
$RUNTIME_LINE
EOF
else
    containers=() engine=()
    grep -Eq '^[[:space:]]*default_ulimits[[:space:]]*=' "$CONF" || containers+=("$ULIMITS_LINE")
    grep -Eq '^[[:space:]]*runtime[[:space:]]*=' "$CONF" || engine+=("$RUNTIME_LINE")
    if ((${#containers[@]} + ${#engine[@]})); then
        say "writing $DROPIN ($CONF lacks: ${containers[*]} ${engine[*]})"
        mkdir -p "$(dirname "$DROPIN")"
        {
            echo "# Written by grasp-planner's docker/podman-host.sh: settings $CONF lacks."
            if ((${#containers[@]})); then printf '[containers]\n%s\n' "${containers[@]}"; fi
            if ((${#engine[@]})); then printf '[engine]\n%s\n' "${engine[@]}"; fi
        } >"$DROPIN"
    else
        say "$CONF sets runtime and default_ulimits: left alone"
    fi
fi

say "podman $(podman version --format '{{.Client.Version}}'), runtime $(podman info --format '{{.Host.OCIRuntime.Name}}')"
