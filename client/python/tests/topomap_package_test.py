#!/usr/bin/python3
"""The topomap Python package against a real topomapd started here.

    PYTHONPATH=BUILD/python topomap_package_test.py TOPOMAPD SOURCE_DIR DATA_DIR

The package is imported the documented offline way: from the tree that
generate_stubs.py wrote (CMake's build/python) on PYTHONPATH. One test also
installs it with `pip install --no-build-isolation --no-index` into a
folder of its own. SOURCE_DIR is the repository's root; DATA_DIR holds
opencv-doc's photographs.
"""
import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import cv2
import grpc

import topomap
from grpc_health.v1 import health_pb2

TOPOMAPD, SOURCE_DIR, DATA_DIR = sys.argv[1:4]
MPP = 0.005      # metres per pixel of the camera
STEP_PX = 12     # 6 cm between frames
FRAMES = 16


class Server:
    """A topomapd on 127.0.0.1 and a free port, with its own database."""

    def __init__(self, tmp, name, *flags):
        self.log_path = os.path.join(tmp, name + ".log")
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(
                [TOPOMAPD, "--listen", "127.0.0.1:0", "--db",
                 os.path.join(tmp, name + ".db"), "--drain-seconds", "1"] +
                list(flags), stderr=log, stdout=log)
        self.port = None
        for _ in range(600):
            with open(self.log_path) as f:
                m = re.search(r"\(port (\d+)\)", f.read())
            if m:
                self.port = int(m.group(1))
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        self.stop()
        with open(self.log_path) as f:
            raise RuntimeError("topomapd did not start:\n" + f.read())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(timeout=30)


class PackageTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="topomap-pkg-")
        cls.server = Server(cls.tmp, "plain")
        cls.target = "127.0.0.1:%d" % cls.server.port
        cls.photo_path = os.path.join(DATA_DIR, "graf1.png")
        photo = cv2.imread(cls.photo_path, cv2.IMREAD_GRAYSCALE)
        assert photo is not None and photo.shape[1] >= 320 + FRAMES * STEP_PX
        cls.photo = photo

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def client(self):
        c = topomap.Client(self.target)
        self.addCleanup(c.close)
        return c

    def view(self, x_px, y_px=100, w=320, h=240):
        """A w x h frame whose top-left is photo pixel (x, y), as JPEG."""
        ok, jpeg = cv2.imencode(".jpg",
                                self.photo[y_px:y_px + h, x_px:x_px + w])
        self.assertTrue(ok)
        return jpeg.tobytes()

    def test_imported_from_the_generated_tree(self):
        tree = os.environ["PYTHONPATH"].split(os.pathsep)[0]
        self.assertTrue(topomap.__file__.startswith(os.path.abspath(tree)),
                        topomap.__file__)
        # The health stubs sit next to grpcio without shadowing it.
        self.assertTrue(health_pb2.__file__.startswith(os.path.abspath(tree)))
        self.assertTrue(hasattr(grpc, "insecure_channel"))
        self.assertNotIn(os.path.abspath(tree), grpc.__file__)
        self.assertEqual(
            health_pb2.DESCRIPTOR.services_by_name["Health"].full_name,
            "grpc.health.v1.Health")

    def test_pip_installs_it_offline(self):
        # A copy of the repository's client/python and proto/, so that the
        # in-tree build leaves nothing in the sources.
        repo = os.path.join(self.tmp, "repo")
        shutil.copytree(os.path.join(SOURCE_DIR, "client", "python"),
                        os.path.join(repo, "client", "python"),
                        ignore=shutil.ignore_patterns(
                            "build", "*.egg-info", "__pycache__"))
        shutil.copytree(os.path.join(SOURCE_DIR, "proto"),
                        os.path.join(repo, "proto"))
        target = os.path.join(self.tmp, "site")
        subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet",
             "--no-build-isolation", "--no-index", "--no-deps",
             "--disable-pip-version-check", "--root-user-action=ignore",
             "--target", target,
             os.path.join(repo, "client", "python")], check=True)
        env = dict(os.environ, PYTHONPATH=target)
        out = subprocess.run(
            [sys.executable, "-c",
             "import topomap, grpc_health.v1.health_pb2_grpc as h;"
             "c = topomap.Client(%r); print(topomap.__file__);"
             "print(c.health()); print(c.list_maps() is not None)" %
             self.target], env=env, check=True, capture_output=True,
            text=True, cwd=self.tmp).stdout.split()
        self.assertEqual(out, [os.path.join(target, "topomap", "__init__.py"),
                               "SERVING", "True"])

    def test_create_ingest_localize_plan_graph(self):
        c = self.client()
        self.assertEqual(c.health(), "SERVING")
        created = c.create_map("py", [topomap.camera_sensor(
            "cam", metres_per_pixel=MPP)])
        self.assertEqual(created.map_id, "py")
        self.assertEqual(created.sensors[0].spec.camera.width, 320)
        self.assertIn("py", c.list_maps())

        # Two frames by unary calls, the rest on a stream with acks.
        for i in range(2):
            r = c.ingest("py", "py1", i, image=self.view(i * STEP_PX))
            self.assertEqual(r.sequence, i)
            self.assertTrue(r.placed)
        frames = [topomap.make_frame("py1", i, image=self.view(i * STEP_PX))
                  for i in range(2, FRAMES)]
        # A frame of another size than the camera model is refused, with
        # the rule in the message; the stream goes on.
        frames.insert(3, topomap.make_frame("py1", 100,
                                            image=self.view(0, 0, 640, 480)))
        acks = list(c.ingest_stream("py", iter(frames)))
        self.assertEqual([a.sequence for a in acks],
                         [f.sequence for f in frames])
        bad = acks[3]
        self.assertFalse(bad.ok)
        self.assertEqual(bad.code, grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("image is 640x480 but the camera is 320x240",
                      bad.message)
        with self.assertRaises(topomap.InvalidArgument) as raised:
            bad.raise_for_status()
        self.assertEqual(raised.exception.code,
                         grpc.StatusCode.INVALID_ARGUMENT)
        good = [a for a in acks if a.ok]
        self.assertEqual(len(good), FRAMES - 2)
        self.assertTrue(all(a.result.placed for a in good))

        desc = c.describe_map("py")
        self.assertEqual(desc.frames, FRAMES)
        self.assertGreaterEqual(desc.places, 2)
        travel = (FRAMES - 1) * STEP_PX * MPP
        self.assertAlmostEqual(desc.vehicles[0].pose.x, travel, delta=0.05)

        # A view between mapped frames localises where it was cut.
        loc = c.localize("py", self.view(66, 104))
        self.assertAlmostEqual(loc.pose.x, 66 * MPP, delta=0.05)
        self.assertAlmostEqual(loc.pose.y, 4 * MPP, delta=0.05)
        self.assertGreater(loc.supporting_matches, 5)
        self.assertGreater(loc.nearest_place_id, 0)

        plan = c.plan("py", 1, "py1", algorithm="dijkstra")
        self.assertEqual(list(plan.place_ids)[0], 1)
        self.assertEqual(plan.algorithm, topomap.pb.PLAN_ALGORITHM_DIJKSTRA)
        self.assertGreater(plan.cost, 0.0)
        by_position = c.plan("py", (0.0, 0.0), (travel, 0.0))
        self.assertEqual(list(by_position.place_ids), list(plan.place_ids))
        by_image = c.plan("py", self.view(0), self.view((FRAMES - 1) *
                                                        STEP_PX))
        self.assertEqual(list(by_image.place_ids), list(plan.place_ids))

        g = c.graph("py", page_size=10)
        self.assertEqual(len(g.places), desc.places)
        self.assertEqual(len(g.nodes), desc.nodes)
        self.assertEqual(len(g.vehicles), 1)
        self.assertEqual(len(g.vehicles[0].trajectory), FRAMES)

        with open(os.path.join(self.tmp, "py-backup.db"), "wb") as out:
            size = c.download_backup("py", out)
        self.assertGreater(size, 0)
        with open(os.path.join(self.tmp, "py-backup.db"), "rb") as f:
            self.assertEqual(f.read(16), b"SQLite format 3\x00")

    def test_ingest_and_localize_descriptors(self):
        import numpy as np
        c = self.client()
        c.create_map("pydesc", [
            topomap.camera_sensor("cam", metres_per_pixel=MPP),
            topomap.descriptor_sensor("sonar", 8, trust=0.5)])
        sift = cv2.SIFT_create(nfeatures=500)

        def features(x_px, y_px=100):
            crop = self.photo[y_px:y_px + 240, x_px:x_px + 320]
            kps, desc = sift.detectAndCompute(crop, None)
            pts = np.array([k.pt for k in kps], dtype=np.float32)
            return pts, np.clip(np.rint(desc), 0, 255).astype(np.uint8)

        # SIFT computed here, sent as uint8 descriptors with keypoints: the
        # server's odometry follows them as it would the images.
        for i in range(8):
            pts, desc = features(i * STEP_PX)
            r = c.ingest("pydesc", "d1", i, descriptors=desc, keypoints=pts)
            self.assertTrue(r.placed)
            self.assertEqual(r.keypoints, len(pts))
            if i > 0:
                self.assertTrue(r.odometry_ok)
        d = c.describe_map("pydesc")
        self.assertAlmostEqual(d.vehicles[0].pose.x, 7 * STEP_PX * MPP,
                               delta=0.03)
        pts, desc = features(30, 104)
        loc = c.localize("pydesc", descriptors=desc, keypoints=pts)
        self.assertAlmostEqual(loc.pose.x, 30 * MPP, delta=0.05)
        self.assertAlmostEqual(loc.pose.y, 4 * MPP, delta=0.05)

        # float32 descriptors of the other sensor, beside the camera's.
        rng = np.random.default_rng(7)
        pts, desc = features(8 * STEP_PX)
        r = c.ingest_frame("pydesc", topomap.make_frame(
            "d1", 8, descriptors=desc, keypoints=pts, observations=[
                topomap.observation("sonar", descriptors=rng.normal(
                    size=(40, 8)).astype(np.float32))]))
        self.assertTrue(r.placed)
        # (IngestResult.keypoints counts only descriptors with keypoints.)
        sonar = [s for s in c.describe_map("pydesc").sensors
                 if s.spec.sensor_id == "sonar"][0]
        self.assertGreater(sonar.nodes, 0)
        with self.assertRaises(ValueError):
            topomap.pack_descriptors(desc, keypoints=pts[:3])

    def test_errors_carry_the_status_and_message(self):
        c = self.client()
        with self.assertRaises(topomap.NotFound) as e:
            c.describe_map("no-such-map")
        self.assertEqual(e.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn("no-such-map", e.exception.message)
        self.assertEqual(e.exception.method, "DescribeMap")
        self.assertIsInstance(e.exception, topomap.TopomapError)
        c.create_map("dup")
        with self.assertRaises(topomap.AlreadyExists):
            c.create_map("dup")
        with self.assertRaises(topomap.InvalidArgument) as e:
            c.create_map("bad", [topomap.camera_sensor(width=0)])
        self.assertIn("width", e.exception.message)
        # On a stream an unknown map is the frame's error, in its ack.
        [ack] = c.ingest_stream("no-such-map",
                                [topomap.make_frame("v", 0,
                                                    image=self.view(0))])
        self.assertEqual(ack.code, grpc.StatusCode.NOT_FOUND)
        with self.assertRaises(topomap.NotFound):
            ack.raise_for_status()
        with self.assertRaises(topomap.Unavailable):
            with topomap.Client("127.0.0.1:1", timeout=2) as dead:
                dead.list_maps()

    def test_watch_sees_committed_frames_and_cancels(self):
        c = self.client()
        c.create_map("watched")
        changes, errors = queue.Queue(), []
        watch = c.watch("watched")

        def follow():
            try:
                for change in watch:
                    changes.put(change)
            except Exception as e:  # reported below
                errors.append(e)
        t = threading.Thread(target=follow)
        t.start()
        # The watch may register after the first frames: send until one
        # of them is seen.
        seen = None
        for i in range(10):
            c.ingest("watched", "w1", i, image=self.view(i * STEP_PX))
            try:
                seen = changes.get(timeout=3)
                break
            except queue.Empty:
                pass
        watch.cancel()
        t.join(timeout=30)
        self.assertFalse(t.is_alive())
        self.assertEqual(errors, [])
        self.assertIsNotNone(seen)
        self.assertEqual(seen.map_id, "watched")
        self.assertEqual(seen.vehicle_id, "w1")
        self.assertTrue(seen.placed)
        self.assertGreater(len(seen.nodes_added), 0)

    def test_example_script(self):
        env = dict(os.environ)
        out = subprocess.run(
            [sys.executable,
             os.path.join(SOURCE_DIR, "client", "python", "examples",
                          "survey.py"),
             "--server", self.target, "--map", "example", self.photo_path],
            env=env, check=True, capture_output=True, text=True).stdout
        self.assertIn("health SERVING", out)
        m = re.search(r"map example: (\d+) nodes, (\d+) places, 20 frames",
                      out)
        self.assertIsNotNone(m, out)
        self.assertGreater(int(m.group(1)), 0)
        m = re.search(r"localised frame 10 at x ([-\d.]+) m y ([-\d.]+) m",
                      out)
        self.assertIsNotNone(m, out)
        self.assertAlmostEqual(float(m.group(1)), 10 * 6 * MPP, delta=0.05)
        self.assertRegex(out, r"graph: \d+ places, \d+ edges, \d+ nodes, "
                              r"1 vehicles")


def openssl(*args, cwd):
    subprocess.run(["openssl"] + list(args), cwd=cwd, check=True,
                   capture_output=True)


class TokensAndTlsTest(unittest.TestCase):
    """Tokens and mutual TLS, as the README's openssl commands set them up."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="topomap-pkg-tls-")
        d = cls.tmp
        openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                "-subj", "/CN=topomap CA", "-keyout", "ca.key", "-out",
                "ca.pem", cwd=d)
        with open(os.path.join(d, "server.ext"), "w") as f:
            f.write("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
        for name, ext in (("server", ["-extfile", "server.ext"]),
                          ("client", [])):
            openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj",
                    "/CN=" + ("localhost" if name == "server" else "py"),
                    "-keyout", name + ".key", "-out", name + ".csr", cwd=d)
            openssl("x509", "-req", "-in", name + ".csr", "-CA", "ca.pem",
                    "-CAkey", "ca.key", "-CAcreateserial", "-days", "2",
                    *ext, "-out", name + ".pem", cwd=d)
        cls.write_token, cls.read_token = "w" * 32, "r" * 32
        with open(os.path.join(d, "tokens.txt"), "w") as f:
            f.write("%s write\n%s read\n" % (cls.write_token, cls.read_token))
        cls.server = Server(
            d, "tls", "--tokens", os.path.join(d, "tokens.txt"),
            "--tls-cert", os.path.join(d, "server.pem"),
            "--tls-key", os.path.join(d, "server.key"),
            "--tls-client-ca", os.path.join(d, "ca.pem"))
        cls.target = "localhost:%d" % cls.server.port

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def client(self, token=None, cert=True, **kw):
        d = self.tmp
        if cert:
            kw.update(tls_cert=os.path.join(d, "client.pem"),
                      tls_key=os.path.join(d, "client.key"))
        c = topomap.Client(self.target, token=token,
                           tls_ca=os.path.join(d, "ca.pem"), timeout=10, **kw)
        self.addCleanup(c.close)
        return c

    def test_write_token_writes_and_read_token_reads(self):
        self.client(self.write_token).create_map("secure")
        reader = self.client(self.read_token)
        self.assertIn("secure", reader.list_maps())
        with self.assertRaises(topomap.PermissionDenied) as e:
            reader.delete_map("secure")
        self.assertEqual(e.exception.code, grpc.StatusCode.PERMISSION_DENIED)
        self.assertIn("read", e.exception.message)

    def test_no_token_is_unauthenticated_but_health_needs_none(self):
        c = self.client()
        self.assertEqual(c.health(), "SERVING")
        with self.assertRaises(topomap.Unauthenticated) as e:
            c.list_maps()
        self.assertIn("authorization", e.exception.message)

    def test_server_name_and_client_certificate(self):
        # 127.0.0.1 is in the certificate too; "localhost" verified instead.
        d = self.tmp
        with open(os.path.join(d, "ca.pem"), "rb") as f:
            ca = f.read()
        with topomap.Client("127.0.0.1:%d" % self.server.port,
                            token=self.read_token, tls_server_name="localhost",
                            tls_ca=ca,
                            tls_cert=os.path.join(d, "client.pem"),
                            tls_key=os.path.join(d, "client.key")) as c:
            self.assertIsInstance(c.list_maps(), list)
        with self.assertRaises(topomap.Unavailable):
            self.client(self.read_token, cert=False).list_maps()
        with self.assertRaises(ValueError):
            topomap.Client(self.target, tls_cert="client.pem")


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1])
