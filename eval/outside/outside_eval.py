#!/usr/bin/python3
"""The evaluation from outside: scenes built here, not by eval/scene.

Seabeds, water and trajectories of their own (docs/EVALUATION.md, "Scenes
from outside"), rendered in Python with OpenCV, sent to a real topomapd
through the Python client with the camera model only (CreateMap's
defaults), and scored against the truth beside a plain SIFT + RANSAC
similarity chain over the same JPEG bytes. Nothing here shares code with
eval/scene or the server: the scenes are what a user would bring.

  # one scene
  /usr/bin/python3 eval/outside/outside_eval.py OUT --seabed rocks \\
      --water coastal --traj loop --step 0.2 --seed 1
  # many: lines of "seabed water traj step turn seed", then the table
  /usr/bin/python3 eval/outside/outside_eval.py OUT --scenes FILE

Needs the build's Python package (build/python) and topomapd
(build/server/topomapd by default); python3-opencv and numpy.
"""
import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time

import cv2
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "build", "python"))
import topomap  # noqa: E402

DATA = "/usr/share/doc/opencv-doc/examples/data/"
RES = 0.01  # seabed metres per pixel
W, H, FX = 320, 240, 160.0  # the camera: 1 cm per pixel at ALT
ALT = 1.6  # nominal altitude, metres
SIDE_M = 26.0  # the square seabed's side
FRAME_US = 500000  # timestamps: one frame every 0.5 s

# transmission, veil, noise sigma (grey levels), blur (px), JPEG quality,
# the lamp's fall-off at the corners
WATER = {
    "clear": (0.9, 0.03, 2.0, 0.4, 92, 0.2),
    "coastal": (0.55, 0.22, 4.0, 1.0, 85, 0.45),
    "harbour": (0.35, 0.35, 6.0, 1.5, 80, 0.6),
    "murky": (0.22, 0.45, 8.0, 2.2, 75, 0.7),
}
SEABEDS = ("rocks", "ripples", "mud", "photos")
TRAJECTORIES = ("loop", "wander", "lawn")


def fractal(side, rng, octaves=7, persistence=0.55, base=4):
    """Unit-variance value noise: octaves of upsampled Gaussian grids."""
    out = np.zeros((side, side), np.float32)
    amp = 1.0
    for o in range(octaves):
        n = base * 2 ** o
        g = rng.standard_normal((n + 1, n + 1)).astype(np.float32)
        out += amp * cv2.resize(g, (side, side),
                                interpolation=cv2.INTER_CUBIC)
        amp *= persistence
    return (out - out.mean()) / (out.std() + 1e-9)


def blobs(img, rng, count, rmin, rmax, lo, hi, blur):
    """Pastes `count` soft ellipses of random grey in [lo, hi]."""
    side = img.shape[0]
    layer = np.zeros_like(img)
    mask = np.zeros_like(img)
    for _ in range(count):
        c = (int(rng.uniform(0, side)), int(rng.uniform(0, side)))
        axes = (int(rng.uniform(rmin, rmax)), int(rng.uniform(rmin, rmax)))
        angle = float(rng.uniform(0, 180))
        cv2.ellipse(layer, c, axes, angle, 0, 360, float(rng.uniform(lo, hi)),
                    -1)
        cv2.ellipse(mask, c, axes, angle, 0, 360, 1.0, -1)
    layer = cv2.GaussianBlur(layer, (0, 0), blur)
    mask = cv2.GaussianBlur(mask, (0, 0), blur)
    return img * (1 - mask) + layer


