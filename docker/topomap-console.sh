#!/bin/sh
# `topomap` with the TLS settings of the deployment, for the containers that
# talk to the server (the health check, the demo vehicle, the console):
# when the compose secrets hold a certificate the connection uses TLS,
# trusting topomap_tls_ca if it is non-empty, else the server's certificate
# itself (a self-signed one). TOPOMAP_TLS_SERVER_NAME (compose: `server`)
# is the name that certificate carries, so that the health check on
# 127.0.0.1 verifies the same name as the other containers. Without a
# certificate the connection is plaintext, as before.
#
#   topomap-console [topomap arguments]     e.g. topomap-console health
set -eu
secrets="${TOPOMAP_SECRETS_DIR:-/run/secrets}"
if [ -s "$secrets/topomap_tls_ca" ]; then
  export TOPOMAP_TLS_CA="$secrets/topomap_tls_ca"
elif [ -s "$secrets/topomap_tls_cert" ]; then
  export TOPOMAP_TLS_CA="$secrets/topomap_tls_cert"
else
  unset TOPOMAP_TLS_CA TOPOMAP_TLS_SERVER_NAME
fi
if [ -n "${TOPOMAP_TLS_SERVER_NAME:-}" ]; then
  export TOPOMAP_TLS_SERVER_NAME
else
  unset TOPOMAP_TLS_SERVER_NAME
fi
exec "${TOPOMAP_BIN:-topomap}" "$@"
