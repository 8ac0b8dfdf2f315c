#!/usr/bin/env bash
# A stand-in for the Dockerfile's base image, for machines that reach no image registry.
#
#   sudo bash docker/base-image.sh       (make container-test runs it)
#
# docker/Dockerfile starts FROM python:3.11-slim-bookworm. Where that cannot be pulled, this
# script makes a local image under the same name (docker.io/library/python:3.11-slim-bookworm):
# a Debian bookworm minbase from debootstrap with python3, python3-venv and ca-certificates,
# /usr/local/bin/python and python3 linked to Debian's python3 (where the official image has its
# own CPython), and the official slim images' dpkg filter (no docs, man pages or locales). It
# needs podman, debootstrap and root. The Debian mirror is the one this machine's apt already
# uses (read from `apt-get indextargets`, so both sources.list formats work); debootstrap checks
# it against Debian's archive keyring.
#
# Does nothing when an image of that name exists (pulled or made before). Otherwise it first tries
# to pull the real image (a machine with a registry gets it), then makes the stand-in. STANDIN=1
# skips the pull; FORCE=1 remakes the stand-in even if an image of that name exists.
set -euo pipefail

IMAGE=${BASE_IMAGE:-docker.io/library/python:3.11-slim-bookworm}
SUITE=bookworm
say() { printf 'base-image: %s\n' "$*" >&2; }

if [[ ${FORCE:-0} != 1 ]] && podman image exists "$IMAGE"; then
    say "$IMAGE exists: nothing to do (FORCE=1 remakes it)"
    exit 0
fi
if [[ ${FORCE:-0} != 1 && ${STANDIN:-0} != 1 ]]; then
    if timeout 300 podman pull --quiet "$IMAGE" >/dev/null 2>&1; then
        say "pulled $IMAGE"
        exit 0
    fi
    say "cannot pull $IMAGE: making a stand-in"
fi
if [[ $(id -u) -ne 0 ]]; then
    say "debootstrap needs root; run it with sudo"
    exit 1
fi

# The mirror of the suite's main archive, as apt sees it (e.g. http://<mirror>/debian/).
# shellcheck disable=SC2016  # $(...) here is apt's field syntax, for apt to expand
mirror=$(apt-get indextargets --format '$(REPO_URI) $(RELEASE) $(TARGET_OF)' |
    awk -v suite="$SUITE" '$2 == suite && $3 == "deb" { print $1; exit }')
if [[ -z $mirror ]]; then
    say "no '$SUITE' deb source in this machine's apt sources; set one up or pull $IMAGE"
    exit 1
fi

started=$(date +%s)
root=$(mktemp -d /var/tmp/grasp-base.XXXXXX)
cleanup() {
    # debootstrap mounts /proc and /sys inside the target while it works: never delete
    # through a mount point
    local m
    for m in $(findmnt -rn -o TARGET | grep -F "$root" | sort -r); do umount -l "$m" || true; done
    if findmnt -rn -o TARGET | grep -qF "$root"; then
        say "mounts remain under $root: not deleting it"
    else
        rm -rf "$root"
    fi
}
trap cleanup EXIT

# What the official slim images leave out (debian:bookworm-slim's /etc/dpkg/dpkg.cfg.d/docker).
mkdir -p "$root/etc/dpkg/dpkg.cfg.d"
cat >"$root/etc/dpkg/dpkg.cfg.d/docker-slim" <<'EOF'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/groff/*
path-exclude /usr/share/info/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
path-exclude /usr/share/locale/*
path-include /usr/share/locale/locale.alias
EOF

say "debootstrap $SUITE (minbase + python3 python3-venv ca-certificates) from $mirror"
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
    "$SUITE" "$root" "$mirror" >"$root.log" 2>&1 || {
    tail -n 30 "$root.log" >&2
    say "debootstrap failed (log: $root.log)"
    exit 1
}
rm -f "$root.log"

# The official image's python and python3 live in /usr/local/bin.
ln -sf /usr/bin/python3 "$root/usr/local/bin/python3"
ln -sf python3 "$root/usr/local/bin/python"
# Apt's downloads and lists, and what debootstrap leaves behind.
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/cache/apt/*.bin "$root"/var/lib/apt/lists/* \
    "$root"/var/log/* "$root"/tmp/* "$root"/debootstrap
# dpkg's filter applies to what is installed from now on; the first packages came before it.
find "$root/usr/share/doc" -mindepth 1 ! -name copyright ! -type d -delete
find "$root/usr/share/doc" -mindepth 1 -type d -empty -delete
rm -rf "$root"/usr/share/man/* "$root"/usr/share/info/* "$root"/usr/share/lintian/* \
    "$root"/usr/share/locale/*/ 2>/dev/null || true

podman rmi -f "$IMAGE" >/dev/null 2>&1 || true
tar --numeric-owner --xattrs -C "$root" --exclude=./proc/* --exclude=./sys/* --exclude=./dev/* \
    -cf - . |
    podman import --quiet \
        --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'ENV LANG=C.UTF-8' \
        --change 'CMD ["python3"]' \
        --message "stand-in for $IMAGE: debootstrap $SUITE minbase + python3 (docker/base-image.sh)" \
        - "$IMAGE" >/dev/null

version=$(podman run --rm --network none "$IMAGE" python --version)
size=$(podman image inspect --format '{{.Size}}' "$IMAGE")
say "made $IMAGE ($version, $((size / 1000000)) MB) in $(($(date +%s) - started)) s"
