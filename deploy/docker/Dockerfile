# The MATE service image: the `mate` binary (every service is a subcommand) on Debian bookworm.
#
# Built by deploy/docker/build-images.sh from a scratch context holding only the host-built
# binary and sim-scenes/, FROM a local base (`--build-arg BASE=mate-base:bookworm`, made with debootstrap) on a
# machine whose engine cannot pull. On a normal machine the default base works as is:
#   mkdir ctx && cp -r $CARGO_TARGET_DIR/release/mate sim-scenes ctx/
#   docker build -f deploy/docker/Dockerfile --build-arg PROFILE=release --target authority ctx
# Targets: `mate` (generic, `mate <service>`), and one per service with its entrypoint set.
ARG BASE=debian:bookworm-slim
FROM ${BASE} AS mate
# Which cargo profile built the binary (build-images.sh sets it): `dev`, the workspace's test
# profile with no debug assertions or overflow checks in any dependency, or `release`.
ARG PROFILE=dev
LABEL mate.profile=${PROFILE}
# iproute2 gives `tc netem` for the WAN tests (needs cap NET_ADMIN); the local base has it already,
# a stock image installs it here.
# libturbojpeg encodes the camera frames and Mesa's lavapipe (with the Vulkan loader) is the
# renderer's device where the host has no GPU; a GPU node adds its vendor's Vulkan driver.
RUN (command -v tc >/dev/null && [ -e /usr/lib/x86_64-linux-gnu/libturbojpeg.so.0 ] \
        && [ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]) \
    || (apt-get update \
      && apt-get install -y --no-install-recommends iproute2 ca-certificates libturbojpeg0 \
           libvulkan1 mesa-vulkan-drivers \
      && rm -rf /var/lib/apt/lists/*)
COPY mate /usr/local/bin/mate
# Scene and robot files: the authority builds its world from them (mate_world::scene_dir).
COPY sim-scenes /usr/share/mate/sim-scenes
RUN mate --version
WORKDIR /data
ENV MATE_LOG=info
ENTRYPOINT ["mate"]
CMD ["--help"]

FROM mate AS router
EXPOSE 7447
ENTRYPOINT ["mate", "router"]

FROM mate AS authority
ENTRYPOINT ["mate", "authority"]

FROM mate AS gateway
ENTRYPOINT ["mate", "gateway"]

FROM mate AS recorder
VOLUME /recordings
ENTRYPOINT ["mate", "recorder", "--out", "/recordings"]

FROM mate AS renderer
ENTRYPOINT ["mate", "renderer"]

FROM mate AS eais-worker
ENTRYPOINT ["mate", "eais-worker"]
