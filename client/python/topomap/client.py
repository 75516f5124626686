"""A thin typed wrapper over the topomap.v1 stubs: `Client`.

Every method is one rpc (a stream for ingest_stream, graph and watch),
takes plain Python values or the generated messages, returns the response
message (topomap.v1.topomap_pb2) and raises a `TopomapError` subclass on
failure (errors.py). The wire API, its units and its errors are documented
field by field in proto/topomap/v1/topomap.proto.

Threading: a Client may be used from several threads at once (grpc
channels and stubs are thread-safe); a Watch or an ingest_stream iterator
belongs to the thread iterating it.
"""
import dataclasses
import os
from typing import (Any, Iterable, Iterator, List, Optional, Sequence, Tuple,
                    Union)

import grpc

from grpc_health.v1 import health_pb2, health_pb2_grpc
from topomap.errors import TopomapError, from_rpc_error, make_error, status_code
from topomap.v1 import topomap_pb2 as pb
from topomap.v1 import topomap_pb2_grpc as rpc

# A PEM file's path, or its bytes.
Pem = Union[str, os.PathLike, bytes]
# A path endpoint: a place id, an (x, y) position in metres, a vehicle id,
# an encoded image seen there (VisualGoal with the camera sensor), or the
# message itself.
Endpoint = Union[int, Tuple[float, float], str, bytes, pb.PathEndpoint]

DEFAULT_TARGET = "127.0.0.1:50051"
# Metadata key of the map id on every map-scoped call (see Client._md).
MAP_METADATA_KEY = "topomap-map"


def camera_sensor(sensor_id: str = "cam", *, width: int = 320,
                  height: int = 240, fx: Optional[float] = None,
                  fy: Optional[float] = None, cx: Optional[float] = None,
                  cy: Optional[float] = None, metres_per_pixel: float = 0.005,
                  altitude_m: float = 0.0, trust: float = 1.0,
                  distortion: Sequence[float] = ()) -> pb.SensorSpec:
    """A down-looking camera's SensorSpec (defaults: the console's).

    Unset fx/fy are the width, cx/cy the image centre. Frames sent for it
    must be width x height pixels: the server refuses other sizes
    (INVALID_ARGUMENT "image is WxH but the camera is WxH").
    """
    fx = float(width) if fx is None else fx
    return pb.SensorSpec(
        sensor_id=sensor_id, kind=pb.SENSOR_KIND_CAMERA,
        descriptor_dimension=128, trust=trust,
        camera=pb.CameraModel(
            width=width, height=height, fx=fx, fy=fx if fy is None else fy,
            cx=width / 2.0 if cx is None else cx,
            cy=height / 2.0 if cy is None else cy,
            distortion=list(distortion), altitude_m=altitude_m,
            metres_per_pixel=metres_per_pixel))


def descriptor_sensor(sensor_id: str, dimension: int, *,
                      trust: float = 1.0) -> pb.SensorSpec:
    """A SensorSpec for ready-made descriptors of `dimension` values."""
    return pb.SensorSpec(sensor_id=sensor_id, kind=pb.SENSOR_KIND_DESCRIPTORS,
                         descriptor_dimension=dimension, trust=trust)


def pack_descriptors(values: Any, keypoints: Any = None
                     ) -> pb.PackedDescriptors:
    """PackedDescriptors from an N x D array (numpy or nested lists).

    uint8 arrays are sent as ENCODING_UINT8 (lossless for SIFT), anything
    else as float32. `keypoints`: None or N x 2 pixel coordinates.
    """
    import numpy as np  # python3-numpy; only needed for descriptors

    a = np.asarray(values)
    if a.ndim != 2:
        raise ValueError("descriptors must be N x D, got shape %s" %
                         (a.shape,))
    if a.dtype == np.uint8:
        encoding, data = pb.PackedDescriptors.ENCODING_UINT8, a.tobytes()
    else:
        encoding = pb.PackedDescriptors.ENCODING_FLOAT32
        data = np.ascontiguousarray(a, dtype="<f4").tobytes()
    packed = pb.PackedDescriptors(encoding=encoding, dimension=a.shape[1],
                                  data=data)
    if keypoints is not None:
        k = np.ascontiguousarray(keypoints, dtype="<f4")
        if k.shape != (a.shape[0], 2):
            raise ValueError("keypoints must be %d x 2, got shape %s" %
                             (a.shape[0], k.shape))
        packed.keypoints = k.tobytes()
    return packed


