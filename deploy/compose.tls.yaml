# Override for deploy/compose.yaml: TLS and a bearer token, reachable from other machines.
#   mkdir -p deploy/secrets && cp server.crt deploy/secrets/tls.crt && cp server.key deploy/secrets/tls.key
#   openssl rand -hex 32 > deploy/secrets/token && chmod 644 deploy/secrets/*   (readable by uid 10001)
#   PFNN_PUBLISH_ADDRESS=0.0.0.0 docker compose -f deploy/compose.yaml -f deploy/compose.tls.yaml up -d
# deploy/secrets/ is ignored by git and by the image build; never commit it.
services:
  pfnn-locomotion:
    command: ["serve", "--host", "0.0.0.0", "--port", "50051",
              "--tls-cert", "/run/secrets/pfnn/tls.crt", "--tls-key", "/run/secrets/pfnn/tls.key",
              "--token-file", "/run/secrets/pfnn/token",
              "--metrics-port", "9100", "--metrics-host", "0.0.0.0"]
    volumes:
      - type: bind
        source: ./secrets
        target: /run/secrets/pfnn
        read_only: true
