# Override for the compose check (scripts/compose-check.sh), with router-image.yml: the router from
# this project's image at SCHED_FIFO 20, below the cycle's services (30-40), above everything at
# normal priority. The router is the path of every outside observer (hrc monitor, Foxglove, the
# monitor host); on a loaded 2-core host, left at normal priority behind the cell's SCHED_FIFO
# processes, it passed on 57-73 of the robot's 250 states a second to the monitor.
# uid 0 with every capability dropped but SYS_NICE, as in no-rtprio.yml. On a CONFIG_RT_GROUP_SCHED
# kernel its real-time budget comes from rt-group-sched.yml.
#
#   docker compose -f deploy/docker-compose.yml -f deploy/overrides/router-image.yml \
#     -f deploy/overrides/router-fifo.yml ... up -d
services:
  router:
    user: "0:0"
    cap_drop: [ALL]
    cap_add: [SYS_NICE]
    command: ["chrt", "--fifo", "20", "python", "-m", "hrc.cell.router", "--zenoh", "/etc/hrc/zenoh/router.json5"]
