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
#
# Least privilege: each container mounts, read-only, only the CA certificate, its own identity's
# certificate and private key, and its own Zenoh config, file by file from MATE_TLS_DIR (the
# CA's key is not in that folder: gen-certs.sh keeps it apart). The tools choose the identity
# they run as: MATE_CONSOLE_IDENTITY (default console) and MATE_PROBE_IDENTITY (default
# gateway-alice). tests/tests/deploy_configs.rs checks every service's mounts.

x-client: &client
  image: mate:dev
  # Start-up races (a router not listening yet) heal by restarting; `docker kill` stays down.
  restart: on-failure
  environment:
    MATE_LOG: "${MATE_LOG:-info}"

services:
  router-core:
    <<: *client
    command: ["router", "--zenoh-config", "/tls/router-core.json5"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-core.crt:/tls/router-core.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-core.key:/tls/router-core.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-core.json5:/tls/router-core.json5:ro"
    cap_add: [NET_ADMIN]
    networks: [core, wan]

  router-site:
    <<: *client
    command: ["router", "--zenoh-config", "/tls/router-site.json5"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-site.crt:/tls/router-site.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-site.key:/tls/router-site.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/router-site.json5:/tls/router-site.json5:ro"
    cap_add: [NET_ADMIN]
    networks: [wan, site]

  authority:
    <<: *client
    command: ["authority", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-authority.json5"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/authority.crt:/tls/authority.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/authority.key:/tls/authority.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-authority.json5:/tls/client-authority.json5:ro"
    networks: [core]
    depends_on: [router-core]

  recorder:
    <<: *client
    command: ["recorder", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-recorder.json5", "--out", "/recordings"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/recorder.crt:/tls/recorder.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/recorder.key:/tls/recorder.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-recorder.json5:/tls/client-recorder.json5:ro"
      - recordings:/recordings
    networks: [core]
    depends_on: [router-core]

  renderer-0:
    <<: *client
    command: ["renderer", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-renderer.json5", "--id", "renderer-0",
              "--config", "/etc/mate/renderer-compose.toml"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/renderer.crt:/tls/renderer.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/renderer.key:/tls/renderer.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-renderer.json5:/tls/client-renderer.json5:ro"
      - "./config:/etc/mate:ro"
    networks: [core]
    depends_on: [router-core]

  renderer-1:
    <<: *client
    command: ["renderer", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-renderer.json5", "--id", "renderer-1",
              "--config", "/etc/mate/renderer-compose.toml"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/renderer.crt:/tls/renderer.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/renderer.key:/tls/renderer.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-renderer.json5:/tls/client-renderer.json5:ro"
      - "./config:/etc/mate:ro"
    networks: [core]
    depends_on: [router-core]

  eais-worker:
    <<: *client
    command: ["eais-worker", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-eais-worker.json5"]
    # It reads the closed episodes (and writes the sampling manifest beside them).
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/eais-worker.crt:/tls/eais-worker.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/eais-worker.key:/tls/eais-worker.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-eais-worker.json5:/tls/client-eais-worker.json5:ro"
      - recordings:/recordings
    networks: [core]
    depends_on: [router-core]

  gateway-alice:
    <<: *client
    command: ["gateway", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-gateway-alice.json5",
              "--robot", "0", "--device", "alice-headset", "--seed", "7",
              "--command-copies", "3"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/gateway-alice.crt:/tls/gateway-alice.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/gateway-alice.key:/tls/gateway-alice.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-gateway-alice.json5:/tls/client-gateway-alice.json5:ro"
    cap_add: [NET_ADMIN]
    networks: [site]
    depends_on: [router-site]

  gateway-bob:
    <<: *client
    command: ["gateway", "--session", "compose", "--mode", "client",
              "--zenoh-config", "/tls/client-gateway-bob.json5",
              "--robot", "1", "--device", "bob-headset", "--seed", "7",
              "--command-copies", "3"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/gateway-bob.crt:/tls/gateway-bob.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/gateway-bob.key:/tls/gateway-bob.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-gateway-bob.json5:/tls/client-gateway-bob.json5:ro"
    cap_add: [NET_ADMIN]
    networks: [site]
    depends_on: [router-site]

  # Tools, not started by `up`: `docker-compose run --rm console <mate subcommand>` on the core
  # network with the console identity (or MATE_CONSOLE_IDENTITY's) and the recordings volume.
  console:
    <<: *client
    profiles: [tools]
    entrypoint: ["mate"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/${MATE_CONSOLE_IDENTITY:-console}.crt:/tls/${MATE_CONSOLE_IDENTITY:-console}.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/${MATE_CONSOLE_IDENTITY:-console}.key:/tls/${MATE_CONSOLE_IDENTITY:-console}.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-${MATE_CONSOLE_IDENTITY:-console}.json5:/tls/client-${MATE_CONSOLE_IDENTITY:-console}.json5:ro"
      - recordings:/recordings
    networks: [core]

  # An intruder at the remote site holding one gateway's credentials (MATE_PROBE_IDENTITY).
  site-probe:
    <<: *client
    profiles: [tools]
    entrypoint: ["mate"]
    volumes:
      - "${MATE_TLS_DIR:-./tls/out}/ca.crt:/tls/ca.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/${MATE_PROBE_IDENTITY:-gateway-alice}.crt:/tls/${MATE_PROBE_IDENTITY:-gateway-alice}.crt:ro"
      - "${MATE_TLS_DIR:-./tls/out}/${MATE_PROBE_IDENTITY:-gateway-alice}.key:/tls/${MATE_PROBE_IDENTITY:-gateway-alice}.key:ro"
      - "${MATE_TLS_DIR:-./tls/out}/client-${MATE_PROBE_IDENTITY:-gateway-alice}.json5:/tls/client-${MATE_PROBE_IDENTITY:-gateway-alice}.json5:ro"
    networks: [site]

volumes:
  recordings:

networks:
  core:
  wan:
  site:
