# Override for a host whose container runtime cannot raise RLIMIT_RTPRIO (or RLIMIT_MEMLOCK) for a
# container: there `ulimits: rtprio: 95` fails at start with "error setting rlimit type 14"
# (type 8: memlock), e.g. an engine that itself runs without CAP_SYS_RESOURCE.
#
#   docker compose -f deploy/docker-compose.yml -f deploy/overrides/no-rtprio.yml --profile sim up -d
#
# Without the limit, an unprivileged user never gets SCHED_FIFO. The four cycle services then run
# as uid 0 with every capability dropped except SYS_NICE, which permits SCHED_FIFO without the limit
# (no DAC_OVERRIDE: they read only what uid 0 owns or may read, e.g. the development keys, which
# make-dev-certs.sh leaves owned by whoever ran it, as root here). Each says what it got in its
# `ready` log line and in its health answer (`scheduling`). Where the kernel has
# CONFIG_RT_GROUP_SCHED, add rt-group-sched.yml too (a real-time budget per container).
services:
  sensor_gw:
    ulimits: !reset {}
    user: "0:0"
    cap_drop: [ALL]
  controller:
    ulimits: !reset {}
    user: "0:0"
    cap_drop: [ALL]
  safety_walls:
    ulimits: !reset {}
    user: "0:0"
    cap_drop: [ALL]
  robot_gw:
    ulimits: !reset {}
    user: "0:0"
    cap_drop: [ALL]
