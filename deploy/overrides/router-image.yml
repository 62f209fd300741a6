# Override for a host that has no eclipse/zenoh image (no registry reachable, air-gapped): the router
# runs from this project's own image, `python -m hrc.cell.router` (the Python binding in router mode)
# with the same json5 configuration, listeners and access-control list a zenohd takes.
#
#   docker compose -f deploy/docker-compose.yml -f deploy/overrides/router-image.yml ... up -d
#
# The binding loads no plugins, so there is no REST plugin to switch off (zenohd's --rest-http-port
# none). The image has no nc: the healthcheck opens the TLS port with python -m hrc.cell.probe --tcp.
services:
  router:
    image: ${HRC_IMAGE:-hrc-admittance:0.1.0}
    command: ["python", "-m", "hrc.cell.router", "--zenoh", "/etc/hrc/zenoh/router.json5"]
    stop_signal: SIGTERM
    healthcheck:
      test: ["CMD", "python", "-m", "hrc.cell.probe", "--tcp", "127.0.0.1:7447", "--timeout", "1"]