def observation(sensor_id: str = "cam", *, image: Optional[bytes] = None,
                descriptors: Any = None, keypoints: Any = None,
                altitude_m: Optional[float] = None) -> pb.Observation:
    """One sensor's Observation: an encoded JPEG/PNG `image`, or
    `descriptors` (a PackedDescriptors or an array for pack_descriptors)."""
    if (image is None) == (descriptors is None):
        raise ValueError("give exactly one of image and descriptors")
    o = pb.Observation(sensor_id=sensor_id)
    if image is not None:
        o.image = bytes(image)
    elif isinstance(descriptors, pb.PackedDescriptors):
        o.descriptors.CopyFrom(descriptors)
    else:
        o.descriptors.CopyFrom(pack_descriptors(descriptors, keypoints))
    if altitude_m is not None:
        o.altitude_m = altitude_m
    return o


def make_frame(vehicle_id: str, sequence: int, *,
               image: Optional[bytes] = None, descriptors: Any = None,
               keypoints: Any = None, sensor_id: str = "cam",
               observations: Sequence[pb.Observation] = (),
               timestamp_us: int = 0, run: int = 0,
               pose_prior: Optional[Tuple[float, float, float]] = None,
               altitude_m: Optional[float] = None) -> pb.Frame:
    """A Frame of one vehicle: one observation from image or descriptors
    (of `sensor_id`), and/or `observations` already made."""
    f = pb.Frame(vehicle_id=vehicle_id, sequence=sequence,
                 timestamp_us=timestamp_us, run=run,
                 observations=list(observations))
    if image is not None or descriptors is not None:
        f.observations.append(observation(
            sensor_id, image=image, descriptors=descriptors,
            keypoints=keypoints, altitude_m=altitude_m))
    if pose_prior is not None:
        x, y, heading = pose_prior
        f.pose_prior.CopyFrom(pb.Pose2d(x=x, y=y, heading=heading))
    return f


def endpoint(value: Endpoint, sensor_id: str = "cam") -> pb.PathEndpoint:
    """A PathEndpoint from a place id (int), a position (x, y), a vehicle id
    (str) or an encoded image seen there (bytes)."""
    if isinstance(value, pb.PathEndpoint):
        return value
    if isinstance(value, bool):
        raise TypeError("a path endpoint cannot be a bool")
    if isinstance(value, int):
        return pb.PathEndpoint(place_id=value)
    if isinstance(value, str):
        return pb.PathEndpoint(vehicle_id=value)
    if isinstance(value, (bytes, bytearray)):
        return pb.PathEndpoint(visual=pb.VisualGoal(
            observations=[observation(sensor_id, image=bytes(value))]))
    x, y = value
    return pb.PathEndpoint(position=pb.Point2d(x=x, y=y))


@dataclasses.dataclass
class Ack:
    """The server's answer to one frame of an ingest stream."""
    sequence: int
    code: grpc.StatusCode
    message: str
    result: pb.IngestResult

    @property
    def ok(self) -> bool:
        return self.code == grpc.StatusCode.OK

    def raise_for_status(self) -> pb.IngestResult:
        """The result, or the frame's error as a TopomapError."""
        if not self.ok:
            raise make_error(self.code, self.message, "IngestStream")
        return self.result


@dataclasses.dataclass
class MapGraph:
    """A whole map as GetMapGraph sends it, its pages joined."""
    places: List[pb.PlaceMsg] = dataclasses.field(default_factory=list)
    edges: List[pb.PlaceEdgeMsg] = dataclasses.field(default_factory=list)
    nodes: List[pb.GcsNodeMsg] = dataclasses.field(default_factory=list)
    vehicles: List[pb.VehicleTrack] = dataclasses.field(default_factory=list)


