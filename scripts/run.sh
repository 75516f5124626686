#!/usr/bin/env bash
# Installs what is missing, builds the server and the console, and starts
# topomapd with an embedded SQLite database. The README's first command.
#
#   scripts/run.sh [extra topomapd flags, e.g. --tokens tokens.txt]
#
# Environment: BUILD_DIR (default: build), TOPOMAP_DATA_DIR (default:
# ~/.local/share/topomap), TOPOMAP_LISTEN (default: 127.0.0.1:50051; any
# other than loopback needs --tokens FILE or --allow-insecure).
#
# The console is built beside the server; the script prints the line that
# puts `topomap` on PATH in another terminal (it cannot change the PATH of
# the shell that started it). `cmake --install BUILD_DIR --prefix ~/.local`
# installs both binaries for good.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${BUILD_DIR:-$root/build}"
data_dir="${TOPOMAP_DATA_DIR:-${HOME:-/root}/.local/share/topomap}"
listen="${TOPOMAP_LISTEN:-127.0.0.1:50051}"

"$root/scripts/install-deps.sh"
cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
targets=(--target topomapd)
if grep -q 'add_subdirectory(client)' "$root/CMakeLists.txt"; then
  targets+=(--target topomap)
fi
cmake --build "$build_dir" -j "$(nproc)" "${targets[@]}"

mkdir -p "$data_dir"
echo "topomapd: listening on $listen; maps are stored in $data_dir/topomap.db"
if [[ -x "$build_dir/client/topomap" ]]; then
  if [[ "$(command -v topomap || true)" == "$build_dir/client/topomap" ]]; then
    echo "topomap: the console is on PATH ($build_dir/client/topomap)"
  else
    echo "topomap: put the console on PATH in another terminal with"
    echo "  export PATH=\"$build_dir/client:\$PATH\""
  fi
fi
exec "$build_dir/server/topomapd" --listen "$listen" --db "$data_dir/topomap.db" "$@"
