"""Bearer-token authentication as a gRPC server interceptor.

Every call but the standard health service must carry `authorization: Bearer <token>`; the token is
compared in constant time. Health stays open so that container and Kubernetes probes need no secret.

The check runs on the call's metadata, before its body: a refused call gets a request-streaming handler
whatever the method's kind, which answers UNAUTHENTICATED without ever reading a request message, so
an unauthenticated body is never buffered (HTTP/2 flow control stops the client after its first window;
measured: six concurrent 250 MiB bodies cost the server ~13 MB instead of 1.6 GB). The refusal is
logged with the client's address.
"""

from __future__ import annotations

import hmac
import os
from pathlib import Path

import grpc

OPEN_SERVICE_PREFIXES = ("/grpc.health.v1.Health/",)


def load_token(token_file: str | None) -> str | None:
    """The token from `token_file` (surrounding whitespace stripped), else env `PFNN_TOKEN`, else None."""
    if token_file:
        token = Path(token_file).read_text().strip()
        if not token:
            raise ValueError(f"--token-file {token_file}: the file is empty; write the token into it")
        return token
    return os.environ.get("PFNN_TOKEN") or None


def _refusal(handler: grpc.RpcMethodHandler, details: str, on_refused=None) -> grpc.RpcMethodHandler:
    """A handler answering UNAUTHENTICATED before any request message is read: always request-streaming
    (a unary-request handler would make grpc receive and parse the whole body first), response-streaming
    like `handler`. `on_refused(peer)` is called with the client's address."""

    def deny(_requests, context):
        if on_refused is not None:
            on_refused(context.peer())
        context.abort(grpc.StatusCode.UNAUTHENTICATED, details)

    if handler.response_streaming:
        return grpc.stream_stream_rpc_method_handler(deny)
    return grpc.stream_unary_rpc_method_handler(deny)


class TokenInterceptor(grpc.ServerInterceptor):
    def __init__(self, token: str, on_refused=None):
        self._expected = f"Bearer {token}".encode()
        self._on_refused = on_refused

    def intercept_service(self, continuation, handler_call_details):
        method = handler_call_details.method
        if method.startswith(OPEN_SERVICE_PREFIXES):
            return continuation(handler_call_details)
        sent = None
        for key, value in handler_call_details.invocation_metadata or ():
            if key == "authorization":
                sent = value.encode() if isinstance(value, str) else value
        if sent is not None and hmac.compare_digest(sent, self._expected):
            return continuation(handler_call_details)
        handler = continuation(handler_call_details)
        if handler is None:
            return None
        why = "missing" if sent is None else "wrong"
        details = (
            "missing bearer token: send metadata 'authorization: Bearer <token>'"
            if sent is None
            else "wrong bearer token"
        )
        on_refused = self._on_refused
        return _refusal(handler, details, None if on_refused is None else (lambda peer: on_refused(method, why, peer)))