class Watch:
    """The changes of a map as they are committed (WatchMap): iterate it for
    MapChange messages; cancel() (or leaving a `with` block) ends it, and
    the iteration then stops without an error."""

    def __init__(self, call: Any) -> None:
        self._call = call
        self._cancelled = False

    def __iter__(self) -> Iterator[pb.MapChange]:
        try:
            for change in self._call:
                yield change
        except grpc.RpcError as e:
            if self._cancelled and e.code() == grpc.StatusCode.CANCELLED:
                return
            raise from_rpc_error(e, "WatchMap") from None

    def cancel(self) -> None:
        self._cancelled = True
        self._call.cancel()

    def __enter__(self) -> "Watch":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.cancel()


def _read_pem(value: Optional[Pem]) -> Optional[bytes]:
    if value is None or isinstance(value, bytes):
        return value
    with open(value, "rb") as f:
        return f.read()


class Client:
    """A connection to one topomapd.

    Args:
      target: HOST:PORT of the server.
      token: sent as `authorization: Bearer <token>` on every call (needed
        when the server runs with --tokens).
      tls: use TLS (implied by any tls_* argument); without tls_ca the
        system's roots verify the server.
      tls_ca: PEM CA (path or bytes) that signed the server's certificate.
      tls_cert, tls_key: PEM client certificate and key, for a server with
        --tls-client-ca (mutual TLS); give both or neither.
      tls_server_name: the name to verify in the server's certificate when
        it differs from target's host.
      timeout: seconds each unary call may take (streams: none unless
        given to the method).
      max_message_bytes: largest message sent or received.
    """

    def __init__(self, target: str = DEFAULT_TARGET, *,
                 token: Optional[str] = None, tls: bool = False,
                 tls_ca: Optional[Pem] = None, tls_cert: Optional[Pem] = None,
                 tls_key: Optional[Pem] = None,
                 tls_server_name: Optional[str] = None,
                 timeout: float = 30.0,
                 max_message_bytes: int = 64 * 1024 * 1024) -> None:
        if (tls_cert is None) != (tls_key is None):
            raise ValueError("give tls_cert and tls_key together")
        options: List[Tuple[str, Any]] = [
            ("grpc.max_send_message_length", max_message_bytes),
            ("grpc.max_receive_message_length", max_message_bytes)]
        if tls or tls_ca is not None or tls_cert is not None or tls_server_name:
            creds = grpc.ssl_channel_credentials(
                root_certificates=_read_pem(tls_ca),
                private_key=_read_pem(tls_key),
                certificate_chain=_read_pem(tls_cert))
            if tls_server_name:
                options.append(("grpc.ssl_target_name_override",
                                tls_server_name))
            self._channel = grpc.secure_channel(target, creds, options)
        else:
            self._channel = grpc.insecure_channel(target, options)
        self._metadata: Tuple[Tuple[str, str], ...] = (
            (("authorization", "Bearer " + token),) if token else ())
        self._timeout = timeout
        self.maps = rpc.MapServiceStub(self._channel)
        self.mapping = rpc.MappingServiceStub(self._channel)
        self.navigation = rpc.NavigationServiceStub(self._channel)
        self.inspection = rpc.InspectionServiceStub(self._channel)
        self.backup = rpc.BackupServiceStub(self._channel)
        self.health_stub = health_pb2_grpc.HealthStub(self._channel)

    # -- lifecycle --

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def wait_ready(self, timeout: float = 10.0) -> None:
        """Blocks until the channel is connected; Unavailable after
        `timeout` seconds."""
        try:
            grpc.channel_ready_future(self._channel).result(timeout=timeout)
        except grpc.FutureTimeoutError:
            raise make_error(grpc.StatusCode.UNAVAILABLE,
                             "not connected after %g s" % timeout) from None

    def _md(self, map_id: str) -> Tuple[Tuple[str, str], ...]:
        """The call's metadata: the token and, on a map-scoped call, the
        map's id as `topomap-map`, which a front door of several replicas
        routes on (nginx's `hash $http_topomap_map consistent`,
        docs/SCALING.md)."""
        return self._metadata + ((MAP_METADATA_KEY, map_id),) if map_id \
            else self._metadata

    def _unary(self, method: Any, request: Any, name: str,
               timeout: Optional[float] = None) -> Any:
        map_id = getattr(request, "map_id", "")
        try:
            return method(request, metadata=self._md(map_id),
                          timeout=self._timeout if timeout is None
                          else timeout)
        except grpc.RpcError as e:
            raise from_rpc_error(e, name) from None

    # -- health --

    def health(self, service: str = "") -> str:
        """The server's (or one service's) status: "SERVING",
        "NOT_SERVING", ...; needs no token."""
        r = self._unary(self.health_stub.Check,
                        health_pb2.HealthCheckRequest(service=service),
                        "Check")
        return health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)

    # -- maps --

    def create_map(self, map_id: str,
                   sensors: Optional[Sequence[pb.SensorSpec]] = None,
                   options: Optional[pb.MapOptions] = None
                   ) -> pb.MapDescription:
        """Creates a map; `sensors` defaults to one camera_sensor()."""
        req = pb.CreateMapRequest(
            map_id=map_id,
            sensors=list(sensors) if sensors is not None else [camera_sensor()])
        if options is not None:
            req.options.CopyFrom(options)
        return self._unary(self.maps.CreateMap, req, "CreateMap").map

    def list_maps(self) -> List[str]:
        return list(self._unary(self.maps.ListMaps, pb.ListMapsRequest(),
                                "ListMaps").map_ids)

    def describe_map(self, map_id: str) -> pb.MapDescription:
        return self._unary(self.maps.DescribeMap,
                           pb.DescribeMapRequest(map_id=map_id), "DescribeMap")

    def delete_map(self, map_id: str) -> None:
        self._unary(self.maps.DeleteMap, pb.DeleteMapRequest(map_id=map_id),
                    "DeleteMap")

    def add_sensor(self, map_id: str, sensor: pb.SensorSpec) -> None:
        self._unary(self.maps.AddSensor,
                    pb.AddSensorRequest(map_id=map_id, sensor=sensor),
                    "AddSensor")

    # -- ingest --

    def ingest_frame(self, map_id: str, frame: pb.Frame) -> pb.IngestResult:
        """One frame (unary); answered once it is durably committed."""
        return self._unary(
            self.mapping.IngestFrame,
            pb.IngestFrameRequest(map_id=map_id, frame=frame),
            "IngestFrame").result

    def ingest(self, map_id: str, vehicle_id: str, sequence: int,
               **frame_args: Any) -> pb.IngestResult:
        """ingest_frame of make_frame(vehicle_id, sequence, **frame_args),
        e.g. ingest("reef", "auv-1", 0, image=jpeg_bytes)."""
        return self.ingest_frame(map_id,
                                 make_frame(vehicle_id, sequence, **frame_args))

    def ingest_stream(self, map_id: str, frames: Iterable[pb.Frame],
                      timeout: Optional[float] = None) -> Iterator[Ack]:
        """Streams `frames` (IngestStream) and yields one Ack per frame, in
        the order sent, as the server commits them. A frame the server
        refuses gets an Ack with its code and message and the stream goes
        on; a failure of the stream itself (auth, shutdown, timeout) raises
        a TopomapError. `frames` is read on gRPC's thread as the stream
        has room."""
        requests = (pb.IngestFrameRequest(map_id=map_id, frame=f)
                    for f in frames)
        call = self.mapping.IngestStream(requests,
                                         metadata=self._md(map_id),
                                         timeout=timeout)
        try:
            for a in call:
                yield Ack(a.sequence, status_code(a.code), a.message, a.result)
        except grpc.RpcError as e:
            raise from_rpc_error(e, "IngestStream") from None
        finally:
            call.cancel()  # a no-op once the stream ended

    # -- navigation --

    def localize(self, map_id: str, image: Optional[bytes] = None, *,
                 descriptors: Any = None, keypoints: Any = None,
                 sensor_id: str = "cam",
                 observations: Sequence[pb.Observation] = (),
                 heading_prior: Optional[float] = None
                 ) -> pb.LocalizeResponse:
        """Where on the map an image (or descriptors, or observations) was
        taken. NotFound when nothing matches confidently, or where the map
        is not placed well enough (the message says which)."""
        obs = list(observations)
        if image is not None or descriptors is not None:
            obs.append(observation(sensor_id, image=image,
                                   descriptors=descriptors,
                                   keypoints=keypoints))
        req = pb.LocalizeRequest(map_id=map_id, observations=obs)
        if heading_prior is not None:
            req.heading_prior = heading_prior
        return self._unary(self.navigation.Localize, req, "Localize")

    def plan(self, map_id: str, start: Endpoint, goal: Endpoint, *,
             algorithm: str = "astar", max_expansions: int = 0,
             sensor_id: str = "cam") -> pb.PlanPathResponse:
        """The cheapest path over the place graph from `start` to `goal`
        (each a place id, an (x, y) position, a vehicle id or an image;
        see endpoint()); algorithm "astar" or "dijkstra"."""
        algorithms = {"astar": pb.PLAN_ALGORITHM_ASTAR,
                      "dijkstra": pb.PLAN_ALGORITHM_DIJKSTRA}
        if algorithm not in algorithms:
            raise ValueError("algorithm must be astar or dijkstra, not %r" %
                             algorithm)
        req = pb.PlanPathRequest(map_id=map_id,
                                 to=endpoint(goal, sensor_id),
                                 algorithm=algorithms[algorithm],
                                 max_expansions=max_expansions)
        getattr(req, "from").CopyFrom(endpoint(start, sensor_id))
        return self._unary(self.navigation.PlanPath, req, "PlanPath")

    # -- inspection --

    def graph(self, map_id: str, *, include_trajectories: bool = True,
              page_size: int = 0, timeout: Optional[float] = None
              ) -> MapGraph:
        """The whole map (GetMapGraph's pages joined), from one consistent
        view."""
        g = MapGraph()
        try:
            for page in self.inspection.GetMapGraph(
                    pb.GetMapGraphRequest(
                        map_id=map_id, page_size=page_size,
                        include_trajectories=include_trajectories),
                    metadata=self._md(map_id),
                    timeout=self._timeout if timeout is None else timeout):
                g.places.extend(page.places)
                g.edges.extend(page.edges)
                g.nodes.extend(page.nodes)
                g.vehicles.extend(page.vehicles)
        except grpc.RpcError as e:
            raise from_rpc_error(e, "GetMapGraph") from None
        return g

    def watch(self, map_id: str, *, resync_on_gap: bool = False) -> Watch:
        """The map's changes as they are committed, until cancelled."""
        return Watch(self.inspection.WatchMap(
            pb.WatchMapRequest(map_id=map_id, resync_on_gap=resync_on_gap),
            metadata=self._md(map_id)))

    # -- backup --

    def download_backup(self, map_id: str, out: Any,
                        chunk_bytes: int = 0) -> int:
        """Writes a consistent snapshot of the map (an SQLite database) to
        the binary file object `out`; returns its size in bytes."""
        total = 0
        try:
            for chunk in self.backup.DownloadBackup(
                    pb.DownloadBackupRequest(map_id=map_id,
                                             chunk_bytes=chunk_bytes),
                    metadata=self._md(map_id)):
                out.write(chunk.data)
                total += len(chunk.data)
        except grpc.RpcError as e:
            raise from_rpc_error(e, "DownloadBackup") from None
        return total


__all__ = ["Ack", "Client", "MapGraph", "TopomapError", "Watch",
           "camera_sensor", "descriptor_sensor", "endpoint", "make_frame",
           "observation", "pack_descriptors"]
