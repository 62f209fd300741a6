#!/usr/bin/env bash
# The compose deployment, run for real (issue 20): build the images, bring up the simulated cell with
# docker compose, kill each service with SIGKILL and check that it comes back, run the two- and
# three-host files as far as one machine allows, and keep the recording.
#
#   scripts/compose-check.sh --out DIR [--no-install] [--base-image auto|pull|debian] [--keep-engine]
#
# Where missing (Debian/Ubuntu hosts, as root) it installs the Docker engine (Debian's docker.io),
# Compose v2 (Debian trixie's docker-compose: bookworm has only 1.29; a trixie apt source pinned at
# priority 1, so nothing else comes from trixie) and mmdebstrap; starts dockerd if none answers
# (--iptables=false --ip6tables=false --bridge=none: every service uses the host's network; plus a
# real-time budget where the kernel has CONFIG_RT_GROUP_SCHED); builds the image on python:3.11-slim
# or, where that cannot be pulled, on a base made from Debian packages (scripts/base-image.sh),
# giving the build the host's CA bundle (a proxy that re-signs TLS); picks the overrides by probing
# the host (the router from this image, at SCHED_FIFO 20 with the watching monitor at 10 where a
# container may have SCHED_FIFO; no rtprio limit; a real-time budget per container); then runs
# scripts/compose_drill.py with the project's venv (bash scripts/setup.sh makes it).
#
# DIR gets compose-check.json (what was measured and every failure), monitor.jsonl (the monitor's
# snapshots), recordings/ (the MCAP files) and logs/ (the build's, each container's, dockerd's).
# The development PKI and the mounted configs live in a temporary directory that uid 10001 can
# reach, removed at the end. A dockerd this script started is stopped again unless --keep-engine.
# Exit 0 only if every goal was met; 1 on a failure (the reason on stderr and in the JSON); 2 on a
# bad command line.
set -euo pipefail

REPO=$(cd "$(dirname "$0")/.." && pwd)
OUT=""
INSTALL=1
KEEP_ENGINE=0
DOCKERD_PID=""
WORK=""
BASE=auto
IMAGE=${HRC_IMAGE:-hrc-admittance:0.1.0}
BASE_TAG=hrc-base:bookworm
DOCKERD_RT_US=950000  # the daemon's real-time budget (µs per s) on a CONFIG_RT_GROUP_SCHED kernel

usage() { sed -n '2,24p' "$0" | sed 's/^# \{0,1\}//'; }
die() {
  echo "compose-check: $*" >&2
  if [ -n "${OUT:-}" ] && [ -d "$OUT" ]; then  # the JSON says why, as the drill's does
    python3 -c 'import json, sys; print(json.dumps({"ok": False, "failures": [sys.argv[1]]}, indent=2))' \
      "$*" > "$OUT/compose-check.json"
  fi
  exit 1
}
say() { echo "compose-check: $*" >&2; }

while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT=${2:-}; [ -n "$OUT" ] || { usage >&2; echo "compose-check: --out needs a directory" >&2; exit 2; }; shift 2 ;;
    --no-install) INSTALL=0; shift ;;
    --keep-engine) KEEP_ENGINE=1; shift ;;
    --base-image) BASE=${2:-}; shift $(( $# >= 2 ? 2 : 1 ))
      case "$BASE" in auto|pull|debian) ;; *) echo "compose-check: --base-image auto, pull or debian" >&2; exit 2 ;; esac ;;
    -h|--help) usage; exit 0 ;;
    *) usage >&2; echo "compose-check: unknown argument: $1" >&2; exit 2 ;;
  esac
done
[ -n "$OUT" ] || { usage >&2; echo "compose-check: --out DIR is required" >&2; exit 2; }
mkdir -p "$OUT/logs"
OUT=$(cd "$OUT" && pwd)
START=$(date +%s)
PHASES=()  # name=seconds since the start, merged into compose-check.json at the end
LOAD_START=$(cut -d' ' -f1-3 /proc/loadavg)
phase() { PHASES+=("$*=$(( $(date +%s) - START ))"); say "[$(( $(date +%s) - START )) s] $*"; }
cleanup() {
  [ -n "$WORK" ] && rm -rf "$WORK"
  if [ -n "$DOCKERD_PID" ] && [ "$KEEP_ENGINE" -eq 0 ]; then
    kill "$DOCKERD_PID" 2>/dev/null && say "stopped the dockerd it started (pid $DOCKERD_PID)"
  fi
  return 0
}
trap cleanup EXIT

