# The whole MATE mesh as separate hosts (containers), joined through Zenoh routers over mutual
# TLS with access control. Three networks:
#   core  the cloud side: core router, physics authority, recorder, renderer pool, EAIS worker
#   wan   the long-haul link between the two routers (deploy/wan/wan-emulate.py shapes it in the WAN test)
#   site  the remote site: its edge router and the operators' two gateways
# Gateways are clients of the edge router only (scouting and gossip off), so its ACL sees every
# message they send; each may drive only its own robot (deploy/config/assignment.toml). The two
# routers are joined by one link per lane, and gateways send every command once per command lane
# (--command-copies 3; docs/decisions/0016-commands-ride-their-own-lanes-in-copies.md).
#
# Before `up`: images (deploy/docker/build-images.sh), certificates and router configs:
#   deploy/tls/gen-certs.sh && mate acl --assignment deploy/config/assignment.toml --out deploy/tls/out
# Then (from deploy/):
#   docker-compose up -d
#   docker-compose run --rm console episode --ticks 500      # a scripted episode, end to end
#   docker-compose run --rm console verify /recordings/*.mcap
# The recordings are on the `recordings` volume. The tests (tests/tests/compose.rs) do all this.

x-client: &client
  image: mate:dev
  # Start-up races (a router not listening yet) heal by restarting; `docker kill` stays down.
  restart: on-failure
  environment:
    MATE_LOG: "${MATE_LOG:-info}"
  volumes:
    - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"

services:
  router-core:
    <<: *client
    command: ["router", "--zenoh-config", "/tls/router-core.json5"]
    cap_add: [NET_ADMIN]
    networks: [core, wan]

  router-site:
    <<: *client
    command: ["router", "--zenoh-config", "/tls/router-site.json5"]
    cap_add: [NET_ADMIN]
    networks: [wan, site]

  authority:
    <<: *client
    command: ["authority", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-authority.json5"]
    networks: [core]
    depends_on: [router-core]

  recorder:
    <<: *client
    command: ["recorder", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-recorder.json5", "--out", "/recordings"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"
      - recordings:/recordings
    networks: [core]
    depends_on: [router-core]

  renderer-0:
    <<: *client
    command: ["renderer", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-renderer.json5", "--id", "renderer-0",
              "--config", "/etc/mate/renderer-compose.toml"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"
      - "./config:/etc/mate:ro"
    networks: [core]
    depends_on: [router-core]

  renderer-1:
    <<: *client
    command: ["renderer", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-renderer.json5", "--id", "renderer-1",
              "--config", "/etc/mate/renderer-compose.toml"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"
      - "./config:/etc/mate:ro"
    networks: [core]
    depends_on: [router-core]

  eais-worker:
    <<: *client
    command: ["eais-worker", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-eais-worker.json5"]
    # It reads the closed episodes (and writes the sampling manifest beside them).
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"
      - recordings:/recordings
    networks: [core]
    depends_on: [router-core]

  gateway-alice:
    <<: *client
    command: ["gateway", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-gateway-alice.json5",
              "--robot", "0", "--device", "alice-headset", "--seed", "7",
              "--command-copies", "3"]
    cap_add: [NET_ADMIN]
    networks: [site]
    depends_on: [router-site]

  gateway-bob:
    <<: *client
    command: ["gateway", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-gateway-bob.json5",
              "--robot", "1", "--device", "bob-headset", "--seed", "7",
              "--command-copies", "3"]
    cap_add: [NET_ADMIN]
    networks: [site]
    depends_on: [router-site]

  # Tools, not started by `up`: `docker-compose run --rm console <mate subcommand>` on the core
  # network with the console identity and the recordings volume.
  console:
    <<: *client
    profiles: [tools]
    entrypoint: ["mate"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}:/tls:ro"
      - recordings:/recordings
    networks: [core]

  # An intruder at the remote site holding some gateway's credentials (tests pass its config).
  site-probe:
    <<: *client
    profiles: [tools]
    entrypoint: ["mate"]
    networks: [site]

volumes:
  recordings:

networks:
  core:
  wan:
  site:
