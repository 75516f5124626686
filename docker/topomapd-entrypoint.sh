#!/bin/sh
# Starts topomapd in the container: the database in the data volume, and
# tokens / TLS only when their (compose) secrets are present and non-empty.
# The container listens on 0.0.0.0, so topomapd refuses to start without a
# tokens file (issue 17) unless TOPOMAP_ALLOW_INSECURE=1 says that an open
# server is meant (a laptop, a closed network).
#
# Environment (for tests outside a container): TOPOMAP_SECRETS_DIR
# (/run/secrets), TOPOMAP_LISTEN (0.0.0.0:50051), TOPOMAP_DB
# (/var/lib/topomap/topomap.db), TOPOMAPD_BIN (topomapd).
set -eu
secrets="${TOPOMAP_SECRETS_DIR:-/run/secrets}"
set -- --listen "${TOPOMAP_LISTEN:-0.0.0.0:50051}" \
       --db "${TOPOMAP_DB:-/var/lib/topomap/topomap.db}" "$@"
if [ -s "$secrets/topomap_tokens" ]; then
  set -- "$@" --tokens "$secrets/topomap_tokens"
fi
if [ -s "$secrets/topomap_tls_cert" ] && [ -s "$secrets/topomap_tls_key" ]; then
  set -- "$@" --tls-cert "$secrets/topomap_tls_cert" \
              --tls-key "$secrets/topomap_tls_key"
fi
if [ "${TOPOMAP_ALLOW_INSECURE:-0}" = "1" ]; then
  set -- "$@" --allow-insecure
fi
exec "${TOPOMAPD_BIN:-topomapd}" "$@"