# -- 1. what it needs ------------------------------------------------------------------------------
need_install() {
  [ "$INSTALL" -eq 1 ] || die "$1 is missing (and --no-install was given)"
  [ "$(id -u)" -eq 0 ] || die "$1 is missing; installing it needs root"
  command -v apt-get >/dev/null || die "$1 is missing and this host has no apt-get: install it by hand"
}
# apt on a flaky network: apt's own retries per file, and the whole step tried again, the reason
# printed (a CI run on a fresh machine must fail for the network only when it stays down).
APT_OPTS=(-o Acquire::Retries=5 -o Acquire::http::Timeout=30)
retry() {  # retry WHAT CMD...: three attempts 10 and 20 s apart, the last output kept
  local what=$1 try out; shift
  for try in 1 2 3; do
    if out=$("$@" 2>&1); then return 0; fi
    say "$what: attempt $try of 3 failed: $(printf '%s' "$out" | grep -v '^debconf' | tail -2 | tr '\n' ' ')"
    [ "$try" -lt 3 ] && sleep $(( 10 * try ))
  done
  die "$what failed 3 times (last: $(printf '%s' "$out" | tail -1))"
}
APT_UPDATED=0
apt_install() {
  if [ "$APT_UPDATED" -eq 0 ]; then retry "apt-get update" apt-get "${APT_OPTS[@]}" update -qq; APT_UPDATED=1; fi
  retry "apt-get install $*" env DEBIAN_FRONTEND=noninteractive \
    apt-get "${APT_OPTS[@]}" install -y -qq --no-install-recommends "$@"
}
phase "checking the tools"
if ! command -v dockerd >/dev/null; then
  need_install "the Docker engine (dockerd)"
  say "installing Debian's docker.io"
  apt_install docker.io
fi
if ! docker compose version >/dev/null 2>&1; then
  need_install "Docker Compose v2 (docker compose)"
  say "installing docker-compose from Debian trixie (pinned: only this package)"
  cat > /etc/apt/sources.list.d/hrc-trixie.sources <<'EOF'
# Added by hrc-admittance scripts/compose-check.sh: Docker Compose v2 (docker-compose) only;
# pinned at priority 1 in /etc/apt/preferences.d/hrc-trixie.pref, so nothing else is taken from it.
Types: deb
URIs: http://deb.debian.org/debian
Suites: trixie
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  printf 'Package: *\nPin: release n=trixie\nPin-Priority: 1\n' > /etc/apt/preferences.d/hrc-trixie.pref
  retry "apt-get update (trixie)" apt-get "${APT_OPTS[@]}" update -qq \
    -o Dir::Etc::sourcelist=/etc/apt/sources.list.d/hrc-trixie.sources \
    -o Dir::Etc::sourceparts=- -o APT::Get::List-Cleanup=0
  retry "apt-get install docker-compose/trixie" env DEBIAN_FRONTEND=noninteractive \
    apt-get "${APT_OPTS[@]}" install -y -qq --no-install-recommends docker-compose/trixie
  docker compose version >/dev/null 2>&1 || die "docker compose still does not answer after installing docker-compose"
fi
docker compose version
[ -x "$REPO/.venv/bin/hrc" ] || { phase "making the project's venv (scripts/setup.sh)"; bash "$REPO/scripts/setup.sh"; }
PY="$REPO/.venv/bin/python"

# -- 2. the engine ---------------------------------------------------------------------------------
RT_GROUP=0
[ -f /sys/fs/cgroup/cpu/cpu.rt_runtime_us ] && RT_GROUP=1
if ! docker info >/dev/null 2>&1; then
  phase "starting dockerd"
  mkdir -p "$OUT/logs"
  rt_flag=()
  [ "$RT_GROUP" -eq 1 ] && rt_flag=(--cpu-rt-runtime="$DOCKERD_RT_US")
  setsid dockerd --iptables=false --ip6tables=false --bridge=none "${rt_flag[@]}" \
    > "$OUT/logs/dockerd.log" 2>&1 < /dev/null &
  DOCKERD_PID=$!
  for _ in $(seq 1 60); do docker info >/dev/null 2>&1 && break; sleep 0.5; done
  docker info >/dev/null 2>&1 || { tail -5 "$OUT/logs/dockerd.log" >&2; die "dockerd did not come up (log above)"; }
  say "dockerd runs (pid $DOCKERD_PID, log $OUT/logs/dockerd.log)"
