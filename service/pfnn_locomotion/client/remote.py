"""The typed Python client of the pfnn-locomotion gRPC service (grpc and protobuf only, no numpy).

    client = LocomotionClient("127.0.0.1:50051", token=None, tls=None)
    response = client.animate(request, progress=lambda p: print(p.frames_done, p.frames_total))

Calls are retried on UNAVAILABLE (server starting, restarting or draining) and on a busy server's
RESOURCE_EXHAUSTED that carries a retry hint; a request naming an uploaded terrain the server has
evicted (NOT_FOUND) uploads it again and retries once more (that retry is not counted against
`retries`). Other failures raise `RemoteError`.

A bearer token is never sent in clear to another machine: without TLS, a token and a non-loopback target
raise `InsecureTokenError` (a ValueError) unless `allow_insecure_token=True`; in clear to this machine it
warns (`InsecureTokenWarning`). See `transport`.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import grpc

from ..proto import locomotion_pb2 as pb
from ..proto import locomotion_pb2_grpc as pb_grpc
from .contract import FRAME_FIELDS, RETRY_AFTER_KEY
from .transport import InsecureTokenError, InsecureTokenWarning, check_token_transport

__all__ = ["InsecureTokenError", "InsecureTokenWarning", "LocomotionClient", "RemoteError", "StreamAssembler"]

CHUNK_BYTES = 1 << 20
MAX_MESSAGE_BYTES = 256 * 1024 * 1024
CANCEL_POLL_S = 0.02  # a cancellable unary call checks cancel() this often


class RemoteError(RuntimeError):
    """A call the service answered with a non-OK status. `code` is the status name ("INVALID_ARGUMENT"),
    `details` the server's message, `field` the request field at fault when the server said (errors as
    data: the `google.rpc.BadRequest` field violation of the rich status), else ""."""

    def __init__(self, code: str, details: str, retry_after_ms: int | None = None, field: str = ""):
        super().__init__(f"{code}: {details}")
        self.code = code
        self.details = details
        self.retry_after_ms = retry_after_ms
        self.field = field

    @classmethod
    def of(cls, err: grpc.RpcError) -> RemoteError:
        return cls(err.code().name, err.details() or "", _retry_after_ms(err), _bad_request_field(err))


STATUS_DETAILS_KEY = "grpc-status-details-bin"


def _bad_request_field(err: grpc.RpcError) -> str:
    """The first field violation of a rich status (`google.rpc.Status` with a `BadRequest` detail)."""
    try:
        trailing = err.trailing_metadata() or ()
    except Exception:  # noqa: BLE001 - an error raised before any call
        return ""
    raw = next((v for k, v in trailing if k == STATUS_DETAILS_KEY), None)
    if raw is None:
        return ""
    try:
        from google.rpc import error_details_pb2, status_pb2
    except ImportError:  # a DCC without googleapis-common-protos: the message still says it, as text
        return ""
    try:
        status = status_pb2.Status.FromString(raw)
    except Exception:  # noqa: BLE001 -- malformed details: no field rather than a crash in error handling
        return ""
    for detail in status.details:
        bad = error_details_pb2.BadRequest()
        if detail.Unpack(bad) and bad.field_violations:
            return bad.field_violations[0].field
    return ""


def _retry_after_ms(err: grpc.RpcError) -> int | None:
    try:
        trailing = err.trailing_metadata() or ()
    except Exception:  # noqa: BLE001 - an error raised before any call, e.g. a channel that could not be made
        return None
    for key, value in trailing:
        if key == RETRY_AFTER_KEY:
            try:
                return int(value)
            except ValueError:
                return None
    return None


def _terrain_id_of(request: pb.AnimateRequest) -> str | None:
    if request.HasField("terrain") and request.terrain.WhichOneof("kind") == "terrain_id":
        return request.terrain.terrain_id
    return None


class StreamAssembler:
    """Puts a stream's frame chunks back together into one AnimateResponse (same as the unary reply)."""

    def __init__(self, n_characters: int):
        self.results = [pb.CharacterResult() for _ in range(n_characters)]
        self.seen = [False] * n_characters
        self.stats = pb.AnimateStats()

    def add(self, chunk: pb.FrameChunk) -> None:
        i = chunk.character_index
        if not 0 <= i < len(self.results):
            raise RemoteError("INTERNAL", f"stream: chunk for character {i}, the request has {len(self.results)}")
        result, frames = self.results[i], chunk.frames
        if not self.seen[i]:
            result.CopyFrom(frames)
            self.seen[i] = True
            return
        # Later chunks carry frame arrays; the header (id, fps, total frames, offsets) stays the first's.
        for name in FRAME_FIELDS:
            getattr(result, name).extend(getattr(frames, name))
        if not result.bone_offsets_cm:
            result.bone_offsets_cm.extend(frames.bone_offsets_cm)
        result.warnings.extend(w for w in frames.warnings if w not in result.warnings)

    def response(self) -> pb.AnimateResponse:
        return pb.AnimateResponse(characters=self.results, stats=self.stats)


