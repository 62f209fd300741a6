# One image for every service of the cell, for hrc monitor and hrc health, and (compose.router.yml)
# for the router where no zenohd image can be had.
#
#   docker build -f deploy/Dockerfile -t hrc-admittance:0.1.0 .
#   # where python:3.11-slim cannot be pulled (air-gapped, no registry): a base from Debian packages
#   scripts/base-image.sh --tag hrc-base:bookworm
#   docker build -f deploy/Dockerfile --build-arg BASE_IMAGE=hrc-base:bookworm -t hrc-admittance:0.1.0 .
#
# Build context: the repository root (.dockerignore lets in only what the image needs). The package
# is built as a wheel from the repo's own pyproject.toml and installed into a venv on the base's
# python3 (3.11: python:3.11-slim's, or Debian bookworm's); nothing else from the build stage is kept.
# Wheels come from the package index, or with --build-arg OFFLINE=1 only from deploy/wheels/
# (docs/DEPLOY.md, air-gapped build). A network whose proxy re-signs TLS needs its CA bundle in
# deploy/build-ca/*.crt (the build stage's pip uses it; the image never contains it).
# The container runs as an unprivileged user (uid 10001). Real-time scheduling for robot_gw,
# controller and safety_walls comes from the compose file's rtprio limit (docs/DEPLOY.md).
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS build
ARG OFFLINE=0
WORKDIR /src
RUN python3 -m venv /opt/build
COPY deploy/build-ca/ /tmp/build-ca/
COPY deploy/wheels/ /tmp/local-wheels/
# 1. The dependencies and the build backend, from pyproject.toml alone: this layer stays cached while
#    only the sources change (README.md, which the package's metadata names, comes in step 2: an
#    edit of it rebuilt this layer, every wheel fetched from the index again).
COPY pyproject.toml ./
RUN set -eu; \
    if ls /tmp/build-ca/*.crt >/dev/null 2>&1; then \
      cat /tmp/build-ca/*.crt > /tmp/pip-ca.pem; export PIP_CERT=/tmp/pip-ca.pem; fi; \
    if [ "$OFFLINE" = 1 ]; then export PIP_NO_INDEX=1; fi; \
    /opt/build/bin/python -c 'import tomllib; p = tomllib.load(open("pyproject.toml", "rb")); \
print("\n".join(p["project"]["dependencies"] + p["build-system"]["requires"]))' > /tmp/requirements.txt; \
    /opt/build/bin/pip wheel --no-cache-dir --find-links /tmp/local-wheels --wheel-dir /wheels \
      -r /tmp/requirements.txt
# 2. The package itself, built offline against the wheels of step 1.
COPY README.md ./
COPY common ./common
COPY core ./core
COPY sim ./sim
COPY recording ./recording
COPY services ./services
COPY hrc ./hrc
RUN /opt/build/bin/pip wheel --no-cache-dir --no-index --find-links /wheels --no-deps --wheel-dir /wheels .

FROM ${BASE_IMAGE}
LABEL org.opencontainers.image.title="hrc-admittance" \
      org.opencontainers.image.description="Adaptive admittance hand-guiding cell: the five Zenoh services"
RUN groupadd --system --gid 10001 hrc \
 && useradd --system --uid 10001 --gid hrc --home-dir /home/hrc --create-home --shell /usr/sbin/nologin hrc \
 && mkdir -p /var/lib/hrc/recordings /var/lib/hrc/sim /etc/hrc \
 && chown hrc:hrc /var/lib/hrc/recordings /var/lib/hrc/sim \
 && python3 -m venv /opt/hrc
COPY --from=build /wheels /tmp/wheels
RUN /opt/hrc/bin/pip install --no-cache-dir --no-index --find-links /tmp/wheels hrc-admittance \
 && rm -rf /tmp/wheels
# Development Zenoh configs and service configs as defaults; compose mounts the installation's own
# over /etc/hrc/zenoh and /etc/hrc/config. Certificates are never baked in: mount them at /etc/hrc/pki,
# readable by uid or gid 10001 (deploy/make-dev-certs.sh --group 10001; docs/DEPLOY.md, ownership).
COPY deploy/zenoh /etc/hrc/zenoh
COPY deploy/config /etc/hrc/config
ENV PATH=/opt/hrc/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1
USER hrc
WORKDIR /home/hrc
VOLUME ["/var/lib/hrc/recordings", "/var/lib/hrc/sim"]
# Each compose service names its own command (python -m services.<name> ...).
CMD ["python", "-m", "hrc", "--help"]
