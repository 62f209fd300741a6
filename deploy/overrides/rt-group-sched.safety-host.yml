# The same as rt-group-sched.yml, for the safety host's file (compose.safety-host.yml): without a
# budget of its own the supervisor there runs at normal priority on such a kernel, and on a loaded
# host it then judged stale states and held the robot still. No more than the cell's own
# safety_walls budget: on one engine (scripts/compose_drill.py) this one takes its place.
#
#   docker compose -f deploy/compose.safety-host.yml -f deploy/overrides/no-rtprio.safety-host.yml \
#     -f deploy/overrides/rt-group-sched.safety-host.yml up -d
services:
  safety_walls:
    cpu_rt_runtime: 170000
