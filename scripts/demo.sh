#!/usr/bin/env bash
# A newcomer's demo against a running topomapd (start it with scripts/run.sh):
# makes two vehicles' frames from opencv-doc's photographs, ingests both into
# one shared map, localises a frame, plans a path from one vehicle to the
# other and renders the map.
#
#   scripts/demo.sh [OUT_DIR]      (default: ./topomap-demo)
#
# Environment: TOPOMAP_SERVER (default 127.0.0.1:50051), BUILD_DIR.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${BUILD_DIR:-$root/build}"
out="${1:-$PWD/topomap-demo}"
topomap="$build_dir/client/topomap"
[[ -x "$topomap" ]] || cmake --build "$build_dir" --target topomap
map="demo-$(date +%s)"

/usr/bin/python3 "$root/scripts/make_demo_frames.py" "$out/frames"
"$topomap" health
"$topomap" maps create "$map"
"$topomap" ingest "$out/frames/auv-a" --map "$map" --vehicle auv-a --quiet
"$topomap" ingest "$out/frames/auv-b" --map "$map" --vehicle auv-b --quiet
"$topomap" maps info "$map"
"$topomap" localize "$out/frames/auv-a/010.jpg" --map "$map"
"$topomap" path --map "$map" --from vehicle:auv-a --to vehicle:auv-b
"$topomap" render --map "$map" --png "$out/$map.png" --svg "$out/$map.svg" \
  --from vehicle:auv-a --to vehicle:auv-b
echo "demo: the map is drawn in $out/$map.png"