fi

# -- 3. the images ---------------------------------------------------------------------------------
FILES=(-f "$REPO/deploy/docker-compose.yml")
SAFETY_FILES=(-f "$REPO/deploy/compose.safety-host.yml")
# The ports the cell takes on the host network: a port in use is a clear failure now, not a hang later.
for port in 7447 7451 7452 7453 7454 7455 49202; do
  if ss -Hltn "sport = :$port" 2>/dev/null | grep -q .; then die "TCP port $port is in use on this host (the cell needs it)"; fi
done
for port in 49200 49201; do
  if ss -Hlun "sport = :$port" 2>/dev/null | grep -q .; then die "UDP port $port is in use on this host (the cell needs it)"; fi
done

phase "the base image ($BASE)"
BASE_IMAGE=python:3.11-slim
if [ "$BASE" != debian ] && { docker image inspect "$BASE_IMAGE" >/dev/null 2>&1 || timeout 60 docker pull -q "$BASE_IMAGE" >/dev/null 2>&1; }; then
  say "base: $BASE_IMAGE"
elif [ "$BASE" = pull ]; then
  die "cannot pull $BASE_IMAGE (no container registry reachable?); --base-image debian builds one from Debian packages"
else
  if ! command -v mmdebstrap >/dev/null; then need_install mmdebstrap; apt_install mmdebstrap; fi
  say "base: $BASE_TAG from Debian packages (python:3.11-slim cannot be pulled here)"
  "$REPO/scripts/base-image.sh" --tag "$BASE_TAG"
  BASE_IMAGE=$BASE_TAG
fi

phase "building $IMAGE on $BASE_IMAGE"
CA_COPY="$REPO/deploy/build-ca/compose-check-host.crt"
HOST_CA=${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}
if [ -f "$HOST_CA" ]; then cp "$HOST_CA" "$CA_COPY"; fi
build_rc=0
for try in 1 2; do  # a second attempt for a download that failed (pip retries each file itself too)
  build_rc=0
  DOCKER_BUILDKIT=0 docker build --network host -f "$REPO/deploy/Dockerfile" --build-arg BASE_IMAGE="$BASE_IMAGE" \
    -t "$IMAGE" "$REPO" > "$OUT/logs/build.log" 2>&1 || build_rc=$?
  [ "$build_rc" -eq 0 ] && break
  [ "$try" -eq 1 ] && { say "the image build failed (exit $build_rc): $(tail -1 "$OUT/logs/build.log"); trying again in 15 s"; sleep 15; }
done
rm -f "$CA_COPY"
if [ "$build_rc" -ne 0 ]; then tail -15 "$OUT/logs/build.log" >&2 || true; die "the image build failed (log above, $OUT/logs/build.log)"; fi
# The router: eclipse/zenoh where the engine has it or can pull it, else this project's image.
ZENOH_IMAGE=$(sed -n 's/^ *image: \(eclipse\/zenoh:[^ ]*\).*/\1/p' "$REPO/deploy/docker-compose.yml" | head -1)
if docker image inspect "$ZENOH_IMAGE" >/dev/null 2>&1 || timeout 60 docker pull -q "$ZENOH_IMAGE" >/dev/null 2>&1; then
  say "router: $ZENOH_IMAGE"
else
  say "router: $IMAGE running python -m hrc.cell.router (deploy/overrides/router-image.yml; $ZENOH_IMAGE cannot be pulled)"
  FILES+=(-f "$REPO/deploy/overrides/router-image.yml")
fi

# -- 4. what this host's runtime allows --------------------------------------------------------------
if ! docker run --rm --network host --ulimit rtprio=95 --entrypoint true "$IMAGE" >/dev/null 2>&1; then
  say "this runtime cannot raise RLIMIT_RTPRIO: deploy/overrides/no-rtprio.yml (SCHED_FIFO from SYS_NICE alone)"
  FILES+=(-f "$REPO/deploy/overrides/no-rtprio.yml")
  SAFETY_FILES+=(-f "$REPO/deploy/overrides/no-rtprio.safety-host.yml")
