#!/usr/bin/env bash
# A base image for deploy/Dockerfile made from Debian packages alone, for hosts that cannot pull
# python:3.11-slim (no container registry reachable: air-gapped factory networks, this CI).
#
#   scripts/base-image.sh [--tag TAG] [--suite SUITE] [--mirror URL] [--workdir DIR] [--cache DIR]
#                         [--rebuild]
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=TAG -t hrc-admittance:0.1.0 .
#
# debootstrap (minbase) of Debian bookworm with python3 (3.11), python3-venv and ca-certificates,
# apt's caches and lists removed, imported with `docker import`. The Dockerfile makes its own venv
# on that python3. The mirror may be a local one (an apt mirror or proxy on the factory network).
# Needs root, debootstrap and a running Docker engine. An image of this TAG whose recipe label
# matches is reused (printed as such) unless --rebuild: the debootstrap takes one to two minutes.
# The downloaded packages are kept as a debootstrap tarball in the cache directory (--cache, default
# $HRC_CACHE_DIR or /var/cache/hrc; outside the repository), so that an engine without the image
# bootstraps again without the network; --rebuild downloads them anew. Downloads are retried.
set -euo pipefail

TAG=hrc-base:bookworm
SUITE=bookworm
MIRROR=http://deb.debian.org/debian
WORKDIR=""
CACHE=${HRC_CACHE_DIR:-/var/cache/hrc}
REBUILD=0
TRIES=3
PACKAGES=python3,python3-venv,ca-certificates

usage() { sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "base-image: $*" >&2; exit 1; }

while [ $# -gt 0 ]; do
  case "$1" in
    --tag) TAG=${2:?--tag needs a value}; shift 2 ;;
    --suite) SUITE=${2:?--suite needs a value}; shift 2 ;;
    --mirror) MIRROR=${2:?--mirror needs a value}; shift 2 ;;
    --workdir) WORKDIR=${2:?--workdir needs a value}; shift 2 ;;
    --cache) CACHE=${2:?--cache needs a value}; shift 2 ;;
    --rebuild) REBUILD=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) usage >&2; die "unknown argument: $1" ;;
  esac
done

[ "$(id -u)" -eq 0 ] || die "debootstrap needs root (run with sudo)"
command -v debootstrap >/dev/null || die "debootstrap is not installed (apt-get install debootstrap)"
docker info >/dev/null 2>&1 || die "no Docker engine answers (docker info failed)"

# The recipe, as a label: an image made by another recipe (packages, suite, mirror, this script's
# steps) is not reused.
RECIPE="v1 suite=$SUITE variant=minbase packages=$PACKAGES arch=$(dpkg --print-architecture)"
RECIPE_ID=$(printf '%s' "$RECIPE" | sha256sum | cut -c1-16)
if [ "$REBUILD" -eq 0 ]; then
  have=$(docker image inspect -f '{{ index .Config.Labels "org.hrc.base-recipe" }}' "$TAG" 2>/dev/null || true)
  if [ "$have" = "$RECIPE_ID" ]; then
    echo "base-image: $TAG is there (recipe $RECIPE_ID): reused"
    exit 0
  fi
fi

own_workdir=0
if [ -z "$WORKDIR" ]; then
  WORKDIR=$(mktemp -d /var/tmp/hrc-base.XXXXXX)
  own_workdir=1
fi
ROOTFS="$WORKDIR/rootfs"
cleanup() {
  if [ "$own_workdir" -eq 1 ]; then rm -rf "$WORKDIR"; else rm -rf "$ROOTFS"; fi
}
trap cleanup EXIT
rm -rf "$ROOTFS"

start=$(date +%s)
DEBS="$CACHE/debootstrap-$SUITE-$RECIPE_ID.tgz"  # the packages debootstrap downloaded, for this recipe
mkdir -p "$CACHE"
if [ "$REBUILD" -eq 1 ] || [ ! -s "$DEBS" ]; then
  echo "base-image: downloading the packages of $SUITE ($PACKAGES) from $MIRROR into $DEBS"
  ok=0
  for try in $(seq 1 "$TRIES"); do
    rm -rf "$ROOTFS"
    if debootstrap --variant=minbase --include="$PACKAGES" --make-tarball="$DEBS.part" "$SUITE" "$ROOTFS" \
         "$MIRROR" > "$WORKDIR/debootstrap-download.log" 2>&1; then
      ok=1; break
    fi
    echo "base-image: download attempt $try of $TRIES failed: $(tail -1 "$WORKDIR/debootstrap-download.log")" >&2
    [ "$try" -lt "$TRIES" ] && sleep $(( 10 * try ))
  done
  if [ "$ok" -eq 0 ]; then
    rm -f "$DEBS.part"
    tail -20 "$WORKDIR/debootstrap-download.log" >&2
    die "debootstrap could not download $SUITE from $MIRROR ($TRIES attempts; log above)"
  fi
  mv "$DEBS.part" "$DEBS"
else
  echo "base-image: the packages of $SUITE from the cache ($DEBS)"
fi
rm -rf "$ROOTFS"
echo "base-image: debootstrap $SUITE ($PACKAGES) from $DEBS"
if ! debootstrap --variant=minbase --include="$PACKAGES" --unpack-tarball="$DEBS" "$SUITE" "$ROOTFS" \
     "$MIRROR" > "$WORKDIR/debootstrap.log" 2>&1; then
  tail -20 "$WORKDIR/debootstrap.log" >&2
  rm -f "$DEBS"  # a cache that does not bootstrap is not kept: the next run downloads again
  die "debootstrap of $SUITE from $DEBS failed (log above; the cached packages removed)"
fi
# What only the bootstrap needed: downloaded packages, package lists, manuals.
rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/* "$ROOTFS"/usr/share/man/* \
       "$ROOTFS"/var/log/*.log "$ROOTFS"/var/cache/debconf/*-old
version=$(chroot "$ROOTFS" python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])') \
  || die "the bootstrapped system has no working python3"

tar --numeric-owner -C "$ROOTFS" -c . | docker import \
  --change "LABEL org.hrc.base-recipe=$RECIPE_ID" \
  --change "LABEL org.opencontainers.image.description=\"Debian $SUITE minbase, python3 $version (scripts/base-image.sh)\"" \
  --change "ENV LANG=C.UTF-8" \
  --change 'CMD ["/bin/bash"]' \
  - "$TAG" >/dev/null
echo "base-image: $TAG made in $(( $(date +%s) - start )) s (Debian $SUITE, python3 $version, recipe $RECIPE_ID)"
