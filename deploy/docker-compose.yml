# The cell on one host: the Zenoh router, the five services and (profile `sim`) the hardware stand-ins.
#
#   sudo deploy/make-dev-certs.sh --group 10001 deploy/pki    # dev certificates the image's gid reads (never commit)
#   docker compose -f deploy/docker-compose.yml build
#   docker compose -f deploy/docker-compose.yml --env-file deploy/sim.env --profile sim up -d   # simulated
#   docker compose -f deploy/docker-compose.yml up -d                                         # real cell
#
# Start order (acyclic; tests/test_deploy_order.py checks it): the router; then the services (each
# waits for the router to be healthy); with profile `sim`, the stand-ins start at once and serve the
# sensor's calibration page and stream (sensor_gw waits for that page: it refuses to start without
# it, and cannot be healthy before records stream), while the stand-in robot waits for a go file
# that `sim_start` writes only once robot_gw, sensor_gw, controller and recorder are healthy.
# `required: false` keeps that edge out of a real cell, where `sim` is not active (Compose 2.26+).
#
# Two or three hosts: run safety_walls on its own host (compose.safety-host.yml) and start this file
# with `--scale safety_walls=0`; watch from a third host with compose.monitor-host.yml (docs/DEPLOY.md).
#
# Every container uses the host's network stack: robot_gw must answer the robot on the robot-facing
# interface within the 4 ms cycle (no NAT, no userland proxy), and the peers link to each other
# directly over TLS on the host's addresses. Every link is TLS with a user and password, and every
# node (the router and each service) enforces the cell's access-control list (deploy/zenoh/).
name: hrc-cell

x-service: &service
  image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
  network_mode: host
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 10s
  depends_on:
    router:
      condition: service_healthy
  volumes:
    - ${HRC_ZENOH_DIR:-./zenoh}:/etc/hrc/zenoh:ro
    - ${HRC_PKI_DIR:-./pki}:/etc/hrc/pki:ro
    - ${HRC_CONFIG_DIR:-./config}:/etc/hrc/config:ro
  logging:
    driver: json-file
    options:
      max-size: "20m"
      max-file: "5"

# Real-time settings for the cycle's four processes (sensor_gw's read loop, controller, safety_walls,
# robot_gw): SCHED_FIFO for an unprivileged user comes from the rtprio limit; SYS_NICE is granted for
# root-run images and CPU pinning (docs/DEPLOY.md; deploy/overrides/ where the limit cannot be set).
x-realtime: &realtime
  cap_add:
    - SYS_NICE
  ulimits:
    rtprio: 95
    memlock: -1

x-health: &health
  interval: 5s
  timeout: 10s  # a check is a new Python process opening a TLS session: over 4 s on a loaded 2-core host
  retries: 3
  start_period: 20s

