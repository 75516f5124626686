"""grpc.health.v1 messages (health_pb2) and stubs (health_pb2_grpc)."""
