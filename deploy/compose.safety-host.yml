# The safety supervisor on its own host, linked to the cell's router over TLS.
#
#   HRC_ROUTER_HOST=10.0.0.2 HRC_CELL_IP=10.0.0.3 \
#     docker compose -f deploy/compose.safety-host.yml up -d
#
# On the cell host the main file runs without it: `docker compose -f deploy/docker-compose.yml up -d
# --scale safety_walls=0`. HRC_CELL_IP is this host's address on the cell network: robot_gw links to
# it directly (peer to peer) so that approvals do not take a detour through the router.
name: hrc-safety

services:
  safety_walls:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    network_mode: host
    restart: unless-stopped
    stop_signal: SIGTERM
    stop_grace_period: 10s
    cap_add:
      - SYS_NICE
    ulimits:
      rtprio: 95
      memlock: -1
    volumes:
      - ${HRC_ZENOH_DIR:-./zenoh}:/etc/hrc/zenoh:ro
      - ${HRC_PKI_DIR:-./pki}:/etc/hrc/pki:ro
      - ${HRC_CONFIG_DIR:-./config}:/etc/hrc/config:ro
    command:
      - python
      - -m
      - services.safety_walls
      - --cell
      - ${HRC_CELL:-cell1}
      - --config
      - /etc/hrc/config/safety_walls.yaml
      - --zenoh
      - /etc/hrc/zenoh/safety_walls.json5
      - --connect
      - tls/${HRC_ROUTER_HOST:?set HRC_ROUTER_HOST to the cell host's address}:7447
      - --listen
      - tls/${HRC_CELL_IP:?set HRC_CELL_IP to this host's address on the cell network}:${HRC_SAFETY_WALLS_PORT:-7453}
    healthcheck:
      test: ["CMD", "python", "-m", "hrc.tools.health", "safety_walls", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5", "--connect", "tls/${HRC_ROUTER_HOST}:7447"]
      interval: 5s
      timeout: 10s  # as the cell host's (docker-compose.yml, x-health)
      retries: 3
      start_period: 20s
