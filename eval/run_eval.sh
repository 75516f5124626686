#!/usr/bin/env bash
# Regenerates docs/EVALUATION.md's numbers and figures: builds topomapd and
# topomap_eval, starts the server on a temporary database, runs the
# experiments through it over gRPC, and plots them into docs/eval/.
#
#   eval/run_eval.sh                          # every experiment, full size
#   eval/run_eval.sh --experiments loop       # one (loop robustness fusion cost quality nodes survey generalise falseloop area)
#   eval/run_eval.sh --experiments generalise --size small  # the scene family, a few minutes
#   eval/run_eval.sh --size small             # the CI configuration
#
# Any other topomap_eval flag (--level, --width) is passed through.
# Environment: BUILD_DIR (default build), RESULTS (default eval-results).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build}"
results="${RESULTS:-$root/eval-results}"

if [[ ! -f "$build/CMakeCache.txt" ]]; then
  "$root/scripts/install-deps.sh"
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo
fi
cmake --build "$build" -j2 --target topomapd topomap topomap_eval

tmp="$(mktemp -d)"
port=$(( 20000 + RANDOM % 20000 ))
"$build/server/topomapd" --db "$tmp/eval.db" --listen "127.0.0.1:$port" \
    --log-level warn >"$tmp/topomapd.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null; wait "$server" 2>/dev/null; rm -rf "$tmp"' EXIT
for _ in $(seq 50); do
  "$build/client/topomap" --server "127.0.0.1:$port" health >/dev/null 2>&1 && break
  sleep 0.2
done

echo "topomapd on 127.0.0.1:$port ($(nproc) cores); results in $results"
"$build/eval/topomap_eval" --server "127.0.0.1:$port" --out "$results" "$@"
/usr/bin/python3 "$root/eval/plot_results.py" "$results" "$root/docs/eval" \
    | tee "$results/tables.md"
