#!/usr/bin/env bash
# Builds the MATE container images from files on this machine; pulls nothing.
#
#   deploy/docker/build-images.sh            # base image if missing, then every service image
#   MATE_BIN=path/to/mate deploy/docker/build-images.sh
#
# 1. Base image `mate-base:bookworm`: if the engine lacks it, a Debian bookworm minbase root
#    filesystem (iproute2 for tc netem, ca-certificates, openssl) is made with debootstrap from
#    the Debian mirror, cached as a tarball under ~/.cache/mate/, and `docker import`ed. On a
#    machine that can pull, `MATE_BASE=debian:bookworm-slim` skips this step (the Dockerfile
#    installs the same packages itself when it starts from a stock image).
# 2. Images `mate:dev` (any subcommand) and `mate-<service>:dev` (its entrypoint set): the
#    host-built `mate` binary (cargo build -p mate, the repo's one dev profile) copied in. No compiling inside Docker: the host is Debian bookworm, so its
#    binaries run in the bookworm base.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
target="${CARGO_TARGET_DIR:-$HOME/.cache/mate/target}"
bin="${MATE_BIN:-$target/debug/mate}"
base="${MATE_BASE:-mate-base:bookworm}"
cache="${MATE_CACHE:-$HOME/.cache/mate}"
tarball="$cache/mate-base-bookworm.tar"

log() { printf 'build-images: %s\n' "$*" >&2; }

if [[ "$base" == "mate-base:bookworm" ]] && ! docker image inspect "$base" >/dev/null 2>&1; then
  if [[ ! -s "$tarball" ]]; then
    command -v debootstrap >/dev/null || {
      log "debootstrap is missing (apt-get install debootstrap)"
      exit 1
    }
    mkdir -p "$cache"
    rootfs="$(mktemp -d "$cache/rootfs.XXXXXX")"
    trap 'rm -rf "$rootfs"' EXIT
    log "making a bookworm root filesystem in $rootfs (once; cached as $tarball)"
    debootstrap --variant=minbase --include=iproute2,ca-certificates,openssl,procps,libturbojpeg0,libvulkan1,mesa-vulkan-drivers \
      bookworm "$rootfs" "${DEBIAN_MIRROR:-http://deb.debian.org/debian}" >&2
    # Leave the package caches out of the image.
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
    tar -C "$rootfs" --numeric-owner -cf "$tarball.tmp" .
    mv "$tarball.tmp" "$tarball"
    rm -rf "$rootfs"
    trap - EXIT
  fi
  log "importing $tarball as $base"
  docker import --change 'CMD ["/bin/bash"]' "$tarball" "$base" >/dev/null
fi

[[ -x "$bin" ]] || {
  log "no mate binary at $bin: run \`cargo build -p mate\` first (or set MATE_BIN)"
  exit 1
}

# The build context is a scratch folder holding only the binary and the scene files, so no other
# repository file (and no generated secret under deploy/tls/out) can end up in an image.
ctx="$(mktemp -d)"
trap 'rm -rf "$ctx"' EXIT
cp "$bin" "$ctx/mate"
cp -r "$repo/sim-scenes" "$ctx/sim-scenes"
cp "$here/Dockerfile" "$ctx/Dockerfile"
log "building mate:dev and the per-service images from $base with $bin"
# (stderr kept aside: the legacy builder prints a deprecation notice on every build)
docker build -q --build-arg "BASE=$base" --target mate -t mate:dev "$ctx" \
  >/dev/null 2>"$ctx/build.log" || { cat "$ctx/build.log" >&2; exit 1; }
for service in router authority gateway recorder renderer eais-worker; do
  docker build -q --build-arg "BASE=$base" --target "$service" -t "mate-$service:dev" "$ctx" \
    >/dev/null 2>"$ctx/build.log" || { cat "$ctx/build.log" >&2; exit 1; }
done
log "done: mate:dev $(docker image inspect -f '{{.Id}}' mate:dev | cut -c8-19)"
