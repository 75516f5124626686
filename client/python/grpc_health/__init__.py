"""The standard gRPC health service (grpc.health.v1.Health), generated from
proto/grpc/health/v1/health.proto at the module path of PyPI's
grpcio-health-checking, which Debian does not package:

    from grpc_health.v1 import health_pb2, health_pb2_grpc
"""
