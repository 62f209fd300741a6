#!/usr/bin/env bash
# A base image for deploy/Dockerfile made from Debian packages alone, for hosts that cannot pull
# python:3.11-slim (no container registry reachable: air-gapped factory networks, this CI).
#
#   scripts/base-image.sh [--tag TAG] [--suite SUITE] [--mirror URL] [--cache DIR] [--rebuild]
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=TAG -t hrc-admittance:0.1.0 .
#
# mmdebstrap (minbase) of Debian bookworm with python3 (3.11), python3-venv and ca-certificates,
# without apt's lists and caches, manuals, docs and locales, imported with `docker import`. The Dockerfile
# makes its own venv on that python3. The mirror may be a local one (an apt mirror or proxy on the
# factory network). Needs root, mmdebstrap and a running Docker engine. An image of this TAG whose
# recipe label matches is reused (printed as such) unless --rebuild. The root filesystem is kept as
# a tarball in the cache directory (--cache, default $HRC_CACHE_DIR or /var/cache/hrc; outside the
# repository), so that an engine without the image imports it again without the network; --rebuild
# makes it anew. A failed download is tried three times.
set -euo pipefail

TAG=hrc-base:bookworm
SUITE=bookworm
MIRROR=http://deb.debian.org/debian
CACHE=${HRC_CACHE_DIR:-/var/cache/hrc}
REBUILD=0
TRIES=3
PACKAGES=python3,python3-venv,ca-certificates

usage() { sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "base-image: $*" >&2; exit 1; }

while [ $# -gt 0 ]; do
  case "$1" in
    --tag) TAG=${2:?--tag needs a value}; shift 2 ;;
    --suite) SUITE=${2:?--suite needs a value}; shift 2 ;;
    --mirror) MIRROR=${2:?--mirror needs a value}; shift 2 ;;
    --cache) CACHE=${2:?--cache needs a value}; shift 2 ;;
    --rebuild) REBUILD=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) usage >&2; die "unknown argument: $1" ;;
  esac
done

[ "$(id -u)" -eq 0 ] || die "mmdebstrap needs root here (run with sudo)"
command -v mmdebstrap >/dev/null || die "mmdebstrap is not installed (apt-get install mmdebstrap)"
docker info >/dev/null 2>&1 || die "no Docker engine answers (docker info failed)"

# The recipe, as a label: an image made by another recipe (packages, suite, what is left out, this
# script's steps) is not reused. The mirror is not part of it: any mirror of the suite gives the same.
EXCLUDE=('/usr/share/man/*' '/usr/share/doc/*' '/usr/share/info/*' '/usr/share/locale/*')  # globs, expanded in the new system
RECIPE="v2 mmdebstrap suite=$SUITE variant=minbase packages=$PACKAGES exclude=${EXCLUDE[*]} arch=$(dpkg --print-architecture)"
RECIPE_ID=$(printf '%s' "$RECIPE" | sha256sum | cut -c1-16)
if [ "$REBUILD" -eq 0 ]; then
  have=$(docker image inspect -f '{{ index .Config.Labels "org.hrc.base-recipe" }}' "$TAG" 2>/dev/null || true)
  if [ "$have" = "$RECIPE_ID" ]; then
    echo "base-image: $TAG is there (recipe $RECIPE_ID): reused"
    exit 0
  fi
fi

start=$(date +%s)
ROOTFS="$CACHE/base-$SUITE-$RECIPE_ID.tar"  # the root filesystem, for this recipe
mkdir -p "$CACHE"
if [ "$REBUILD" -eq 1 ] || [ ! -s "$ROOTFS" ]; then
  echo "base-image: mmdebstrap $SUITE ($PACKAGES) from $MIRROR into $ROOTFS"
  # removed once the system is made (dpkg's path-exclude breaks the essential packages' unpacking)
  prune="rm -rf$(printf ' "$1"%s' "${EXCLUDE[@]}")"
  ok=0
  for try in $(seq 1 "$TRIES"); do
    rm -f "$ROOTFS.part"
    if mmdebstrap --variant=minbase --include="$PACKAGES" --format=tar --customize-hook="$prune" \
         --aptopt='Acquire::Retries "5"' --aptopt='Acquire::http::Timeout "30"' \
         "$SUITE" "$ROOTFS.part" "$MIRROR" > "$CACHE/mmdebstrap.log" 2>&1; then
      ok=1; break
    fi
    echo "base-image: attempt $try of $TRIES failed: $(grep -m1 -E '^E:' "$CACHE/mmdebstrap.log" || tail -1 "$CACHE/mmdebstrap.log")" >&2
    [ "$try" -lt "$TRIES" ] && sleep $(( 10 * try ))
  done
  if [ "$ok" -eq 0 ]; then
    rm -f "$ROOTFS.part"
    tail -20 "$CACHE/mmdebstrap.log" >&2
    die "mmdebstrap could not make $SUITE from $MIRROR ($TRIES attempts; log above)"
  fi
  mv "$ROOTFS.part" "$ROOTFS"
  # another recipe's root filesystem of this suite is not used again: not kept
  find "$CACHE" -maxdepth 1 -name "base-$SUITE-*.tar" ! -name "${ROOTFS##*/}" -delete
else
  echo "base-image: the root filesystem of $SUITE from the cache ($ROOTFS)"
fi

docker import \
  --change "LABEL org.hrc.base-recipe=$RECIPE_ID" \
  --change "LABEL org.opencontainers.image.description=\"Debian $SUITE minbase, python3 (scripts/base-image.sh)\"" \
  --change "ENV LANG=C.UTF-8" \
  --change 'CMD ["/bin/bash"]' \
  "$ROOTFS" "$TAG" >/dev/null
if ! version=$(docker run --rm --network none --entrypoint python3 "$TAG" \
               -c 'import sys, venv, ssl; print("%d.%d" % sys.version_info[:2])' 2>&1); then
  docker image rm -f "$TAG" >/dev/null 2>&1 || true
  rm -f "$ROOTFS"  # a root filesystem without a working python3 is not kept: the next run makes it anew
  die "the image has no working python3 with venv and ssl ($version); image and cached tarball removed"
fi
echo "base-image: $TAG made in $(( $(date +%s) - start )) s (Debian $SUITE, python3 $version, recipe $RECIPE_ID)"