fi
# The outside observer's path at SCHED_FIFO (the router 20, the watching monitor 10): at normal
# priority behind the cell's SCHED_FIFO processes on a loaded host, the monitor saw 57-73 of the
# robot's 250 states a second. Only for the router from this image (its command takes chrt), and
# only where this runtime lets a container have SCHED_FIFO at all.
MONITOR_FIFO=0
if [[ " ${FILES[*]} " == *router-image.yml* ]] \
   && docker run --rm --network host --user 0:0 --cap-drop ALL --cap-add SYS_NICE \
        $([ "$RT_GROUP" -eq 1 ] && echo --cpu-rt-runtime=10000) --entrypoint chrt "$IMAGE" --fifo 20 true \
        >/dev/null 2>&1; then
  say "the router and the watching monitor at SCHED_FIFO 20 and 10 (deploy/overrides/router-fifo.yml)"
  FILES+=(-f "$REPO/deploy/overrides/router-fifo.yml")
  MONITOR_FIFO=10
else
  say "the router and the watching monitor at normal priority (SCHED_FIFO not granted to the router here)"
fi
if [ "$RT_GROUP" -eq 1 ]; then
  say "kernel with CONFIG_RT_GROUP_SCHED: deploy/overrides/rt-group-sched.yml (a real-time budget per container)"
  FILES+=(-f "$REPO/deploy/overrides/rt-group-sched.yml")
  SAFETY_FILES+=(-f "$REPO/deploy/overrides/rt-group-sched.safety-host.yml")
fi

# -- 5. credentials: development PKI for the containers, the monitor's config for this host ---------
# In a directory of their own that uid 10001 (the image's user) can reach wherever the checkout is:
# the PKI, and copies of deploy/zenoh and deploy/config as the containers mount them.
phase "development certificates, the mounted configs, the host's monitor config"
WORK=$(mktemp -d /var/tmp/hrc-compose-check.XXXXXX)
chmod 711 "$WORK"
bash "$REPO/deploy/make-dev-certs.sh" --group 10001 "$WORK/pki" >/dev/null
cp -r "$REPO/deploy/zenoh" "$WORK/zenoh"
cp -r "$REPO/deploy/config" "$WORK/config"
chmod -R a+rX "$WORK/zenoh" "$WORK/config"
"$PY" -m hrc.zenohcfg --out "$WORK/host-zenoh" --pki-dir "$WORK/pki" >/dev/null
if ! setpriv --reuid 10001 --regid 10001 --clear-groups cat "$WORK/pki/monitor.key" "$WORK/zenoh/monitor.json5" \
     >/dev/null 2>&1; then
  die "uid 10001 (the image's user) cannot read $WORK/pki/monitor.key or $WORK/zenoh/monitor.json5"
fi

# -- 6. the drill ------------------------------------------------------------------------------------
phase "the drill (scripts/compose_drill.py)"
drill_files=()
for ((i = 1; i < ${#FILES[@]}; i += 2)); do drill_files+=(--file "${FILES[i]}"); done
for ((i = 1; i < ${#SAFETY_FILES[@]}; i += 2)); do drill_files+=(--safety-file "${SAFETY_FILES[i]}"); done
rc=0
(cd "$REPO" && "$PY" scripts/compose_drill.py --out "$OUT" "${drill_files[@]}" \
  --monitor-file "$REPO/deploy/compose.monitor-host.yml" --env-file "$REPO/deploy/sim.env" \
  --pki "$WORK/pki" --zenoh-dir "$WORK/zenoh" --config-dir "$WORK/config" --image "$IMAGE" \
  --monitor-zenoh "$WORK/host-zenoh/monitor.json5" --monitor-fifo "$MONITOR_FIFO" \
  --cell-spec "$WORK/config/cell.yaml" --hrc "$REPO/.venv/bin/hrc" --python "$PY") || rc=$?
phase "done (exit $rc)"
# What the whole run took, by phase, and the host's load around it (the timing goals depend on it).
if [ -f "$OUT/compose-check.json" ]; then
  "$PY" - "$OUT/compose-check.json" "$(( $(date +%s) - START ))" "$LOAD_START" "$(cut -d' ' -f1-3 /proc/loadavg)" \
    "${PHASES[@]}" <<'PYEOF' || say "could not add the timings to compose-check.json"
import json, sys
path, total, load0, load1, *phases = sys.argv[1:]
data = json.load(open(path))
data["total_s"] = int(total)
data["phases_started_s"] = {p.rsplit("=", 1)[0]: int(p.rsplit("=", 1)[1]) for p in phases}
data["load_avg"] = {"start": load0, "end": load1}
open(path, "w").write(json.dumps(data, indent=2) + "\n")
PYEOF
fi
exit "$rc"
