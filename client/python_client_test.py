#!/usr/bin/python3
"""The topomap API from Python: stubs generated from proto/ with protoc and
Debian's grpc_python_plugin, driven against a real topomapd: create a map,
ingest frames, localise, plan, read the graph.

    python_client_test.py TOPOMAPD PROTO_DIR OPENCV_DATA_DIR
"""
import importlib
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import unittest

import cv2

TOPOMAPD, PROTO_DIR, DATA_DIR = sys.argv[1:4]
MPP = 0.005      # metres per pixel of the camera
STEP_PX = 12     # 6 cm between frames
FRAMES = 16


def generate_stubs(out):
    subprocess.run(
        ["protoc", "--proto_path=" + PROTO_DIR, "--python_out=" + out,
         "--grpc_out=" + out,
         "--plugin=protoc-gen-grpc=" + shutil.which("grpc_python_plugin"),
         "topomap/v1/topomap.proto"], check=True)
    sys.path.insert(0, out)
    return (importlib.import_module("topomap.v1.topomap_pb2"),
            importlib.import_module("topomap.v1.topomap_pb2_grpc"))


class PythonClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="topomap-py-")
        cls.pb, cls.rpc = generate_stubs(cls.tmp)
        log_path = os.path.join(cls.tmp, "topomapd.log")
        with open(log_path, "w") as log:
            cls.server = subprocess.Popen(
                [TOPOMAPD, "--listen", "127.0.0.1:0", "--db",
                 os.path.join(cls.tmp, "topomap.db"), "--drain-seconds", "1"],
                stderr=log, stdout=log)
        port = None
        for _ in range(600):
            with open(log_path) as f:
                m = re.search(r"\(port (\d+)\)", f.read())
            if m:
                port = int(m.group(1))
                break
            if cls.server.poll() is not None:
                break
            time.sleep(0.05)
        if port is None:
            raise RuntimeError("topomapd did not start")
        import grpc
        cls.channel = grpc.insecure_channel("127.0.0.1:%d" % port)
        grpc.channel_ready_future(cls.channel).result(timeout=30)
        photo = cv2.imread(os.path.join(DATA_DIR, "graf1.png"),
                           cv2.IMREAD_GRAYSCALE)
        assert photo is not None and photo.shape[1] >= 320 + FRAMES * STEP_PX
        cls.photo = photo

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        cls.server.send_signal(signal.SIGTERM)
        cls.server.wait(timeout=30)
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def view(self, x_px, y_px=100):
        """A 320 x 240 camera frame whose top-left is photo pixel (x, y)."""
        ok, jpeg = cv2.imencode(
            ".jpg", self.photo[y_px:y_px + 240, x_px:x_px + 320])
        self.assertTrue(ok)
        return jpeg.tobytes()

    def test_create_ingest_localize_plan_graph(self):
        pb, rpc = self.pb, self.rpc
        maps = rpc.MapServiceStub(self.channel)
        mapping = rpc.MappingServiceStub(self.channel)
        nav = rpc.NavigationServiceStub(self.channel)
        inspect = rpc.InspectionServiceStub(self.channel)
        cam = pb.SensorSpec(
            sensor_id="cam", kind=pb.SENSOR_KIND_CAMERA,
            descriptor_dimension=128,
            camera=pb.CameraModel(width=320, height=240, fx=320, fy=320,
                                  cx=160, cy=120, metres_per_pixel=MPP))
        created = maps.CreateMap(
            pb.CreateMapRequest(map_id="py", sensors=[cam]), timeout=30)
        self.assertEqual(created.map.map_id, "py")
        self.assertIn("py", maps.ListMaps(pb.ListMapsRequest(),
                                          timeout=30).map_ids)

        for i in range(FRAMES):
            frame = pb.Frame(vehicle_id="py1", sequence=i, observations=[
                pb.Observation(sensor_id="cam", image=self.view(i * STEP_PX))])
            r = mapping.IngestFrame(
                pb.IngestFrameRequest(map_id="py", frame=frame), timeout=60)
            self.assertEqual(r.result.sequence, i)
            self.assertTrue(r.result.placed)
        desc = maps.DescribeMap(pb.DescribeMapRequest(map_id="py"), timeout=30)
        self.assertEqual(desc.frames, FRAMES)
        self.assertGreaterEqual(desc.places, 2)
        # The first frame is the map's origin; the odometry follows the
        # crop's travel along +x.
        travel = (FRAMES - 1) * STEP_PX * MPP
        self.assertAlmostEqual(desc.vehicles[0].pose.x, travel, delta=0.05)

        # A view between mapped frames localises where it was cut.
        loc = nav.Localize(pb.LocalizeRequest(map_id="py", observations=[
            pb.Observation(sensor_id="cam", image=self.view(66, 104))]),
            timeout=30)
        self.assertAlmostEqual(loc.pose.x, 66 * MPP, delta=0.05)
        self.assertAlmostEqual(loc.pose.y, 4 * MPP, delta=0.05)
        self.assertGreater(loc.supporting_matches, 5)

        plan = nav.PlanPath(pb.PlanPathRequest(
            map_id="py", algorithm=pb.PLAN_ALGORITHM_DIJKSTRA,
            **{"from": pb.PathEndpoint(place_id=1)},
            to=pb.PathEndpoint(place_id=desc.places)), timeout=30)
        self.assertEqual(list(plan.place_ids)[0], 1)
        self.assertEqual(list(plan.place_ids)[-1], desc.places)
        self.assertGreater(plan.cost, 0.0)

        pages = list(inspect.GetMapGraph(pb.GetMapGraphRequest(
            map_id="py", page_size=10, include_trajectories=True),
            timeout=30))
        self.assertTrue(pages[-1].last)
        self.assertEqual(sum(len(p.places) for p in pages), desc.places)
        self.assertEqual(sum(len(p.nodes) for p in pages), desc.nodes)
        tracks = [v for p in pages for v in p.vehicles]
        self.assertEqual(len(tracks), 1)
        self.assertEqual(len(tracks[0].trajectory), FRAMES)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1])
