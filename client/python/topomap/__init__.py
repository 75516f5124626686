"""The topomap client for Python.

    import topomap
    with topomap.Client("127.0.0.1:50051") as c:
        c.create_map("reef")
        c.ingest("reef", "auv-1", 0, image=open("000.jpg", "rb").read())
        print(c.localize("reef", open("010.jpg", "rb").read()).pose)

`topomap.pb` is the generated message module (topomap.v1.topomap_pb2),
`topomap.rpc` the generated stubs; docs/PYTHON.md describes the package.
"""
from topomap import errors
from topomap.client import (DEFAULT_TARGET, Ack, Client, MapGraph, Watch,
                            camera_sensor, descriptor_sensor, endpoint,
                            make_frame, observation, pack_descriptors)
from topomap.errors import (AlreadyExists, DeadlineExceeded,
                            FailedPrecondition, InvalidArgument, NotFound,
                            PermissionDenied, ResourceExhausted, TopomapError,
                            Unauthenticated, Unavailable)
from topomap.v1 import topomap_pb2 as pb
from topomap.v1 import topomap_pb2_grpc as rpc

__version__ = "0.1.0"

__all__ = [
    "Ack", "AlreadyExists", "Client", "DEFAULT_TARGET", "DeadlineExceeded",
    "FailedPrecondition", "InvalidArgument", "MapGraph", "NotFound",
    "PermissionDenied", "ResourceExhausted", "TopomapError", "Unauthenticated",
    "Unavailable", "Watch", "camera_sensor", "descriptor_sensor", "endpoint",
    "errors", "make_frame", "observation", "pack_descriptors", "pb", "rpc",
]
