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

  # --- profile `cluster` (issue 18, docs/SCALING.md): PostgreSQL, three
  # topomapd replicas sharing it (--replica-id) and nginx as the gRPC front
  # door, hashing on the `topomap-map` metadata every map-scoped call
  # carries:
  #
  #   docker-compose -f docker/docker-compose.yml --profile cluster up -d \
  #     postgres replica-1 replica-2 replica-3 nginx
  #   TOPOMAP_SERVER=127.0.0.1:50061 topomap maps list   (on the host)
  #
  # The replicas take tokens and TLS from the same secrets as `server`
  # (nginx passes the authorization metadata through; TLS ends at nginx's
  # upstream connection, so with TLS on, front nginx with its own
  # certificate). PostgreSQL's password: TOPOMAP_PG_PASSWORD.
  postgres:
    image: postgres:15-bookworm
    profiles: ["cluster"]
    restart: unless-stopped
    environment:
      POSTGRES_USER: topomap
      POSTGRES_DB: topomap
      POSTGRES_PASSWORD: "${TOPOMAP_PG_PASSWORD:-topomap}"
    volumes:
      - topomap-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "topomap", "-d", "topomap"]
      interval: 5s
      timeout: 5s
      retries: 10

  replica-1: &replica
    <<: *image
    profiles: ["cluster"]
    restart: unless-stopped
    depends_on:
      postgres:
        condition: service_healthy
    environment: &replica-env
      OPENCV_IO_MAX_IMAGE_PIXELS: "16777216"
      TOPOMAP_ALLOW_INSECURE: "${TOPOMAP_ALLOW_INSECURE:-0}"
      TOPOMAP_SERVER: "127.0.0.1:50051"
      TOPOMAP_TLS_SERVER_NAME: "${TOPOMAP_TLS_SERVER_NAME:-server}"
      TOPOMAP_DB: "postgresql://topomap:${TOPOMAP_PG_PASSWORD:-topomap}@postgres:5432/topomap"
    command: ["--replica-id", "replica-1",
              "--lease-ttl-seconds", "${TOPOMAP_LEASE_TTL:-10}"]
    secrets:
      - topomap_tokens
      - topomap_tls_cert
      - topomap_tls_key
      - topomap_tls_ca
    healthcheck:
      test: ["CMD", "topomap-console", "health"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 20s

  replica-2:
    <<: *replica
    command: ["--replica-id", "replica-2",
              "--lease-ttl-seconds", "${TOPOMAP_LEASE_TTL:-10}"]

  replica-3:
    <<: *replica
    command: ["--replica-id", "replica-3",
              "--lease-ttl-seconds", "${TOPOMAP_LEASE_TTL:-10}"]

  nginx:
    <<: *image
    profiles: ["cluster"]
    restart: unless-stopped
    depends_on:
      replica-1:
        condition: service_healthy
      replica-2:
        condition: service_healthy
      replica-3:
        condition: service_healthy
    ports:
      - "${TOPOMAP_CLUSTER_PUBLISH:-127.0.0.1:50061}:8080"
    environment:
      TOPOMAP_REPLICAS: "replica-1:50051 replica-2:50051 replica-3:50051"
      TOPOMAP_NGINX_LISTEN: "0.0.0.0:8080"
      # The health check asks a replica through nginx itself.
      TOPOMAP_SERVER: "127.0.0.1:8080"
      TOPOMAP_TOKEN: "${TOPOMAP_TOKEN:-}"
    entrypoint: ["nginx-entrypoint"]
    command: []
    healthcheck:
      test: ["CMD", "topomap-console", "health"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 10s

volumes:
  topomap-data:
  topomap-pg:

secrets:
  topomap_tokens:
    file: "${TOPOMAP_TOKENS_FILE:-./secrets/tokens.txt}"
  topomap_tls_cert:
    file: "${TOPOMAP_TLS_CERT_FILE:-./secrets/tls.crt}"
  topomap_tls_key:
    file: "${TOPOMAP_TLS_KEY_FILE:-./secrets/tls.key}"
  topomap_tls_ca:
    file: "${TOPOMAP_TLS_CA_FILE:-./secrets/tls-ca.crt}"
