#!/bin/sh
# Starts topomapd in the container: the database in the data volume, and
# tokens / TLS only when their (compose) secrets are present and non-empty,
# so the same image runs open on a laptop and locked down in deployment.
set -eu
secrets=/run/secrets
set -- --listen 0.0.0.0:50051 --db /var/lib/topomap/topomap.db "$@"
if [ -s "$secrets/topomap_tokens" ]; then
  set -- "$@" --tokens "$secrets/topomap_tokens"
fi
if [ -s "$secrets/topomap_tls_cert" ] && [ -s "$secrets/topomap_tls_key" ]; then
  set -- "$@" --tls-cert "$secrets/topomap_tls_cert" \
              --tls-key "$secrets/topomap_tls_key"
fi
exec topomapd "$@"
