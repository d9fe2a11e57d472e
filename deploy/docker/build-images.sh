#!/usr/bin/env bash
# Builds the MATE container images from files on this machine; pulls nothing.
#
#   deploy/docker/build-images.sh             # CI and the Compose tests: images :dev
#   deploy/docker/build-images.sh --release   # deployment (Kubernetes): images :release
#   MATE_BIN=path/to/mate deploy/docker/build-images.sh [--release]
#
# 1. Base image `mate-base:bookworm`: if the engine lacks it, a Debian bookworm minbase root
#    filesystem (iproute2 for tc netem, ca-certificates, openssl) is made with debootstrap from
#    the Debian mirror, cached as a tarball under ~/.cache/mate/, and `docker import`ed. On a
#    machine that can pull, `MATE_BASE=debian:bookworm-slim` skips this step (the Dockerfile
#    installs the same packages itself when it starts from a stock image).
# 2. Images `mate:TAG` (any subcommand) and `mate-<service>:TAG` (its entrypoint set): the
#    host-built `mate` binary copied in. No compiling inside Docker: the host is Debian bookworm,
#    so its binaries run in the bookworm base.
#    - default (TAG dev): `target/debug/mate` from `cargo build -p mate`, the workspace's one
#      test profile, the binary CI tests. No dependency in it has debug assertions or overflow
#      checks (`[profile.dev.package."*"]` in Cargo.toml); the mesh's own crates keep theirs.
#    - `--release` (TAG release): `target/release/mate`, built here first with
#      `cargo build --release --locked -p mate` (a no-op when up to date; a cold one takes
#      ~35 min on 2 cores, which is why CI does not use it). No debug assertions or overflow
#      checks anywhere. The Kubernetes manifests run these.
#    MATE_TAG overrides the tag. Each image says which profile made it (label `mate.profile`).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
profile=dev
for arg in "$@"; do
  case "$arg" in
    --release) profile=release ;;
    *) printf 'build-images: unknown argument %s (only --release)\n' "$arg" >&2; exit 2 ;;
  esac
done
target="${CARGO_TARGET_DIR:-$HOME/.cache/mate/target}"
if [[ "$profile" == release ]]; then default_bin="$target/release/mate"; else default_bin="$target/debug/mate"; fi
bin="${MATE_BIN:-$default_bin}"
tag="${MATE_TAG:-$profile}"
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

if [[ "$profile" == release && -z "${MATE_BIN:-}" ]]; then
  log "building the release binary on the host (cargo build --release --locked -p mate)"
  (cd "$repo" && CARGO_TARGET_DIR="$target" cargo build --release --locked -p mate) >&2
fi
[[ -x "$bin" ]] || {
  if [[ "$profile" == release ]]; then how="cargo build --release -p mate"; else how="cargo build -p mate"; fi
  log "no mate binary at $bin: run \`$how\` first (or set MATE_BIN)"
  exit 1
}

# The build context is a scratch folder holding only the binary and the scene files, so no other
# repository file (and no generated secret under deploy/tls/out) can end up in an image.
ctx="$(mktemp -d)"
trap 'rm -rf "$ctx"' EXIT
cp "$bin" "$ctx/mate"
cp -r "$repo/sim-scenes" "$ctx/sim-scenes"
cp "$here/Dockerfile" "$ctx/Dockerfile"
log "building mate:$tag and the per-service images ($profile profile) from $base with $bin"
# (stderr kept aside: the legacy builder prints a deprecation notice on every build)
build_args=(--build-arg "BASE=$base" --build-arg "PROFILE=$profile")
docker build -q "${build_args[@]}" --target mate -t "mate:$tag" "$ctx" \
  >/dev/null 2>"$ctx/build.log" || { cat "$ctx/build.log" >&2; exit 1; }
for service in router authority gateway recorder renderer eais-worker; do
  docker build -q "${build_args[@]}" --target "$service" -t "mate-$service:$tag" "$ctx" \
    >/dev/null 2>"$ctx/build.log" || { cat "$ctx/build.log" >&2; exit 1; }
done
log "done: mate:$tag $(docker image inspect -f '{{.Id}}' "mate:$tag" | cut -c8-19) ($profile profile)"