def make_seabed(kind, side, rng):
    """Reflectance in [0, 1], float32, `side` px square at RES."""
    if kind == "rocks":  # a pebble field over silt
        img = 0.45 + 0.06 * fractal(side, rng)
        shade = fractal(side, rng, octaves=4, base=2)
        img = blobs(img, rng, side * side // 900, 4, 22, 0.2, 0.8, 1.5)
        img += 0.03 * fractal(side, rng, octaves=9, base=8) + 0.05 * shade
    elif kind == "ripples":  # sand ripples (15-25 cm), shells, weed
        yy, xx = np.mgrid[0:side, 0:side].astype(np.float32)
        phi = 0.6 * fractal(side, rng, octaves=3, base=2)
        lam = 18.0 + 4.0 * fractal(side, rng, octaves=3, base=2)
        img = 0.5 + 0.07 * np.sin(
            2 * np.pi * (xx * np.cos(phi) + yy * np.sin(phi)) / lam)
        img += 0.02 * fractal(side, rng, octaves=9, base=8)
        img = blobs(img, rng, side * side // 20000, 2, 5, 0.7, 0.9, 0.8)
        weed = (fractal(side, rng, octaves=5, base=3) > 1.2).astype(
            np.float32)
        weed = cv2.GaussianBlur(weed, (0, 0), 6)
        tex = 0.3 + 0.12 * fractal(side, rng, octaves=9, base=16)
        img = img * (1 - weed) + tex * weed
    elif kind == "mud":  # nearly blank silt, debris a few metres apart
        img = 0.5 + 0.015 * fractal(side, rng, octaves=9, base=6)
        img = blobs(img, rng, side * side // 60000, 6, 30, 0.25, 0.75, 2.0)
    elif kind == "photos":  # photographs that eval/scene does not use
        names = ["stuff.jpg", "smarties.png", "pic1.png", "pic3.png",
                 "pic5.png", "Blender_Suzanne1.jpg", "ela_original.jpg",
                 "licenseplate_motion.jpg", "left.jpg", "detect_blob.png",
                 "cards.png", "notes.png"]
        photos = []
        for n in names:
            p = cv2.imread(DATA + n, cv2.IMREAD_GRAYSCALE)
            if p is not None and min(p.shape) >= 200:
                photos.append(p.astype(np.float32) / 255.0)
        img = 0.5 + 0.05 * fractal(side, rng)
        for _ in range(side * side // 40000):
            p = photos[rng.integers(len(photos))]
            s = rng.uniform(0.5, 1.2)
            crop = cv2.resize(p, None, fx=s, fy=s,
                              interpolation=cv2.INTER_AREA)
            h, w = crop.shape
            m = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(0, 360),
                                        1.0)
            m[0, 2] += rng.uniform(0, side) - w / 2
            m[1, 2] += rng.uniform(0, side) - h / 2
            warped = cv2.warpAffine(crop, m, (side, side))
            alpha = cv2.warpAffine(np.ones_like(crop), m, (side, side))
            alpha = cv2.GaussianBlur(cv2.erode(alpha, np.ones((9, 9))),
                                     (0, 0), 4)
            img = img * (1 - alpha) + warped * alpha
    else:
        raise ValueError("unknown seabed " + kind)
    return np.clip(img, 0, 1).astype(np.float32)


def render(bed, pose, altitude, water, k, rng):
    """The JPEG a down-looking camera at `pose` (x, y metres, heading rad;
    x right, y down on the seabed) and `altitude` sees through `water`."""
    t, veil, sigma, blur, quality, fall = WATER[water]
    x, y, th = pose
    s = altitude / FX / RES  # seabed px per image px
    a = np.array([[math.cos(th), -math.sin(th)],
                  [math.sin(th), math.cos(th)]]) * s
    b = np.array([x / RES, y / RES]) - a @ np.array([W / 2, H / 2])
    m = np.hstack([a, b[:, None]]).astype(np.float32)
    img = cv2.warpAffine(bed, m, (W, H),
                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    cx = W / 2 + 15 * math.sin(0.29 * k)  # the lamp wanders
    cy = H / 2 + 10 * math.cos(0.41 * k)
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (W * W / 4 + H * H / 4)
    light = 1.0 - fall * np.clip(r2, 0, 1.5)
    i = 255.0 * (img * light * t + veil) * (ALT / altitude) ** 0.5
    i += rng.standard_normal(i.shape).astype(np.float32) * sigma
    i += (rng.standard_normal(i.shape).astype(np.float32) *
          np.sqrt(np.clip(i, 0, 255)) * 0.15)  # shot noise
    _, jpeg = cv2.imencode(".jpg", np.clip(i, 0, 255).astype(np.uint8),
                           [cv2.IMWRITE_JPEG_QUALITY, quality])
    return jpeg.tobytes()


def trajectory(kind, step_frac, turn_deg, rng):
    """Poses (x, y, heading) in seabed metres and each frame's pass."""
    step = step_frac * W * RES  # a fraction of the footprint's width
    centre = np.array([SIDE_M / 2, SIDE_M / 2])
    lap = []
    if kind == "loop":
        # A rounded rectangle of 40-60 m flown three times, the speed
        # +-30% and the heading crabbing +-8 degrees off the track.
        length = rng.uniform(40, 60)
        aspect = rng.uniform(0.6, 1.0)
        ax = length / (4 * (1 + aspect)) * 1.05
        by = ax * aspect
        u = np.linspace(0, 2 * math.pi, 4000, endpoint=False)
        pts = np.stack([ax * np.sign(np.cos(u)) * np.abs(np.cos(u)) ** 0.5,
                        by * np.sign(np.sin(u)) * np.abs(np.sin(u)) ** 0.5],
                       axis=1) + centre
        seg = np.linalg.norm(np.roll(pts, -1, axis=0) - pts, axis=1)
        cum = np.concatenate([[0], np.cumsum(seg)])
        poses, passes = [], []
        for p in range(3):
            d = 0.0
            while d < cum[-1]:
                j = np.searchsorted(cum, d) % len(pts)
                v = pts[(j + 5) % len(pts)] - pts[j - 5]
                along = d + p * cum[-1]
                crab = math.radians(8) * math.sin(2 * math.pi * along / 13.0)
                poses.append((pts[j][0], pts[j][1],
                              math.atan2(v[1], v[0]) + crab))
                passes.append(p)
                d += step * (1 + 0.3 * math.sin(2 * math.pi * along / 9.0))
        return poses, passes
    if kind == "wander":
        # A smooth random walk of 70 m that crosses itself, turning up to
        # turn_deg a frame, flown twice.
        th = rng.uniform(-math.pi, math.pi)
        omega = 0.0
        p = centre.copy()
        limit = math.radians(turn_deg)
        for _ in range(int(70 / step)):
            omega = 0.8 * omega + rng.normal(0, limit * 0.5)
            to_c = centre - p
            if np.linalg.norm(to_c) > SIDE_M * 0.33:  # steer home
                omega = (math.atan2(to_c[1], to_c[0]) - th + math.pi) % (
                    2 * math.pi) - math.pi
            omega = max(-limit, min(limit, omega))
            th += omega
            p = p + step * np.array([math.cos(th), math.sin(th)])
            lap.append((p[0], p[1], th))
    elif kind == "lawn":
        # Four lanes 2 m apart with half-circle turns, flown twice.
        lanes, lane_len, gap = 4, SIDE_M * 0.6, 2.0
        x0, y0 = SIDE_M * 0.2, SIDE_M * 0.3
        for ln in range(lanes):
            xs = np.arange(0, lane_len, step)
            heading = 0.0 if ln % 2 == 0 else math.pi
            for xv in (xs if ln % 2 == 0 else xs[::-1]):
                lap.append((x0 + xv, y0 + ln * gap, heading))
            if ln + 1 < lanes:
                xe = x0 + (lane_len if ln % 2 == 0 else 0)
                sgn = 1 if ln % 2 == 0 else -1
                n = max(3, int(math.pi * gap / 2 / step))
                for j in range(1, n):
                    a = j / n * math.pi
                    lap.append((xe + sgn * gap / 2 * math.sin(a),
                                y0 + ln * gap + gap / 2 * (1 - math.cos(a)),
                                heading + sgn * a))
    else:
        raise ValueError("unknown trajectory " + kind)
    return lap + lap, [0] * len(lap) + [1] * len(lap)


def between(a, b):
    """b in a's frame."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(a[2]), math.sin(a[2])
    return (c * dx + s * dy, -s * dx + c * dy, b[2] - a[2])


def compose(a, r):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * r[0] - s * r[1], a[1] + s * r[0] + c * r[1],
            a[2] + r[2])


def plain_chain(jpegs):
    """The reference: SIFT, ratio-test matches with the previous frame, a
    RANSAC similarity (8 inliers or more, else no motion), its scale
    change followed as the altitude's."""
    sift = cv2.SIFT_create()
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    pose, mpp = (0.0, 0.0, 0.0), ALT / FX
    out, prev = [pose], None
    for j in jpegs:
        grey = cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_GRAYSCALE)
        kp, d = sift.detectAndCompute(grey, None)
        if prev is not None:
            step = (0.0, 0.0, 0.0)
            pk, pd = prev
            if d is not None and pd is not None and len(kp) >= 8 and \
                    len(pk) >= 8:
                good = [m for m, *rest in matcher.knnMatch(d, pd, k=2)
                        if rest and m.distance < 0.8 * rest[0].distance]
                if len(good) >= 8:
                    src = np.float32([kp[m.queryIdx].pt for m in good])
                    dst = np.float32([pk[m.trainIdx].pt for m in good])
                    a, inl = cv2.estimateAffinePartial2D(
                        src, dst, ransacReprojThreshold=3.0)
                    if a is not None and inl.sum() >= 8:
                        c = a @ np.array([W / 2, H / 2, 1.0])
                        step = ((c[0] - W / 2) * mpp, (c[1] - H / 2) * mpp,
                                math.atan2(a[1, 0], a[0, 0]))
                        mpp *= math.hypot(a[0, 0], a[1, 0])
            pose = compose(pose, step)
            out.append(pose)
        prev = (kp, d)
    return out


def free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_scene(out, seabed, water, traj, step, turn, seed, swell, topomapd):
    rng = np.random.default_rng(seed)
    bed = make_seabed(seabed, int(SIDE_M / RES), rng)
    poses, passes = trajectory(traj, step, turn, rng)
    # The altitude swells; the first frame is at the camera model's, as a
    # user would set it (no altimeter is sent).
    alts = [ALT * (1 + swell * math.sin(2 * math.pi * i / (30.0 + 3 * seed)))
            for i in range(len(poses))]
    jpegs = [render(bed, p, a, water, k, rng)
             for k, (p, a) in enumerate(zip(poses, alts))]
    os.makedirs(out, exist_ok=True)
    db = os.path.join(out, "outside.db")
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(db + suffix):
            os.remove(db + suffix)
    port = free_port()
    server = subprocess.Popen(
        [topomapd, "--db", db, "--listen", "127.0.0.1:%d" % port,
         "--log-level", "warn"],
        stderr=open(os.path.join(out, "topomapd.log"), "w"))
    start = time.time()
    try:
        with topomap.Client("127.0.0.1:%d" % port) as c:
            c.wait_ready(30)
            c.create_map("m", [topomap.camera_sensor(
                "cam", width=W, height=H, fx=FX, metres_per_pixel=RES)])
            results = [ack.raise_for_status() for ack in c.ingest_stream(
                "m", (topomap.make_frame("v", i, image=j,
                                         timestamp_us=i * FRAME_US)
                      for i, j in enumerate(jpegs)))]
            ingest_s = time.time() - start
            lc = c.describe_map("m").loop_closure
            loops = {"optimizations": lc.optimizations,
                     "loops_accepted": lc.loops_accepted,
                     "loops_rejected": lc.loops_rejected}
            graph = c.graph("m", include_trajectories=False)
            places = [(int(p.timestamp_us // FRAME_US), p.pose.x, p.pose.y)
                      for p in graph.places]
            # Localize: new views near the first pass's poses (up to 0.3 m
            # and 0.5 rad off), fresh noise, at the nominal altitude.
            lrng = np.random.default_rng(seed + 1000)
            first = [i for i in range(len(poses)) if passes[i] == 0]
            asked = []
            for i in first[::max(1, len(first) // 25)]:
                p = poses[i]
                q = (p[0] + lrng.uniform(-0.3, 0.3),
                     p[1] + lrng.uniform(-0.3, 0.3),
                     p[2] + lrng.uniform(-0.5, 0.5))
                j = render(bed, q, ALT, water, 10000 + i, lrng)
                try:
                    r = c.localize("m", j)
                    asked.append((q, (r.pose.x, r.pose.y), r.confidence))
                except topomap.NotFound:
                    asked.append((q, None, 0.0))
    finally:
        server.terminate()
        server.wait()

    # The service's world is the first frame's pose: truth in that frame.
    s0 = results[0].corrected_pose
    origin = (s0.x, s0.y, s0.heading)

    def in_service(p):
        return compose(origin, between(poses[0], p))

    npass = max(passes) + 1
    live = [[] for _ in range(npass)]
    mapped = [[] for _ in range(npass)]
    chain_err = [[] for _ in range(npass)]
    revisits = localized = 0
    for i, r in enumerate(results):
        t = in_service(poses[i])
        live[passes[i]].append(math.hypot(r.corrected_pose.x - t[0],
                                          r.corrected_pose.y - t[1]))
        if passes[i] > 0:
            revisits += 1
            localized += r.localized
    for i, x, y in places:
        t = in_service(poses[i])
        mapped[passes[i]].append(math.hypot(x - t[0], y - t[1]))
    for i, p in enumerate(plain_chain(jpegs)):
        t = between(poses[0], poses[i])
        chain_err[passes[i]].append(math.hypot(p[0] - t[0], p[1] - t[1]))
    ok = [math.hypot(s[0] - in_service(q)[0], s[1] - in_service(q)[1])
          for q, s, _ in asked if s is not None]

    def means(v):
        return [float(np.mean(e)) if e else None for e in v]

    summary = {
        "scene": {"seabed": seabed, "water": water, "trajectory": traj,
                  "step_fraction": step, "turn_deg": turn, "seed": seed,
                  "swell": swell},
        "frames": len(results), "ingest_s": ingest_s, "loop_closure": loops,
        "service_error_m": means(live),
        "map_places_error_m": means(mapped),
        "reference_error_m": means(chain_err),
        "revisits_localized": localized / max(1, revisits),
        "odometry_ok": sum(r.odometry_ok for r in results) / len(results),
        "localize_ok": len(ok), "localize_not_found": len(asked) - len(ok),
        "localize_largest_ok_error_m": max(ok, default=0.0),
        "localize_ok_over_half_metre": sum(1 for e in ok if e > 0.5),
    }
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    with open(os.path.join(out, "frames.txt"), "w") as f:
        f.write("# frame pass truth_x truth_y truth_heading x y heading "
                "odometry_ok localized tracking_state keypoints inliers\n")
        for i, r in enumerate(results):
            t = in_service(poses[i])
            p = r.corrected_pose
            f.write("%d %d %.3f %.3f %.3f %.3f %.3f %.3f %d %d %d %d %d\n" % (
                i, passes[i], t[0], t[1], t[2], p.x, p.y, p.heading,
                r.odometry_ok, r.localized, r.tracking_state, r.keypoints,
                r.odometry_inliers))
    return summary


def scene_name(seabed, water, traj, step, turn, seed):
    return "%s_%s_%s_st%g_t%g_s%d" % (seabed, water, traj, step, turn, seed)


def table(rows):
    def f(v):
        return " / ".join("-" if x is None else "%.2f" % x for x in v)
    lines = ["| scene | service, per pass (m) | places at the end (m) | "
             "plain chain (m) | revisits localised | odometry steps | "
             "Localize OK/NF (largest OK, over 0.5 m) |",
             "|---|---|---|---|---|---|---|"]
    for name, s in rows:
        lines.append("| %s | %s | %s | %s | %.0f%% | %.0f%% | %d/%d "
                     "(%.2f, %d) |" % (
                         name, f(s["service_error_m"]),
                         f(s["map_places_error_m"]),
                         f(s["reference_error_m"]),
                         100 * s["revisits_localized"],
                         100 * s["odometry_ok"], s["localize_ok"],
                         s["localize_not_found"],
                         s["localize_largest_ok_error_m"],
                         s["localize_ok_over_half_metre"]))
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", help="folder for the results")
    ap.add_argument("--scenes", help='file of "seabed water traj step turn '
                    'seed" lines; otherwise the one scene below')
    ap.add_argument("--seabed", default="rocks", choices=SEABEDS)
    ap.add_argument("--water", default="coastal", choices=sorted(WATER))
    ap.add_argument("--traj", default="loop", choices=TRAJECTORIES)
    ap.add_argument("--step", type=float, default=0.2,
                    help="frame step, fraction of the footprint's width")
    ap.add_argument("--turn", type=float, default=6.0,
                    help="wander: the largest turn, degrees a frame")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--swell", type=float, default=0.05,
                    help="altitude swell, fraction")
    ap.add_argument("--topomapd",
                    default=os.path.join(REPO, "build", "server", "topomapd"))
    a = ap.parse_args()
    scenes = []
    if a.scenes:
        with open(a.scenes) as f:
            for line in f:
                w = line.split()
                if w and not w[0].startswith("#"):
                    scenes.append((w[0], w[1], w[2], float(w[3]),
                                   float(w[4]), int(w[5])))
    else:
        scenes.append((a.seabed, a.water, a.traj, a.step, a.turn, a.seed))
    rows = []
    for sc in scenes:
        name = scene_name(*sc)
        path = os.path.join(a.out, name, "summary.json")
        if os.path.exists(path):  # resume an interrupted run
            with open(path) as f:
                rows.append((name, json.load(f)))
            continue
        rows.append((name, run_scene(os.path.join(a.out, name), *sc,
                                     a.swell, a.topomapd)))
        print(name, json.dumps(rows[-1][1]["service_error_m"]), flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
