#!/usr/bin/python3
"""Writes two vehicles' down-looking camera frames over a scene composed from
the photographs in Debian's opencv-doc package, for scripts/demo.sh.

  make_demo_frames.py OUT_DIR [--frames N]

OUT_DIR/auv-a/NNN.jpg flies west to east across the scene; OUT_DIR/auv-b
starts where the two paths cross and flies south. Frames are 320 x 240 grey
JPEGs, 6 px apart (3 cm at the console's default 5 mm per pixel)."""
import argparse
import os

import cv2
import numpy as np

DATA = "/usr/share/doc/opencv-doc/examples/data"
PHOTOS = ["aero1.jpg", "baboon.jpg", "fruits.jpg", "building.jpg",
          "home.jpg", "messi5.jpg", "starry_night.jpg", "lena.jpg"]


def scene():
    tiles = []
    for name in PHOTOS:
        img = cv2.imread(os.path.join(DATA, name), cv2.IMREAD_GRAYSCALE)
        if img is not None:
            tiles.append(cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA))
    if len(tiles) < 4:
        raise SystemExit("need opencv-doc's photographs in " + DATA)
    rows = [np.hstack(tiles[0:2]), np.hstack(tiles[2:4])]
    return np.vstack(rows)  # 1280 x 960


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    world = scene()
    step = 6
    paths = {
        "auv-a": [(100 + step * i, 360) for i in range(args.frames)],
        "auv-b": [(100 + step * args.frames // 2, 360 + step * i)
                  for i in range(args.frames)],
    }
    for vehicle, path in paths.items():
        folder = os.path.join(args.out, vehicle)
        os.makedirs(folder, exist_ok=True)
        for i, (x, y) in enumerate(path):
            frame = world[y:y + 240, x:x + 320]
            cv2.imwrite(os.path.join(folder, "%03d.jpg" % i), frame,
                        [cv2.IMWRITE_JPEG_QUALITY, 92])
    print("wrote %d frames per vehicle to %s" % (args.frames, args.out))


if __name__ == "__main__":
    main()
