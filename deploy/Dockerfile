# syntax=docker/dockerfile:1
# pfnn-locomotion gRPC service. Build from the repository root:
#   docker build -f deploy/Dockerfile -t pfnn-locomotion .
#   podman build --format docker -f deploy/Dockerfile -t pfnn-locomotion .   (docker format keeps HEALTHCHECK)
# The image holds no weights: mount a verified copy at /weights (read-only), or set PFNN_FETCH_WEIGHTS=1 to
# download the public release into the /cache volume on start. ONNX exports go to the /cache volume.
# TLS and the bearer token are read from /run/secrets/pfnn/{tls.crt,tls.key,token}; see deploy/README.md.

ARG PYTHON_IMAGE=python:3.11-slim

# ---- build: a virtual environment with the package and its wheels -------------------------------------
FROM ${PYTHON_IMAGE} AS build
# Optional pip settings for builds behind a proxy or a mirror (podman build -v CA:/run/pip-ca.crt:ro
# --build-arg PIP_CERT=/run/pip-ca.crt). Empty means pip's defaults; nothing of them reaches the final image.
ARG PIP_CERT=
ARG PIP_INDEX_URL=
ARG PIP_EXTRA_INDEX_URL=
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONDONTWRITEBYTECODE=1
RUN python3.11 -m venv /opt/pfnn
WORKDIR /src
# Dependencies first (their layer is reused while only the source changes), read from pyproject.toml.
COPY pyproject.toml ./
RUN set -eu; \
    for v in PIP_CERT PIP_INDEX_URL PIP_EXTRA_INDEX_URL; do eval "[ -n \"\${$v}\" ] || unset $v"; done; \
    /opt/pfnn/bin/python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > /tmp/requirements.txt; \
    /opt/pfnn/bin/pip install --upgrade pip setuptools wheel; \
    /opt/pfnn/bin/pip install -r /tmp/requirements.txt
COPY . ./
RUN set -eu; \
    for v in PIP_CERT PIP_INDEX_URL PIP_EXTRA_INDEX_URL; do eval "[ -n \"\${$v}\" ] || unset $v"; done; \
    /opt/pfnn/bin/pip install --no-deps . ; \
    /opt/pfnn/bin/pip check; \
    /opt/pfnn/bin/python -m pip uninstall -q -y pip setuptools wheel; \
    install -m 0755 deploy/healthcheck.py /opt/pfnn/bin/pfnn-healthcheck; \
    install -m 0755 deploy/entrypoint.sh /opt/pfnn/bin/pfnn-entrypoint; \
    sed -i '1s|.*|#!/opt/pfnn/bin/python|' /opt/pfnn/bin/pfnn-healthcheck; \
    /opt/pfnn/bin/pfnn-locomotion --help >/dev/null

# ---- runtime ----------------------------------------------------------------------------------------------
FROM ${PYTHON_IMAGE}
# tini as PID 1 forwards SIGTERM to the server (which drains, then exits 0) and reaps zombies.
RUN if ! command -v tini >/dev/null; then \
        apt-get update && apt-get install -y --no-install-recommends tini && rm -rf /var/lib/apt/lists/*; \
    fi; \
    groupadd --system --gid 10001 pfnn; \
    useradd --system --uid 10001 --gid 10001 --home-dir /home/pfnn --create-home --shell /usr/sbin/nologin pfnn; \
    mkdir -p /weights /cache /run/secrets/pfnn; \
    chown 10001:10001 /cache
COPY --from=build /opt/pfnn /opt/pfnn
ENV PATH=/opt/pfnn/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PFNN_WEIGHTS=/weights \
    PFNN_CACHE=/cache \
    HOME=/home/pfnn
VOLUME ["/cache"]
USER 10001:10001
WORKDIR /home/pfnn
EXPOSE 50051 50052
# Asks the standard grpc.health.v1 service (SERVING only once the models are loaded); the probe reads the
# ports and TLS settings from the server's own command line (the plaintext --health-port when given, else
# the serving port over TLS). The first start exports the ONNX models.
HEALTHCHECK --interval=15s --timeout=5s --start-period=180s --retries=3 CMD ["pfnn-healthcheck"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["tini", "--", "pfnn-entrypoint"]
CMD ["serve", "--host", "0.0.0.0", "--port", "50051", \
     "--tls-cert", "/run/secrets/pfnn/tls.crt", "--tls-key", "/run/secrets/pfnn/tls.key", \
     "--token-file", "/run/secrets/pfnn/token", "--health-port", "50052"]
