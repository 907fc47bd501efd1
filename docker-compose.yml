# The six-agents swarm as containers (docs/architecture.md, "Processes and what flows between them"): a star around the
# Zenoh router service, one service per vehicle, a ground station, one network.
#
# Rendered by `swarm-sitl compose --vehicles 6` (docs/command-line.md): edit the generator,
# not this file.
#
#   docker compose up --build          # router, the vehicles, the gcs monitor
#   docker compose run --rm gcs swarm-gcs --listen 0.0.0.0:14550 status
#
# Ports follow PX4 SITL's multi-vehicle convention (docs/mavlink.md; i = sysid - 1): each
# vehicle binds UDP 14580+i and 18570+i, both published on the host, so a client on the host
# reaches vehicle i+1 with udpout:127.0.0.1:14580+i (it answers whoever speaks to it); it
# streams from 18570+i to the ground station named by SWARM_GCS (default the gcs service;
# use host.docker.internal:14550 or the host's address to stream to a ground station on the
# host instead). Its offboard-API stream (to 127.0.0.1:14540+i) stays inside its container.
# The containers share the host kernel, so
# CLOCK_MONOTONIC is one clock for all of them; every vehicle starts its swarm clock when it
# starts (no common --epoch: start skew is the containers' start skew, well under a second).
# Knobs (environment or an .env file): SWARM_SCENARIO, SWARM_NAME, SWARM_SPEEDUP, SWARM_GCS.
#
# The neighbour bus is authenticated (README, "Security model"): compose secrets give the
# router its Zenoh user/password dictionary and each vehicle its own credentials, mounted
# read-only at /run/secrets/<name> (never in the image, an environment variable or argv).
# Make them once, before the first `up` (0600 files; the containers run as uid 1000, so
# make them as that user or chown them to 1000):
#
#   python -m swarm_sitl.bus.credentials secrets --vehicles 6
name: swarm-sitl

x-vehicle: &vehicle
  image: swarm-sitl:latest
  pull_policy: never            # built by the router service's build section
  depends_on:
    router:
      condition: service_started
    gcs:
      condition: service_started
  networks: [swarm]
  init: true
  stop_signal: SIGTERM
  stop_grace_period: 5s
  restart: "no"

services:
  router:
    build:
      context: .
      dockerfile: Dockerfile
    image: swarm-sitl:latest
    pull_policy: build
    hostname: router
    command: ["python", "-m", "swarm_sitl.bus.router", "--listen", "tcp/0.0.0.0:7447",
              "--auth-users", "/run/secrets/bus_users", "--swarm", "${SWARM_NAME:-default}"]
    secrets: [bus_users]
    networks: [swarm]
    init: true
    stop_signal: SIGTERM
    stop_grace_period: 5s

  gcs:
    image: swarm-sitl:latest
    pull_policy: never
    hostname: gcs
    depends_on:
      router:
        condition: service_started
    command: ["swarm-gcs", "--listen", "0.0.0.0:14550", "monitor"]
    networks: [swarm]
    tty: true
    stdin_open: true
    init: true
    stop_signal: SIGTERM

  vehicle-1:
    <<: *vehicle
    hostname: vehicle-1
    command: ["swarm-vehicle", "--sysid", "1", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_1"]
    secrets: [vehicle_1]
    ports:
      - "14580:14580/udp"
      - "18570:18570/udp"

  vehicle-2:
    <<: *vehicle
    hostname: vehicle-2
    command: ["swarm-vehicle", "--sysid", "2", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_2"]
    secrets: [vehicle_2]
    ports:
      - "14581:14581/udp"
      - "18571:18571/udp"

  vehicle-3:
    <<: *vehicle
    hostname: vehicle-3
    command: ["swarm-vehicle", "--sysid", "3", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_3"]
    secrets: [vehicle_3]
    ports:
      - "14582:14582/udp"
      - "18572:18572/udp"

  vehicle-4:
    <<: *vehicle
    hostname: vehicle-4
    command: ["swarm-vehicle", "--sysid", "4", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_4"]
    secrets: [vehicle_4]
    ports:
      - "14583:14583/udp"
      - "18573:18573/udp"

  vehicle-5:
    <<: *vehicle
    hostname: vehicle-5
    command: ["swarm-vehicle", "--sysid", "5", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_5"]
    secrets: [vehicle_5]
    ports:
      - "14584:14584/udp"
      - "18574:18574/udp"

  vehicle-6:
    <<: *vehicle
    hostname: vehicle-6
    command: ["swarm-vehicle", "--sysid", "6", "--scenario", "${SWARM_SCENARIO:-six-agents}",
              "--swarm", "${SWARM_NAME:-default}", "--router", "tcp/router:7447",
              "--mavlink-bind", "0.0.0.0", "--gcs", "${SWARM_GCS:-gcs:14550}",
              "--speedup", "${SWARM_SPEEDUP:-1}", "--bus-credentials", "/run/secrets/vehicle_6"]
    secrets: [vehicle_6]
    ports:
      - "14585:14585/udp"
      - "18575:18575/udp"

networks:
  swarm:
    driver: bridge

secrets:
  bus_users:
    file: ./secrets/bus-users
  vehicle_1:
    file: ./secrets/vehicle-1.cred
  vehicle_2:
    file: ./secrets/vehicle-2.cred
  vehicle_3:
    file: ./secrets/vehicle-3.cred
  vehicle_4:
    file: ./secrets/vehicle-4.cred
  vehicle_5:
    file: ./secrets/vehicle-5.cred
  vehicle_6:
    file: ./secrets/vehicle-6.cred
