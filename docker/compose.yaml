# The whole demo without Python on the host:
#
#   docker compose -f docker/compose.yaml up --build
#
# then open the Rerun web viewer at
#   http://localhost:9090/?url=rerun+http://localhost:9876/proxy
# Ports on the host: 7447 Zenoh (connect your own clients: neuroplan --connect tcp/localhost:7447
# ..., or any Zenoh program), 9090 the Rerun web viewer, 9876 Rerun gRPC (native viewer:
# rerun rerun+http://localhost:9876/proxy). Override them with ZENOH_PORT, RERUN_WEB_PORT,
# RERUN_GRPC_PORT in the environment or a .env file; NEUROPLAN_LOG_LEVEL sets the log level.
name: neuroplan

services:
  zenoh:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./zenoh-router.json5:/etc/zenoh/router.json5:ro
    ports:
      - "${ZENOH_PORT:-7447}:7447"
    restart: unless-stopped

  planner:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: neuroplan:latest
    command: ["neuroplan", "serve"]
    environment:
      NEUROPLAN_MODE: client
      NEUROPLAN_CONNECT: tcp/zenoh:7447
      NEUROPLAN_LISTEN: ""
      NEUROPLAN_RERUN_SERVE: "1"
      NEUROPLAN_RERUN_WEB_PORT: "9090"
      NEUROPLAN_RERUN_GRPC_PORT: "9876"
      NEUROPLAN_LOG_LEVEL: ${NEUROPLAN_LOG_LEVEL:-INFO}
    ports:
      - "${RERUN_WEB_PORT:-9090}:9090"
      - "${RERUN_GRPC_PORT:-9876}:9876"
    depends_on:
      - zenoh
    restart: unless-stopped

  scenario:
    image: neuroplan:latest
    command: ["neuroplan", "scenario"]
    environment:
      NEUROPLAN_CONNECT: tcp/zenoh:7447
      NEUROPLAN_LOG_LEVEL: ${NEUROPLAN_LOG_LEVEL:-INFO}
    depends_on:
      planner:
        condition: service_healthy
    restart: unless-stopped
