#!/usr/bin/python3
"""A survey from Python: create a map, stream a vehicle's frames with
per-frame acks, localise one frame, plan a path to the vehicle, read the
graph.

    PYTHONPATH=build/python /usr/bin/python3 client/python/examples/survey.py \
        --server 127.0.0.1:50051 --map reef FRAMES

FRAMES is a folder of 320 x 240 JPEG/PNG frames (sorted by name), or one
larger photograph from which 20 frames, 6 px apart, are cut (OpenCV needed:
python3-opencv), as the README's console session does.
"""
import argparse
import os
import sys

import topomap


def load_frames(path):
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path)
                       if n.lower().endswith((".jpg", ".jpeg", ".png")))
        frames = []
        for n in names:
            with open(os.path.join(path, n), "rb") as f:
                frames.append(f.read())
        return frames
    import cv2
    photo = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if photo is None:
        sys.exit("cannot read %s" % path)
    frames = []
    for i in range(20):
        ok, jpeg = cv2.imencode(".jpg", photo[100:340, i * 6:i * 6 + 320])
        frames.append(jpeg.tobytes())
    return frames


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("frames")
    p.add_argument("--server", default=os.environ.get(
        "TOPOMAP_SERVER", topomap.DEFAULT_TARGET))
    p.add_argument("--token", default=os.environ.get("TOPOMAP_TOKEN"))
    p.add_argument("--tls-ca", help="PEM CA of the server's certificate")
    p.add_argument("--map", default="reef")
    p.add_argument("--vehicle", default="auv-1")
    args = p.parse_args()
    frames = load_frames(args.frames)

    with topomap.Client(args.server, token=args.token,
                        tls_ca=args.tls_ca) as c:
        print("health", c.health())
        try:
            c.create_map(args.map, [topomap.camera_sensor("cam")])
        except topomap.AlreadyExists:
            pass  # ingest into the existing map; sequences must continue
        start = c.describe_map(args.map).frames
        acks = c.ingest_stream(args.map, (
            topomap.make_frame(args.vehicle, start + i, image=jpeg)
            for i, jpeg in enumerate(frames)))
        places = 0
        for ack in acks:
            r = ack.raise_for_status()  # a refused frame raises here
            places += r.place_id != 0
        d = c.describe_map(args.map)
        print("map %s: %d nodes, %d places, %d frames (+%d places)" %
              (d.map_id, d.nodes, d.places, d.frames, places))
        loc = c.localize(args.map, frames[len(frames) // 2])
        print("localised frame %d at x %.3f m y %.3f m, confidence %.2f, "
              "map sigma %.3f m, nearest place %d" %
              (len(frames) // 2, loc.pose.x, loc.pose.y, loc.confidence,
               loc.map_position_sigma_m, loc.nearest_place_id))
        path = c.plan(args.map, 1, args.vehicle)
        print("path of %d places, %.3f m" % (len(path.place_ids), path.cost))
        g = c.graph(args.map)
        print("graph: %d places, %d edges, %d nodes, %d vehicles" %
              (len(g.places), len(g.edges), len(g.nodes), len(g.vehicles)))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except topomap.TopomapError as e:
        sys.exit("error: %s" % e)
