#!/bin/sh
# nginx of the compose profile `cluster` (docker/docker-compose.yml): the
# gRPC front door of the topomapd replicas, from the same template as
# tests/cluster_test.cc (docker/nginx-cluster.conf.in), in the foreground.
#
# Environment: TOPOMAP_REPLICAS (space-separated HOST:PORT, default the
# three replicas of the compose file), TOPOMAP_NGINX_LISTEN (0.0.0.0:8080),
# TOPOMAP_NGINX_PREFIX (/tmp/nginx: config, pid file, logs, temp folders),
# TOPOMAP_NGINX_TEMPLATE (/etc/topomap/nginx-cluster.conf.in).
set -eu
prefix="${TOPOMAP_NGINX_PREFIX:-/tmp/nginx}"
template="${TOPOMAP_NGINX_TEMPLATE:-/etc/topomap/nginx-cluster.conf.in}"
mkdir -p "$prefix"
servers=""
for r in ${TOPOMAP_REPLICAS:-replica-1:50051 replica-2:50051 replica-3:50051}; do
  servers="${servers}    server $r max_fails=1 fail_timeout=2s;\\n"
done
sed -e "s|@PREFIX@|$prefix|g" \
    -e "s|@LISTEN@|${TOPOMAP_NGINX_LISTEN:-0.0.0.0:8080}|g" \
    -e "s|@SERVERS@|$servers|" "$template" > "$prefix/nginx.conf"
if grep -q @ "$prefix/nginx.conf"; then
  echo "nginx-entrypoint: a placeholder of $template is left" >&2
  exit 1
fi
exec nginx -p "$prefix" -c "$prefix/nginx.conf" -e "$prefix/error.log" \
     -g 'daemon off;'
