# pfnn-locomotion for one studio machine: the gRPC service on 127.0.0.1:50051 of this host.
#   PFNN_WEIGHTS_DIR=/path/to/pfnn docker compose -f deploy/compose.yaml up -d --build
#   (podman: podman-compose -f deploy/compose.yaml up -d, or build with deploy/build-image.sh)
# Inside the container the server listens on 0.0.0.0; the published port is bound to the host's loopback
# only, so plaintext (--insecure) is acceptable here. To let other machines in, use TLS and a token:
#   PFNN_PUBLISH_ADDRESS=0.0.0.0 docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml up -d
name: pfnn-locomotion

services:
  pfnn-locomotion:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: ${PFNN_IMAGE:-localhost/pfnn-locomotion:latest}
    command: ["serve", "--host", "0.0.0.0", "--port", "50051", "--insecure",
              "--metrics-port", "9100", "--metrics-host", "0.0.0.0"]
    ports:
      # gRPC on this host's loopback only; PFNN_PUBLISH_ADDRESS=0.0.0.0 only together with compose.tls.yaml
      - "${PFNN_PUBLISH_ADDRESS:-127.0.0.1}:${PFNN_PORT:-50051}:50051"
      - "127.0.0.1:${PFNN_METRICS_PORT:-9100}:9100"   # Prometheus /metrics
    volumes:
      # a verified copy of the PFNN release (a data root or its network/pfnn), read-only
      - type: bind
        source: ${PFNN_WEIGHTS_DIR:-../../shared/pfnn}
        target: /weights
        read_only: true
      # ONNX exports, kept across restarts (keyed by the weights' hash)
      - pfnn-cache:/cache
    environment:
      PFNN_WEIGHTS: /weights
      PFNN_CACHE: /cache
      PFNN_THREADS: "2"              # onnxruntime threads, = the CPU limit below
    read_only: true
    tmpfs:
      - /tmp:size=64m
    user: "10001:10001"
    cap_drop: ["ALL"]
    security_opt: ["no-new-privileges:true"]
    ulimits:                         # both: podman replaces all its defaults when one is given
      nofile: {soft: 20000, hard: 20000}
      nproc: {soft: 4096, hard: 4096}
    healthcheck:
      test: ["CMD", "pfnn-healthcheck"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 180s
    stop_signal: SIGTERM
    stop_grace_period: 45s           # > the server's --drain-seconds (30)
    restart: unless-stopped
    deploy:
      resources:
        limits: {cpus: "2", memory: 2g}

volumes:
  pfnn-cache: {}