class LocomotionClient:
    """A connection to one pfnn-locomotion server.

    target: "host:port". token: the bearer token (default: env PFNN_TOKEN, else none).
    tls: None/False for plaintext, True for TLS with the system's roots, or a CA certificate (a PEM path
    or PEM bytes) to trust, e.g. the server's self-signed certificate. server_name overrides the name
    checked in the server certificate. timeout: default deadline of each call in seconds (None: none).
    retries: attempts after the first on UNAVAILABLE / busy. allow_insecure_token: send the token over
    plaintext to a host other than this machine (refused by default: InsecureTokenError). lb_policy: gRPC's
    load-balancing policy, e.g. "round_robin" for a DNS name that resolves to several servers (a headless
    Service); `client.crowd.CrowdClient` shards a crowd over several targets.
    """

    def __init__(
        self,
        target: str,
        token: str | None = None,
        tls: bool | str | bytes | None = None,
        *,
        server_name: str | None = None,
        timeout: float | None = None,
        retries: int = 4,
        backoff_s: float = 0.25,
        allow_insecure_token: bool = False,
        lb_policy: str | None = None,
    ):
        self.target = target
        self.timeout = timeout
        self.retries = retries
        self.backoff_s = backoff_s
        token = token if token is not None else os.environ.get("PFNN_TOKEN")
        check_token_transport(target, token, tls, allow_insecure_token)
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        options: list[tuple[str, int | str]] = [
            ("grpc.max_receive_message_length", MAX_MESSAGE_BYTES),
            ("grpc.max_send_message_length", MAX_MESSAGE_BYTES),
        ]
        if server_name:
            options.append(("grpc.ssl_target_name_override", server_name))
        if lb_policy:
            options.append(("grpc.lb_policy_name", lb_policy))
        if tls:
            roots = None
            if isinstance(tls, bytes):
                roots = tls
            elif isinstance(tls, (str, os.PathLike)):
                roots = Path(tls).read_bytes()
            self._channel = grpc.secure_channel(target, grpc.ssl_channel_credentials(root_certificates=roots), options)
        else:
            self._channel = grpc.insecure_channel(target, options)
        self._stub = pb_grpc.LocomotionStub(self._channel)
        self._uploaded: dict[str, pb.Terrain] = {}

    def close(self) -> None:
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- plumbing -----------------------------------------------------------------------------------------
    def _timeout(self, timeout):
        return self.timeout if timeout is None else timeout

    def _call(self, attempt: Callable, request: pb.AnimateRequest | None = None):
        """Run `attempt()` with the retry policy; RemoteError when it fails for good.

        UNAVAILABLE and a busy server's hinted RESOURCE_EXHAUSTED are retried `retries` times with backoff.
        NOT_FOUND for a terrain this client uploaded (the server evicted it, or restarted) uploads it again
        and retries once, whatever attempt it came on; a second NOT_FOUND is final."""
        reuploaded = False
        n = 0  # retries used
        while True:
            try:
                return attempt()
            except grpc.RpcError as err:
                code, hint = err.code(), _retry_after_ms(err)
                terrain_id = _terrain_id_of(request) if request is not None else None
                if code == grpc.StatusCode.NOT_FOUND and terrain_id is not None:
                    if reuploaded or terrain_id not in self._uploaded:
                        raise self._not_found(err, terrain_id, reuploaded) from None
                    self.put_terrain(self._uploaded[terrain_id])
                    reuploaded = True
                    continue
                busy = code == grpc.StatusCode.RESOURCE_EXHAUSTED and hint is not None
                if n >= self.retries or not (code == grpc.StatusCode.UNAVAILABLE or busy):
                    raise RemoteError.of(err) from None
                time.sleep(min(hint / 1000, 10.0) if busy and hint is not None else self.backoff_s * 2**n)
                n += 1

    def _not_found(self, err: grpc.RpcError, terrain_id: str, reuploaded: bool) -> RemoteError:
        """The final NOT_FOUND of a request naming `terrain_id`, saying why it is final."""
        remote = RemoteError.of(err)
        if reuploaded:
            why = "it was uploaded again and the server still does not have it (is its terrain cache too small?)"
        else:
            why = "this client did not upload it, so it cannot upload it again: send the terrain itself"
        remote.details = f"{remote.details} -- terrain {terrain_id[:16]}: {why}"
        remote.args = (f"{remote.code}: {remote.details}",)
        return remote

    # --- RPCs ---------------------------------------------------------------------------------------------
    def health(self, service: str = "", timeout: float = 5.0) -> str:
        """The grpc.health.v1 status name ("SERVING", "NOT_SERVING", ...), no retry."""
        from grpc_health.v1 import health_pb2, health_pb2_grpc

        try:
            reply = health_pb2_grpc.HealthStub(self._channel).Check(
                health_pb2.HealthCheckRequest(service=service), timeout=timeout, metadata=self._metadata
            )
        except grpc.RpcError as err:
            raise RemoteError.of(err) from None
        return health_pb2.HealthCheckResponse.ServingStatus.Name(reply.status)

    def wait_until_serving(self, timeout: float = 120.0) -> None:
        """Block until health is SERVING; RemoteError DEADLINE_EXCEEDED past `timeout` seconds."""
        give_up = time.monotonic() + timeout
        last = "no answer"
        while time.monotonic() < give_up:
            try:
                last = self.health(timeout=min(5.0, max(give_up - time.monotonic(), 0.1)))
                if last == "SERVING":
                    return
            except RemoteError as err:
                last = str(err)
            time.sleep(0.1)
        raise RemoteError("DEADLINE_EXCEEDED", f"{self.target} not SERVING after {timeout:.0f} s ({last})")

    def skeleton(self, timeout: float | None = None) -> pb.Skeleton:
        return self._call(
            lambda: self._stub.GetSkeleton(
                pb.GetSkeletonRequest(), timeout=self._timeout(timeout), metadata=self._metadata
            )
        )

    def server_info(self, timeout: float | None = None) -> pb.ServerInfo:
        return self._call(
            lambda: self._stub.GetServerInfo(
                pb.GetServerInfoRequest(), timeout=self._timeout(timeout), metadata=self._metadata
            )
        )

    def plan(self, request: pb.AnimateRequest, timeout: float | None = None) -> pb.PlanResponse:
        """The characters' plans without running the network: frame counts, segment frames, arrival ranges."""
        return self._call(
            lambda: self._stub.PlanAnimate(request, timeout=self._timeout(timeout), metadata=self._metadata), request
        )

    def demo_mesh(self, timeout: float | None = None) -> pb.DemoMesh:
        """The demo character's skinned mesh (RemoteError NOT_FOUND when the server has no release files)."""
        return self._call(
            lambda: self._stub.GetDemoMesh(
                pb.GetDemoMeshRequest(), timeout=self._timeout(timeout), metadata=self._metadata
            )
        )

    def put_terrain(self, terrain: pb.Terrain, timeout: float | None = None) -> pb.TerrainRef:
        """Upload `terrain` (flat, heightfield or mesh) in chunks; returns its content-addressed reference.
        The client remembers it, to upload it again if the server later answers NOT_FOUND."""
        data = terrain.SerializeToString(deterministic=True)

        def chunks():
            for start in range(0, max(len(data), 1), CHUNK_BYTES):
                yield pb.TerrainChunk(data=data[start : start + CHUNK_BYTES])

        ref = self._call(
            lambda: self._stub.PutTerrain(chunks(), timeout=self._timeout(timeout), metadata=self._metadata)
        )
        self._uploaded[ref.terrain_id] = terrain
        return ref

    def terrain_reference(self, terrain: pb.Terrain) -> pb.Terrain:
        """Upload `terrain` once and return a Terrain that references it, for many requests over one ground."""
        return pb.Terrain(terrain_id=self.put_terrain(terrain).terrain_id)

    def animate(
        self,
        request: pb.AnimateRequest,
        progress: Callable[[pb.Progress], None] | None = None,
        timeout: float | None = None,
        cancel: Callable[[], bool] | None = None,
    ) -> pb.AnimateResponse:
        """Animate every character of `request`. Without `progress`, one unary call; with it, the stream:
        `progress(pb.Progress)` is called as the server steps, and the chunks are reassembled into the same
        AnimateResponse. `cancel()` returning True (checked at each event of a stream, every
        `CANCEL_POLL_S` of a unary call) cancels the call: RemoteError CANCELLED. The unary call is the
        quicker one for a small result (a 600-frame walk: about 100 ms less on a loaded 2-core machine, no
        progress events competing with the frame loop), which is what live updates use."""
        if progress is None:
            return self._call(lambda: self._animate_unary(request, cancel, timeout), request)
        return self._call(lambda: self._animate_stream(request, progress, cancel, timeout), request)

    def _animate_unary(self, request, cancel, timeout) -> pb.AnimateResponse:
        if cancel is None:
            return self._stub.Animate(request, timeout=self._timeout(timeout), metadata=self._metadata)
        future = self._stub.Animate.future(request, timeout=self._timeout(timeout), metadata=self._metadata)
        while True:
            try:
                return future.result(timeout=CANCEL_POLL_S)
            except grpc.FutureTimeoutError:
                if cancel():
                    future.cancel()
                    raise RemoteError("CANCELLED", "cancelled by the caller") from None

    def animate_events(self, request: pb.AnimateRequest, timeout: float | None = None):
        """The raw AnimateStream call: iterate it for AnimateEvents, `.cancel()` it to stop the server's work.
        No retry."""
        return self._stub.AnimateStream(request, timeout=self._timeout(timeout), metadata=self._metadata)

    def _animate_stream(self, request, progress, cancel, timeout) -> pb.AnimateResponse:
        call = self.animate_events(request, timeout)
        assembler = StreamAssembler(len(request.characters))
        events: Iterator[pb.AnimateEvent] = call
        for event in events:
            if cancel is not None and cancel():
                call.cancel()
                raise RemoteError("CANCELLED", "cancelled by the caller")
            kind = event.WhichOneof("event")
            if kind == "progress" and progress is not None:
                progress(event.progress)
            elif kind == "chunk":
                assembler.add(event.chunk)
            elif kind == "done":
                assembler.stats.CopyFrom(event.done)
        return assembler.response()
