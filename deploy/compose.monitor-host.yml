# Watching the cell from a third host: a read-only monitor (identity `monitor`), linked to the cell's
# router over TLS. The router's access-control list lets it subscribe and ask for health, nothing else.
#
#   HRC_ROUTER_HOST=10.0.0.2 docker compose -f deploy/compose.monitor-host.yml run --rm monitor
name: hrc-monitor
# Only the monitor's own credentials reach this host: its config, the CA certificate and the
# monitor's client certificate and key; never the dictionaries (every identity's password) nor
# another identity's key. A compromised monitor host is a reader, nothing more (docs/DEPLOY.md).

services:
  monitor:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    network_mode: host
    restart: "no"
    stdin_open: true
    tty: true
    volumes:
      - ${HRC_ZENOH_DIR:-./zenoh}/monitor.json5:/etc/hrc/zenoh/monitor.json5:ro
      - ${HRC_PKI_DIR:-./pki}/ca.pem:/etc/hrc/pki/ca.pem:ro
      - ${HRC_PKI_DIR:-./pki}/monitor.pem:/etc/hrc/pki/monitor.pem:ro
      - ${HRC_PKI_DIR:-./pki}/monitor.key:/etc/hrc/pki/monitor.key:ro
    command:
      - python
      - -m
      - hrc
      - monitor
      - --cell
      - ${HRC_CELL:-cell1}
      - --zenoh
      - /etc/hrc/zenoh/monitor.json5
      - --mode
      - client
      - --connect
      - tls/${HRC_ROUTER_HOST:?set HRC_ROUTER_HOST to the cell host's address}:7447

  # The cell live in Foxglove from this host (read-only, the same monitor identity): the WebSocket
  # server listens on this host's 127.0.0.1:${HRC_FOXGLOVE_PORT:-8765} (docs/FOXGLOVE.md).
  #   HRC_ROUTER_HOST=10.0.0.2 docker compose -f deploy/compose.monitor-host.yml up -d foxglove
  foxglove:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    network_mode: host
    restart: unless-stopped
    stop_signal: SIGTERM
    volumes:
      - ${HRC_ZENOH_DIR:-./zenoh}/monitor.json5:/etc/hrc/zenoh/monitor.json5:ro
      - ${HRC_PKI_DIR:-./pki}/ca.pem:/etc/hrc/pki/ca.pem:ro
      - ${HRC_PKI_DIR:-./pki}/monitor.pem:/etc/hrc/pki/monitor.pem:ro
      - ${HRC_PKI_DIR:-./pki}/monitor.key:/etc/hrc/pki/monitor.key:ro
      - ${HRC_CONFIG_DIR:-./config}:/etc/hrc/config:ro
    command:
      - python
      - -m
      - hrc
      - foxglove
      - --cell
      - ${HRC_CELL:-cell1}
      - --zenoh
      - /etc/hrc/zenoh/monitor.json5
      - --mode
      - client
      - --connect
      - tls/${HRC_ROUTER_HOST:?set HRC_ROUTER_HOST to the cell host's address}:7447
      - --port
      - ${HRC_FOXGLOVE_PORT:-8765}
      - --scene
      - /etc/hrc/config/cell.yaml
