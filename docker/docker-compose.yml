# topomapd with its SQLite database in a named volume, a demo vehicle that
# ingests a sample sequence, and an interactive console.
#
#   docker-compose -f docker/docker-compose.yml up -d server
#   docker-compose -f docker/docker-compose.yml run --rm console maps list
#   docker-compose -f docker/docker-compose.yml up vehicle
#
# The server listens on 0.0.0.0 inside its container, so it refuses to
# start without tokens: put a tokens file in docker/secrets/tokens.txt (or
# point TOPOMAP_TOKENS_FILE at one) and give the vehicle and console
# TOPOMAP_TOKEN, or set TOPOMAP_ALLOW_INSECURE=1 for an open server (a
# laptop; the port is published on 127.0.0.1 only unless TOPOMAP_PUBLISH
# says otherwise, e.g. TOPOMAP_PUBLISH=0.0.0.0:50051).
#
# TLS: a certificate and key in docker/secrets/tls.crt and tls.key (or
# TOPOMAP_TLS_CERT_FILE / TOPOMAP_TLS_KEY_FILE). The certificate must name
# `server` (or TOPOMAP_TLS_SERVER_NAME), the host the other containers
# connect to; the health check verifies the same name. The clients trust
# docker/secrets/tls-ca.crt (TOPOMAP_TLS_CA_FILE) when it is non-empty,
# else the certificate itself (self-signed). Empty files, the default,
# mean "off". The vehicle ingests docker/demo-frames/ (committed, made by
# scripts/make_demo_frames.py) unless TOPOMAP_DEMO_FRAMES names a folder.
version: "3.8"

x-image: &image
  image: topomap:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile

x-client-env: &client-env
  TOPOMAP_SERVER: "server:50051"
  TOPOMAP_TOKEN: "${TOPOMAP_TOKEN:-}"
  TOPOMAP_TLS_SERVER_NAME: "${TOPOMAP_TLS_SERVER_NAME:-server}"

x-client-secrets: &client-secrets
  - topomap_tls_cert
  - topomap_tls_ca

services:
  server:
    <<: *image
    restart: unless-stopped
    ports:
      - "${TOPOMAP_PUBLISH:-127.0.0.1:50051}:50051"
    environment:
      # The server's default image limit, 4096 x 4096 pixels.
      OPENCV_IO_MAX_IMAGE_PIXELS: "16777216"
      TOPOMAP_ALLOW_INSECURE: "${TOPOMAP_ALLOW_INSECURE:-0}"
      # For the health check, which runs in this container.
      TOPOMAP_SERVER: "127.0.0.1:50051"
      TOPOMAP_TLS_SERVER_NAME: "${TOPOMAP_TLS_SERVER_NAME:-server}"
    volumes:
      - topomap-data:/var/lib/topomap
    secrets:
      - topomap_tokens
      - topomap_tls_cert
      - topomap_tls_key
      - topomap_tls_ca
    healthcheck:
      # topomap-console speaks TLS when the certificate secret is set.
      test: ["CMD", "topomap-console", "health"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 20s

  vehicle:
    <<: *image
    depends_on:
      server:
        condition: service_healthy
    environment: *client-env
    secrets: *client-secrets
    volumes:
      - "${TOPOMAP_DEMO_FRAMES:-./demo-frames}:/frames:ro"
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        topomap-console maps create demo || true;
        exec topomap-console ingest /frames --map demo --vehicle demo1 --resume
        --rate "${TOPOMAP_DEMO_RATE:-5}"

  console:
    <<: *image
    profiles: ["tools"]
    depends_on:
      server:
        condition: service_healthy
    environment: *client-env
    secrets: *client-secrets
    entrypoint: ["topomap-console"]
    command: ["maps", "list"]

volumes:
  topomap-data:

secrets:
  topomap_tokens:
    file: "${TOPOMAP_TOKENS_FILE:-./secrets/tokens.txt}"
  topomap_tls_cert:
    file: "${TOPOMAP_TLS_CERT_FILE:-./secrets/tls.crt}"
  topomap_tls_key:
    file: "${TOPOMAP_TLS_KEY_FILE:-./secrets/tls.key}"
  topomap_tls_ca:
    file: "${TOPOMAP_TLS_CA_FILE:-./secrets/tls-ca.crt}"
