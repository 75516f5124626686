#!/usr/bin/env bash
# The README's demo line as a test: a real topomapd on a free loopback port
# with a temporary database, scripts/demo.sh against it, and the PNG it
# names opened and checked.
#   demo_test.sh TOPOMAPD BUILD_DIR
set -euo pipefail
topomapd="$1"
build_dir="$2"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$(mktemp -d)"
trap 'kill "$server" 2>/dev/null || true; rm -rf "$work"' EXIT

port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$topomapd" --listen "127.0.0.1:$port" --db "$work/demo.db" --drain-seconds 1 \
  >"$work/server.log" 2>&1 &
server=$!
export TOPOMAP_SERVER="127.0.0.1:$port"
for _ in $(seq 50); do
  "$build_dir/client/topomap" health >/dev/null 2>&1 && break
  sleep 0.2
done

BUILD_DIR="$build_dir" "$root/scripts/demo.sh" "$work/out" | tee "$work/demo.log"

png=$(sed -n 's/^demo: the map is drawn in //p' "$work/demo.log")
/usr/bin/python3 - "$png" <<'PY'
import sys
import cv2
import numpy as np
img = cv2.imread(sys.argv[1])
assert img is not None, "demo PNG missing or unreadable"
assert min(img.shape[:2]) >= 200, img.shape
colours = len(np.unique(img.reshape(-1, 3), axis=0))
assert colours > 8, "demo PNG looks blank (%d colours)" % colours
print("demo PNG %s: %dx%d, %d colours" % (sys.argv[1], img.shape[1], img.shape[0], colours))
PY
grep -q "placed" "$work/demo.log"
grep -q "^path of" "$work/demo.log"
echo "1 passed, 0 failed"