services:
  router:
    image: eclipse/zenoh:1.10.2  # the same version as the eclipse-zenoh Python binding (1.10.2)
    network_mode: host
    restart: unless-stopped
    command: ["--config", "/etc/hrc/zenoh/router.json5", "--rest-http-port", "none"]
    volumes:
      - ${HRC_ZENOH_DIR:-./zenoh}:/etc/hrc/zenoh:ro
      - ${HRC_PKI_DIR:-./pki}:/etc/hrc/pki:ro
    environment:
      RUST_LOG: "z=info"
    healthcheck:
      # the image is Alpine/BusyBox: healthy once the TLS listener accepts connections
      test: ["CMD-SHELL", "nc -z 127.0.0.1 7447"]
      interval: 2s
      timeout: 2s
      retries: 15
      start_period: 5s

  sensor_gw:
    <<: [*service, *realtime]
    depends_on:
      router:
        condition: service_healthy
      sim:  # only with profile sim: the stand-in's calibration page first
        condition: service_healthy
        required: false
    command:
      - python
      - -m
      - services.sensor_gw
      - --cell
      - ${HRC_CELL:-cell1}
      - --config
      - /etc/hrc/config/sensor_gw.yaml
      - --zenoh
      - /etc/hrc/zenoh/sensor_gw.json5
      - --listen
      - tls/${HRC_CELL_IP:-127.0.0.1}:${HRC_SENSOR_GW_PORT:-7451}
      - --sensor
      - ${HRC_SENSOR_IP:-192.168.1.1}
      - --rdt-port
      - ${HRC_RDT_PORT:-49152}
      - --http-port
      - ${HRC_SENSOR_HTTP_PORT:-80}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "hrc.tools.health", "sensor_gw", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5"]

  controller:
    <<: [*service, *realtime]
    command:
      - python
      - -m
      - services.controller
      - --cell
      - ${HRC_CELL:-cell1}
      - --config
      - /etc/hrc/config/controller.yaml
      - --zenoh
      - /etc/hrc/zenoh/controller.json5
      - --listen
      - tls/${HRC_CELL_IP:-127.0.0.1}:${HRC_CONTROLLER_PORT:-7452}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "hrc.tools.health", "controller", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5"]

  safety_walls:
    <<: [*service, *realtime]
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
      - --listen
      - tls/${HRC_CELL_IP:-127.0.0.1}:${HRC_SAFETY_WALLS_PORT:-7453}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "hrc.tools.health", "safety_walls", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5"]

  robot_gw:
    <<: [*service, *realtime]
    command:
      - python
      - -m
      - services.robot_gw
      - --cell
      - ${HRC_CELL:-cell1}
      - --config
      - /etc/hrc/config/robot_gw.yaml
      - --zenoh
      - /etc/hrc/zenoh/robot_gw.json5
      - --listen
      - tls/${HRC_CELL_IP:-127.0.0.1}:${HRC_ROBOT_GW_PORT:-7454}
      - --rsi-bind
      - ${HRC_RSI_BIND:-192.168.1.25:49152}
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "hrc.tools.health", "robot_gw", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5"]

  recorder:
    <<: *service
    command:
      - python
      - -m
      - services.recorder
      - --cell
      - ${HRC_CELL:-cell1}
      - --config
      - /etc/hrc/config/recorder.yaml
      - --zenoh
      - /etc/hrc/zenoh/recorder.json5
      - --listen
      - tls/${HRC_CELL_IP:-127.0.0.1}:${HRC_RECORDER_PORT:-7455}
    volumes:
      - ${HRC_ZENOH_DIR:-./zenoh}:/etc/hrc/zenoh:ro
      - ${HRC_PKI_DIR:-./pki}:/etc/hrc/pki:ro
      - ${HRC_CONFIG_DIR:-./config}:/etc/hrc/config:ro
      - recordings:/var/lib/hrc/recordings
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "hrc.tools.health", "recorder", "--cell", "${HRC_CELL:-cell1}",
             "--zenoh", "/etc/hrc/zenoh/monitor.json5"]

  # The KUKA controller, the ATI sensor and the operator, simulated (profile `sim` only). The sensor
  # stand-in serves and streams at once; the robot stand-in waits for /var/lib/hrc/sim/go. Scenario
  # `continuous`: the operator drags the part along x and back until the stack is stopped, and after
  # an RSITimeout (robot_gw gone) the robot waits for RSI_ON again (sim_start, run once more).
  # A real KUKA keeps the cycle's clock in hard real time: the stand-in asks for SCHED_FIFO (30, its
  # sensor threads 29), which needs root with SYS_NICE where the runtime cannot grant an rtprio limit.
  # Only the simulator runs as root here; every cell service runs as uid 10001 (overrides/no-rtprio.yml:
  # the cycle services as uid 0 with SYS_NICE alone, where the runtime cannot set the rtprio limit).
  sim:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    profiles: ["sim"]
    network_mode: host
    restart: "no"
    user: "0:0"
    cap_add:
      - SYS_NICE
    volumes:
      - sim-go:/var/lib/hrc/sim
    command:
      - python
      - -m
      - sim.cell
      - --gateway
      - ${HRC_RSI_BIND:-127.0.0.1:49200}
      - --ati-port
      - ${HRC_RDT_PORT:-49201}
      - --http-port
      - ${HRC_SENSOR_HTTP_PORT:-49202}
      - --scenario
      - ${HRC_SCENARIO:-continuous}
      - --go-file
      - /var/lib/hrc/sim/go
    healthcheck:
      test: ["CMD", "python", "-m", "hrc.cell.probe", "--http",
             "http://127.0.0.1:${HRC_SENSOR_HTTP_PORT:-49202}/netftapi2.xml"]
      interval: 1s
      timeout: 2s
      retries: 30
      start_period: 10s

  # RSI_ON for the stand-in robot once the cell is healthy: writes the go file, holds it, removes it.
  sim_start:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    profiles: ["sim"]
    network_mode: host
    restart: "no"
    volumes:
      - sim-go:/var/lib/hrc/sim
    depends_on:
      robot_gw:
        condition: service_healthy
      sensor_gw:
        condition: service_healthy
      controller:
        condition: service_healthy
      recorder:
        condition: service_healthy
    command: ["python", "-m", "hrc.cell.probe", "--go", "/var/lib/hrc/sim/go", "--hold", "3"]

volumes:
  recordings:
  sim-go:  # the go file between sim_start and sim (created owned by uid 10001 from the image)
