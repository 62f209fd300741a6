# Override for a host whose kernel has CONFIG_RT_GROUP_SCHED (cgroup v1 with cpu.rt_runtime_us, as
# on this project's CI machines): there a thread in a container gets SCHED_FIFO only within a
# real-time budget of its container's own, carved from the daemon's (dockerd --cpu-rt-runtime=950000,
# all of the kernel's default sched_rt_runtime_us); without one sched_setscheduler fails with EPERM
# even with SYS_NICE.
#
#   docker compose -f deploy/docker-compose.yml -f deploy/overrides/rt-group-sched.yml ... up -d
#
# Microseconds of real-time CPU per second, per CPU, for each container that asks for SCHED_FIFO.
# A container that overruns its budget has its real-time threads stopped until the next second. With
# the budgets before (router 50000 while it used 0.15 of a core, i.e. 75000 per CPU; sim 150000 for
# 170000) the monitor outside saw 182-191 of the robot's 250 states a second; with these, 246-250
# (scripts/compose-check.sh, 2026-12-22, docs/DEPLOY.md). Sized on the
# slower of this project's 2-core CI machines from each container's CPU there (cores / 2 CPUs:
# sensor_gw 110, robot_gw 125, controller 110, safety_walls 135, router 78, sim 170 ms): about 1.25x,
# the router 1.8x. The sum must stay within the daemon's; tests/test_deploy.py checks it.
services:
  sensor_gw:
    cpu_rt_runtime: 140000
  robot_gw:
    cpu_rt_runtime: 160000
  controller:
    cpu_rt_runtime: 140000
  safety_walls:
    cpu_rt_runtime: 170000
  router:  # used only with router-fifo.yml (the router at SCHED_FIFO 20)
    cpu_rt_runtime: 140000
  sim:  # the KUKA stand-in keeps the robot's clock at SCHED_FIFO 30, its sensor threads at 29
    cpu_rt_runtime: 200000
