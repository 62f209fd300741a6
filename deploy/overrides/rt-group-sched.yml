# Override for a host whose kernel has CONFIG_RT_GROUP_SCHED (cgroup v1 with cpu.rt_runtime_us, as
# on this project's CI machines): there a thread in a container gets SCHED_FIFO only within a
# real-time budget of its container's own, carved from the daemon's (dockerd --cpu-rt-runtime=900000);
# without one sched_setscheduler fails with EPERM even with SYS_NICE.
#
#   docker compose -f deploy/docker-compose.yml -f deploy/overrides/rt-group-sched.yml ... up -d
#
# Microseconds of real-time CPU per second (per CPU) for each container that asks for SCHED_FIFO:
# several times what each used on this project's 2-core CI machine (10-25 % of one CPU); a container
# that overruns its budget is stopped until the next second, so keep it generous. The sum must stay
# within the daemon's.
services:
  sensor_gw:
    cpu_rt_runtime: 150000
  robot_gw:
    cpu_rt_runtime: 150000
  controller:
    cpu_rt_runtime: 200000
  safety_walls:
    cpu_rt_runtime: 200000
  router:  # used only with router-fifo.yml (the router at SCHED_FIFO 20): a few % of a CPU
    cpu_rt_runtime: 50000
  sim:  # the KUKA stand-in keeps the robot's clock at SCHED_FIFO 30, its sensor threads at 29
    cpu_rt_runtime: 150000
