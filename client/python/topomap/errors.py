"""Errors of the topomap client: one exception per failed rpc, carrying the
gRPC status code and the server's message.

Every rpc of `topomap.Client` raises a `TopomapError` (or the subclass for
its code, e.g. `NotFound`) instead of grpc.RpcError; the server's message
names the field and the rule, e.g. "sensor 'cam': image is 640x480 but the
camera is 320x240".
"""
from typing import Dict, Optional, Type

import grpc


class TopomapError(Exception):
    """An rpc failed.

    Attributes:
      code: the gRPC status (grpc.StatusCode).
      message: the server's (or gRPC's) message.
      method: the rpc, e.g. "DescribeMap"; empty when not known.
    """

    def __init__(self, code: grpc.StatusCode, message: str,
                 method: str = "") -> None:
        super().__init__("%s: %s" % (code.name, message))
        self.code = code
        self.message = message
        self.method = method


class InvalidArgument(TopomapError):
    """INVALID_ARGUMENT: a malformed request; the message says which field."""


class NotFound(TopomapError):
    """NOT_FOUND: unknown map, sensor, place or vehicle, or no match."""


class AlreadyExists(TopomapError):
    """ALREADY_EXISTS: a map or sensor id that is taken."""


class FailedPrecondition(TopomapError):
    """FAILED_PRECONDITION: e.g. a reused sequence, an unplaced vehicle."""


class PermissionDenied(TopomapError):
    """PERMISSION_DENIED: a read-only token on a write rpc."""


class Unauthenticated(TopomapError):
    """UNAUTHENTICATED: a missing or unknown token."""


class ResourceExhausted(TopomapError):
    """RESOURCE_EXHAUSTED: over a server limit; retry later."""


class Unavailable(TopomapError):
    """UNAVAILABLE: no connection, or the server is shutting down."""


class DeadlineExceeded(TopomapError):
    """DEADLINE_EXCEEDED: the call's timeout passed; nothing was changed."""


_BY_CODE: Dict[grpc.StatusCode, Type[TopomapError]] = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.NOT_FOUND: NotFound,
    grpc.StatusCode.ALREADY_EXISTS: AlreadyExists,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.PERMISSION_DENIED: PermissionDenied,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.RESOURCE_EXHAUSTED: ResourceExhausted,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.DEADLINE_EXCEEDED: DeadlineExceeded,
}

# google.rpc.Code numbers (IngestAck.code) to grpc.StatusCode.
_BY_NUMBER: Dict[int, grpc.StatusCode] = {
    c.value[0]: c for c in grpc.StatusCode}


def status_code(number: int) -> grpc.StatusCode:
    """The grpc.StatusCode of a google.rpc.Code number (UNKNOWN if none)."""
    return _BY_NUMBER.get(number, grpc.StatusCode.UNKNOWN)


def make_error(code: grpc.StatusCode, message: str,
               method: str = "") -> TopomapError:
    """The TopomapError subclass for `code`."""
    return _BY_CODE.get(code, TopomapError)(code, message, method)


def from_rpc_error(error: grpc.RpcError, method: str = "") -> TopomapError:
    """The TopomapError for a grpc.RpcError raised by a stub."""
    code: Optional[grpc.StatusCode] = None
    details = ""
    if isinstance(error, grpc.Call):
        code = error.code()
        details = error.details() or ""
    return make_error(code or grpc.StatusCode.UNKNOWN, details or str(error),
                      method)
