#!/usr/bin/python3
"""Writes the `frames/` folder of the README's console session, so that the
session can be replayed exactly (tests/readme_session_test.sh does).

  make_readme_frames.py OUT_DIR [--frames N]

OUT_DIR/NNN.jpg: N (20) windows of 320 x 240 cut from opencv-doc's
aero1.jpg (640 x 480), 6 px apart along x from its left edge, on the rows
120-359, as JPEG at OpenCV's default quality (95). Deterministic: the same
bytes on every run with the same Debian packages."""
import argparse
import os

import cv2

PHOTO = "/usr/share/doc/opencv-doc/examples/data/aero1.jpg"
WIDTH, HEIGHT, STEP, TOP = 320, 240, 6, 120


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("out")
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    photo = cv2.imread(PHOTO)
    if photo is None:
        raise SystemExit("cannot read " + PHOTO + " (Debian's opencv-doc)")
    if (args.frames - 1) * STEP + WIDTH > photo.shape[1]:
        raise SystemExit(f"{args.frames} frames do not fit the photograph")
    os.makedirs(args.out, exist_ok=True)
    for i in range(args.frames):
        x = i * STEP
        window = photo[TOP:TOP + HEIGHT, x:x + WIDTH]
        cv2.imwrite(os.path.join(args.out, f"{i:03d}.jpg"), window)


if __name__ == "__main__":
    main()
