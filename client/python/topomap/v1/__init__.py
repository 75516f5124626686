"""topomap.v1 messages (topomap_pb2) and stubs (topomap_pb2_grpc), generated from proto/topomap/v1/topomap.proto."""
