# The same as no-rtprio.yml, for the safety host's file (compose.safety-host.yml).
#
#   docker compose -f deploy/compose.safety-host.yml -f deploy/overrides/no-rtprio.safety-host.yml up -d
services:
  safety_walls:
    ulimits: !reset {}
    user: "0:0"
    cap_drop: [ALL]
