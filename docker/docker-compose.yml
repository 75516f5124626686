# topomapd with its SQLite database in a named volume, a demo vehicle that
# ingests a sample sequence, and an interactive console.
#
#   docker-compose -f docker/docker-compose.yml up -d server
#   docker-compose -f docker/docker-compose.yml run --rm console maps list
#   TOPOMAP_DEMO_FRAMES=/path/to/jpegs docker-compose -f docker/docker-compose.yml up vehicle
#
# Auth and TLS are optional: put a tokens file and/or a certificate and key
# in docker/secrets/ (empty files, the default, mean "off"), or point
# TOPOMAP_TOKENS_FILE / TOPOMAP_TLS_CERT_FILE / TOPOMAP_TLS_KEY_FILE at them.
# With tokens on, give the vehicle and console TOPOMAP_TOKEN.
version: "3.8"

x-image: &image
  image: topomap:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile

services:
  server:
    <<: *image
    restart: unless-stopped
    ports:
      - "50051:50051"
    environment:
      # The server's default image limit, 4096 x 4096 pixels.
      OPENCV_IO_MAX_IMAGE_PIXELS: "16777216"
      TOPOMAP_SERVER: "127.0.0.1:50051"
    volumes:
      - topomap-data:/var/lib/topomap
    secrets:
      - topomap_tokens
      - topomap_tls_cert
      - topomap_tls_key
    healthcheck:
      test: ["CMD", "topomap", "health"]
      interval: 15s
      timeout: 5s
      retries: 3
      start_period: 20s

  vehicle:
    <<: *image
    depends_on:
      server:
        condition: service_healthy
    environment:
      TOPOMAP_SERVER: "server:50051"
      TOPOMAP_TOKEN: "${TOPOMAP_TOKEN:-}"
    volumes:
      - "${TOPOMAP_DEMO_FRAMES:-./demo-frames}:/frames:ro"
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        topomap maps create demo || true;
        exec topomap ingest /frames --map demo --vehicle demo1 --resume
        --rate "${TOPOMAP_DEMO_RATE:-5}"

  console:
    <<: *image
    profiles: ["tools"]
    depends_on:
      server:
        condition: service_healthy
    environment:
      TOPOMAP_SERVER: "server:50051"
      TOPOMAP_TOKEN: "${TOPOMAP_TOKEN:-}"
    entrypoint: ["topomap"]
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
