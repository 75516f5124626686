#!/usr/bin/env bash
# The deployment pieces outside a container (issue 17 item 5):
#  * `cmake --install` puts topomapd and topomap in PREFIX/bin, and both
#    answer --version with the project's version, and the Python package
#    in PREFIX/lib/python3.N/dist-packages, from where it imports;
#  * docker/topomapd-entrypoint.sh refuses the container's 0.0.0.0 without
#    tokens, starts with TOPOMAP_ALLOW_INSECURE=1 or with a tokens secret;
#  * docker/topomap-console.sh (the compose health check, vehicle and
#    console) speaks TLS when the certificate secret is set, verifying the
#    name `server` on 127.0.0.1, and the demo vehicle's committed frames
#    ingest through it.
#   deployment_test.sh BUILD_DIR VERSION
set -euo pipefail
build_dir="$1"
version="$2"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(mktemp -d)"
server=""
trap '[[ -n "$server" ]] && kill "$server" 2>/dev/null; rm -rf "$work"' EXIT
fail() { echo "FAIL: $*"; [[ -f "$work/server.log" ]] && cat "$work/server.log"; exit 1; }
free_port() {
  /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'
}

# --- cmake --install and --version -------------------------------------
cmake --install "$build_dir" --prefix "$work/prefix" >/dev/null
for b in topomapd topomap; do
  [[ -x "$work/prefix/bin/$b" ]] || fail "cmake --install did not install bin/$b"
  got="$("$work/prefix/bin/$b" --version)"
  [[ "$got" == "$b $version" ]] || fail "$b --version printed '$got', want '$b $version'"
done
# The Python package beside them, importable by Debian's python3 from there.
py_dir="$(echo "$work"/prefix/lib/python3.*/dist-packages)"
[[ -f "$py_dir/topomap/__init__.py" ]] || fail "cmake --install did not install the Python package"
PYTHONPATH="$py_dir" /usr/bin/python3 -c 'import topomap, grpc_health.v1.health_pb2_grpc; topomap.Client' \
  || fail "the installed Python package does not import"
topomapd="$work/prefix/bin/topomapd"
topomap="$work/prefix/bin/topomap"

secrets="$work/secrets"
mkdir -p "$secrets"
: >"$secrets/topomap_tokens"; : >"$secrets/topomap_tls_cert"; : >"$secrets/topomap_tls_key"
export TOPOMAP_SECRETS_DIR="$secrets" TOPOMAPD_BIN="$topomapd" TOPOMAP_BIN="$topomap"
export TOPOMAP_DB="$work/topomap.db"

start() {  # starts the entrypoint on a new port; waits for its log line
  port=$(free_port)
  TOPOMAP_LISTEN="0.0.0.0:$port" "$root/docker/topomapd-entrypoint.sh" \
    --drain-seconds 1 >"$work/server.log" 2>&1 &
  server=$!
  for _ in $(seq 100); do
    grep -q "listening on" "$work/server.log" && return 0
    kill -0 "$server" 2>/dev/null || fail "the entrypoint exited"
    sleep 0.1
  done
  fail "topomapd did not start"
}
stop() { kill "$server"; wait "$server" || true; server=""; }

# --- the entrypoint refuses 0.0.0.0 without tokens ----------------------
set +e
TOPOMAP_LISTEN="0.0.0.0:$(free_port)" "$root/docker/topomapd-entrypoint.sh" >"$work/refused.log" 2>&1
code=$?
set -e
[[ $code -eq 2 ]] || fail "entrypoint without tokens exited $code, want 2"
grep -q -- "--allow-insecure" "$work/refused.log" || fail "refusal does not name --allow-insecure: $(cat "$work/refused.log")"

# --- open on purpose: plaintext health check -----------------------------
TOPOMAP_ALLOW_INSECURE=1 start
[[ "$(TOPOMAP_SERVER=127.0.0.1:$port "$root/docker/topomap-console.sh" health)" == SERVING ]] \
  || fail "plaintext health check not SERVING"
stop

# --- tokens and TLS (a self-signed certificate naming `server`) ---------
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj "/CN=server" \
  -addext "subjectAltName=DNS:server" \
  -keyout "$secrets/topomap_tls_key" -out "$secrets/topomap_tls_cert" 2>/dev/null
token=0123456789abcdef0123456789abcdef
echo "$token write" >"$secrets/topomap_tokens"
start
grep -q "tokens required, TLS" "$work/server.log" || fail "not serving tokens and TLS"
export TOPOMAP_SERVER="127.0.0.1:$port"
set +e
"$topomap" health >/dev/null 2>&1
plain=$?
"$root/docker/topomap-console.sh" health >/dev/null 2>&1
unnamed=$?
set -e
[[ $plain -ne 0 ]] || fail "a plaintext health check passed against a TLS server"
[[ $unnamed -ne 0 ]] || fail "TLS without the certificate's name verified 127.0.0.1"
export TOPOMAP_TLS_SERVER_NAME=server
[[ "$("$root/docker/topomap-console.sh" health)" == SERVING ]] || fail "TLS health check not SERVING"

# The demo vehicle's command, with its committed frames.
export TOPOMAP_TOKEN="$token"
"$root/docker/topomap-console.sh" maps create demo >/dev/null
n=$(ls "$root"/docker/demo-frames/*.jpg | wc -l)
[[ $n -ge 8 ]] || fail "docker/demo-frames has $n frames"
out="$("$root/docker/topomap-console.sh" ingest "$root/docker/demo-frames" --map demo --vehicle demo1 --resume --quiet)"
echo "$out"
[[ "$out" == "ingested $n frames"* ]] || fail "the demo vehicle did not ingest its $n frames"
stop
echo "deployment: install, --version, entrypoint and TLS health check (ok)"
