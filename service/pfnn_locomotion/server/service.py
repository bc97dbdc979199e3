"""The gRPC service: `pfnn-locomotion serve`. A thin translation between the contract and the engine.

Binds 127.0.0.1 by default and refuses any other address without TLS and a bearer token unless
`--insecure`. Health (grpc.health.v1) reports NOT_SERVING until the engine is loaded and has run one tiny
request, then SERVING; SIGTERM (or SIGINT) flips it back, drains the calls in flight and exits 0.
Each call is bounded (message size, characters, frames, triangles, a job queue), honours its deadline,
stops generating when cancelled, is counted in the Prometheus metrics and logged as one JSON line.
Errors reach the client as a status and a message naming the field, never as a traceback.
"""

from __future__ import annotations

import argparse
import ipaddress
import signal
import threading
import time
import traceback
import uuid
from concurrent import futures
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from .. import __version__
from ..client.contract import INTERNAL_FPS, MODES, OUTPUT_FPS, RETRY_AFTER_KEY
from ..codec import Locomotion
from ..codec.request import decode_terrain
from ..codec.response import STREAM_CHUNK_FRAMES
from ..engine.errors import Cancelled, RequestError
from ..proto import locomotion_pb2 as pb
from ..proto import locomotion_pb2_grpc as pb_grpc
from .auth import TokenInterceptor, load_token
from .limits import JobSlots, ServiceError, check_request_size, check_terrain_size, \
    limits_proto
from .metrics import Metrics, log_event
from .terrain_cache import TerrainCache
from ..engine.specs import Limits

SERVICE_NAME = pb.DESCRIPTOR.services_by_name["Locomotion"].full_name
DEFAULT_MAX_QUEUE = 16


def warmup_request() -> pb.AnimateRequest:
    """The tiny request run once before health turns SERVING: one character, a 60 cm walk."""
    return pb.AnimateRequest(characters=[pb.CharacterRequest(
        id="warmup", path_xz_cm=[0.0, 0.0, 0.0, 60.0],
        options=pb.CharacterOptions(mode=pb.PHASE_MODE_CONSTANT, settle_seconds=0.1))])


def _status(exc: BaseException, context) -> tuple[str, str, tuple]:
    """(status code name, message, trailing metadata) for an exception raised while serving a call."""
    if isinstance(exc, ServiceError):
        return exc.code, str(exc), exc.trailing
    if isinstance(exc, RequestError):
        code = exc.code if exc.code in grpc.StatusCode.__members__ else "INVALID_ARGUMENT"
        return code, str(exc), ()
    if isinstance(exc, Cancelled):
        remaining = context.time_remaining()
        if remaining is not None and remaining <= 0:
            return "DEADLINE_EXCEEDED", "deadline passed; generation stopped", ()
        return "CANCELLED", "cancelled by the client; generation stopped", ()
    error_id = uuid.uuid4().hex[:12]
    log_event("internal_error", error_id=error_id, error=repr(exc), traceback=traceback.format_exc())
    return "INTERNAL", f"internal error {error_id}; the server log has the details", ()


def rich_status(code: str, message: str, field: str, reason: str) -> grpc.Status:
    """A status whose details carry the field at fault as data (`google.rpc.BadRequest`), beside the
    readable message: clients show the field without parsing the message."""
    from google.protobuf import any_pb2
    from google.rpc import error_details_pb2, status_pb2
    from grpc_status import rpc_status

    detail = any_pb2.Any()
    detail.Pack(error_details_pb2.BadRequest(field_violations=[
        error_details_pb2.BadRequest.FieldViolation(field=field, description=reason)]))
    return rpc_status.to_status(status_pb2.Status(code=grpc.StatusCode[code].value[0], message=message,
                                                  details=[detail]))


def _deadline_seconds(context) -> float | None:
    remaining = context.time_remaining()
    return None if remaining is None or remaining > 1e7 else max(remaining, 0.0)


class _Call:
    """Bookkeeping of one RPC: its outcome, metrics and the one log line, written by `finish`."""

    def __init__(self, service: "LocomotionService", method: str, context):
        self.service, self.method, self.context = service, method, context
        self.started = time.monotonic()
        self.code, self.details, self.trailing = "OK", "", ()
        self.field, self.reason = "", ""  # the request field at fault, for the rich status
        self.fields: dict = {}

    def fail(self, exc: BaseException) -> None:
        self.code, self.details, self.trailing = _status(exc, self.context)
        if isinstance(exc, RequestError) and exc.field:
            self.field, self.reason = exc.field, exc.detail
        if self.code in ("CANCELLED", "DEADLINE_EXCEEDED"):
            self.service.metrics.cancelled.inc()
        if self.trailing and any(k == RETRY_AFTER_KEY for k, _ in self.trailing) and \
                self.code == "RESOURCE_EXHAUSTED":
            self.service.metrics.rejected.inc()

    def record(self) -> None:
        """Count the call in the metrics and write its log line."""
        seconds = time.monotonic() - self.started
        self.service.metrics.observe(self.method, self.code, seconds, self.fields.get("character_frames", 0))
        log_event("call", method=self.method, code=self.code, ms=round(1000 * seconds, 2),
                  peer=self.context.peer(), **self.fields, **({"details": self.details} if self.details else {}))

    def finish(self) -> None:
        """Record the call, then end it with its status when it failed (context.abort raises)."""
        self.record()
        if self.code == "OK":
            return
        if self.trailing:
            self.context.set_trailing_metadata(self.trailing)
        if self.field:
            self.context.abort_with_status(rich_status(self.code, self.details, self.field, self.reason))
        self.context.abort(grpc.StatusCode[self.code], self.details)


class LocomotionService(pb_grpc.LocomotionServicer):
    def __init__(self, limits: Limits, max_queue: int):
        self.limits = limits
        self.jobs = JobSlots(limits.max_concurrent_jobs, max_queue)
        self.metrics = Metrics(self.jobs)
        self.terrains = TerrainCache(limits.max_cached_terrains, limits.max_terrain_cache_bytes)
        self.engine = None  # set by load_engine once warm

    # --- engine lifecycle -------------------------------------------------------------------------------
    def load_engine(self, weights=None) -> None:
        started = time.monotonic()
        engine = Locomotion(weights=weights, limits=self.limits)
        engine.animate(warmup_request())
        self.engine = engine
        log_event("engine_ready", seconds=round(time.monotonic() - started, 2),
                  weights_sha256=engine.weights_sha256)

    def _ready_engine(self):
        if self.engine is None:
            raise ServiceError("UNAVAILABLE", "the server is still loading its models; retry in a few seconds",
                               ((RETRY_AFTER_KEY, "2000"),))
        return self.engine

    def _resolve_terrain(self, terrain_id: str):
        """The sampler built when the terrain was uploaded (NOT_FOUND once evicted)."""
        return self.terrains.get_sampler(terrain_id)

    def _admit(self, request: pb.AnimateRequest, call: _Call):
        """Checks every animate call passes before it may queue for a job slot."""
        engine = self._ready_engine()
        call.fields["characters"] = len(request.characters)
        check_request_size(request, self.limits)
        return engine, engine.validate(request)

    # --- RPCs -------------------------------------------------------------------------------------------
    def _answer(self, method: str, context, work, empty):
        """One unary call: `work(call)` gives the reply; any failure becomes the call's status."""
        call = _Call(self, method, context)
        reply = empty
        try:
            reply = work(call)
        except Exception as exc:
            call.fail(exc)
        call.finish()
        return reply

    def GetSkeleton(self, request, context):
        return self._answer("GetSkeleton", context, lambda call: self._ready_engine().skeleton(),
                            pb.Skeleton())

    def GetServerInfo(self, request, context):
        def work(call):
            engine = self._ready_engine()
            return pb.ServerInfo(version=__version__, weights_sha256=engine.weights_sha256,
                                 modes=list(MODES.values()), gaits=engine.gaits(), limits=limits_proto(self.limits),
                                 internal_fps=INTERNAL_FPS, output_fps=OUTPUT_FPS)
        return self._answer("GetServerInfo", context, work, pb.ServerInfo())

    def PutTerrain(self, request_iterator, context):
        return self._answer("PutTerrain", context, lambda call: self._put_terrain(request_iterator, call),
                            pb.TerrainRef())

    def _put_terrain(self, chunks, call: _Call) -> pb.TerrainRef:
        from google.protobuf.message import DecodeError

        data = bytearray()
        for chunk in chunks:
            data += chunk.data
            if len(data) > self.limits.max_message_bytes:
                raise ServiceError("RESOURCE_EXHAUSTED",
                                   f"data: the terrain is over this server's limit of "
                                   f"{self.limits.max_message_bytes} bytes; decimate it")
        call.fields["bytes"] = len(data)
        terrain = pb.Terrain()
        try:
            terrain.ParseFromString(bytes(data))
        except DecodeError:
            raise RequestError("data", f"the {len(data)} bytes are not a serialized pfnn.locomotion.v1.Terrain "
                               f"message; send Terrain.SerializeToString() split into chunks") from None
        kind = terrain.WhichOneof("kind")
        if kind is None or kind == "terrain_id":
            raise RequestError("data", f"the terrain must be a flat, heightfield or mesh, got "
                               f"{kind or 'nothing'}")
        check_terrain_size(terrain, self.limits)
        sampler = decode_terrain(terrain, self.limits.max_mesh_triangles)
        triangles = int(sampler.triangle_count)
        terrain_id, already = self.terrains.put(terrain, triangles, sampler)
        if not already:
            self.metrics.terrain_uploads.inc()
        call.fields.update(terrain_id=terrain_id, triangles=triangles, already_cached=already)
        return pb.TerrainRef(terrain_id=terrain_id, triangles=triangles, already_cached=already)

    def Animate(self, request, context):
        return self._answer("Animate", context, lambda call: self._animate(request, context, call),
                            pb.AnimateResponse())

    def _animate(self, request, context, call: _Call) -> pb.AnimateResponse:
        engine, characters = self._admit(request, call)
        with self.jobs.slot(context.is_active, _deadline_seconds(context)):
            reply = engine.animate(request, cancel=lambda: not context.is_active(),
                                   terrain_resolver=self._resolve_terrain, characters=characters)
        call.fields["character_frames"] = reply.stats.character_frames
        size = reply.ByteSize()
        if size > self.limits.max_message_bytes:
            raise ServiceError("RESOURCE_EXHAUSTED",
                               f"characters: the response would be {size} bytes, over this server's limit "
                               f"of {self.limits.max_message_bytes}; use AnimateStream, or send fewer "
                               f"characters per request")
        return reply

    def AnimateStream(self, request, context):
        call = _Call(self, "AnimateStream", context)
        try:
            engine, characters = self._admit(request, call)
            with self.jobs.slot(context.is_active, _deadline_seconds(context)):
                events = engine.animate_events(request, cancel=lambda: not context.is_active(),
                                               terrain_resolver=self._resolve_terrain,
                                               chunk_frames=STREAM_CHUNK_FRAMES, characters=characters)
                for event in events:
                    if event.HasField("done"):
                        call.fields["character_frames"] = event.done.character_frames
                    yield event
        except GeneratorExit:  # the client went away between two events
            call.fail(Cancelled())
            call.record()
            raise
        except Exception as exc:
            call.fail(exc)
        call.finish()


# --- the process -----------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The `serve` subcommand's options."""
    d = Limits()
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; any other needs --tls-cert/--tls-key and a "
                        "token, or --insecure)")
    p.add_argument("--port", type=int, default=50051, help="gRPC port (0 picks a free one; default 50051)")
    p.add_argument("--tls-cert", help="PEM certificate chain; with --tls-key serves TLS")
    p.add_argument("--tls-key", help="PEM private key of --tls-cert")
    p.add_argument("--token-file", help="file holding the bearer token clients must send (else env PFNN_TOKEN)")
    p.add_argument("--insecure", action="store_true",
                   help="allow a non-loopback address without TLS and a token (trusted networks only)")
    p.add_argument("--max-concurrent", type=int, default=d.max_concurrent_jobs,
                   help=f"jobs generating at once (default {d.max_concurrent_jobs})")
    p.add_argument("--max-queue", type=int, default=DEFAULT_MAX_QUEUE,
                   help=f"calls that may wait for a job slot; past it RESOURCE_EXHAUSTED (default {DEFAULT_MAX_QUEUE})")
    p.add_argument("--max-characters", type=int, default=d.max_characters, help="characters per request")
    p.add_argument("--max-frames", type=int, default=d.max_frames, help="frames per character at 60 fps")
    p.add_argument("--max-path-points", type=int, default=d.max_path_points, help="path points per character")
    p.add_argument("--max-mesh-triangles", type=int, default=d.max_mesh_triangles, help="terrain triangles")
    p.add_argument("--max-mesh-vertices", type=int, default=d.max_mesh_vertices, help="terrain vertices")
    p.add_argument("--max-message-mb", type=float, default=d.max_message_bytes / 2**20,
                   help="largest request or response message, MiB")
    p.add_argument("--cached-terrains", type=int, default=d.max_cached_terrains,
                   help="uploaded terrains kept (LRU)")
    p.add_argument("--terrain-cache-mb", type=float, default=d.max_terrain_cache_bytes / 2**20,
                   help="memory for uploaded terrains, MiB: messages plus built samplers (LRU past it)")
    p.add_argument("--metrics-port", type=int, help="serve Prometheus /metrics on this port (0: a free one)")
    p.add_argument("--metrics-host", default="127.0.0.1", help="address of the metrics endpoint")
    p.add_argument("--health-port", type=int,
                   help="also serve grpc.health.v1 alone, plaintext and without a token, on this port of --host "
                        "(for probes that cannot speak TLS, e.g. the kubelet's gRPC probe)")
    p.add_argument("--drain-seconds", type=float, default=30.0,
                   help="on SIGTERM, how long calls in flight may take to finish (default 30)")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def limits_from_args(args) -> Limits:
    return Limits(max_characters=args.max_characters, max_frames=args.max_frames,
                  max_path_points=args.max_path_points, max_mesh_triangles=args.max_mesh_triangles,
                  max_mesh_vertices=args.max_mesh_vertices,
                  max_terrain_cache_bytes=int(args.terrain_cache_mb * 2**20),
                  max_message_bytes=int(args.max_message_mb * 2**20), max_concurrent_jobs=args.max_concurrent,
                  max_cached_terrains=args.cached_terrains)


def _fail(message: str) -> int:
    log_event("refused_to_start", error=message)
    return 2


def run(args) -> int:
    """Serve until SIGTERM/SIGINT; 0 after a clean drain, 1 when the engine fails to load, 2 on bad options."""
    if bool(args.tls_cert) != bool(args.tls_key):
        return _fail("--tls-cert and --tls-key go together; give both or neither")
    try:
        token = load_token(args.token_file)
    except (OSError, ValueError) as exc:
        return _fail(f"--token-file: {exc}")
    tls = bool(args.tls_cert)
    if not is_loopback(args.host) and not (tls and token) and not args.insecure:
        return _fail(f"--host {args.host}: refusing to listen beyond loopback without TLS (--tls-cert/--tls-key) "
                     f"and a bearer token (--token-file or PFNN_TOKEN); add both, or --insecure on a trusted "
                     f"network")
    if min(args.max_concurrent, args.max_characters, args.max_frames, args.cached_terrains) < 1 or \
            args.max_queue < 0:
        return _fail("--max-concurrent, --max-characters, --max-frames and --cached-terrains must be >= 1, "
                     "--max-queue >= 0")
    limits = limits_from_args(args)
    service = LocomotionService(limits, args.max_queue)

    def refused(method, why):
        service.metrics.observe(method.rsplit("/", 1)[-1], "UNAUTHENTICATED", 0.0)
        log_event("call", method=method.rsplit("/", 1)[-1], code="UNAUTHENTICATED", token=why)

    server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=limits.max_concurrent_jobs + args.max_queue + 16,
                                   thread_name_prefix="rpc"),
        interceptors=[TokenInterceptor(token, refused)] if token else [],
        options=[("grpc.max_receive_message_length", limits.max_message_bytes),
                 ("grpc.max_send_message_length", limits.max_message_bytes),
                 ("grpc.so_reuseport", 0)])
    pb_grpc.add_LocomotionServicer_to_server(service, server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    for name in ("", SERVICE_NAME):
        health_servicer.set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    reflection.enable_server_reflection((SERVICE_NAME, health.SERVICE_NAME, reflection.SERVICE_NAME), server)

    address = f"[{args.host}]:{args.port}" if ":" in args.host else f"{args.host}:{args.port}"
    try:
        if tls:
            creds = grpc.ssl_server_credentials([(Path(args.tls_key).read_bytes(),
                                                  Path(args.tls_cert).read_bytes())])
            port = server.add_secure_port(address, creds)
        else:
            port = server.add_insecure_port(address)
    except (OSError, RuntimeError, ValueError) as exc:
        return _fail(f"cannot listen on {address}: {exc}")
    health_server, health_port = None, None
    if args.health_port is not None:
        health_server = grpc.server(futures.ThreadPoolExecutor(max_workers=4, thread_name_prefix="health"))
        health_pb2_grpc.add_HealthServicer_to_server(health_servicer, health_server)
        health_address = f"[{args.host}]:{args.health_port}" if ":" in args.host else f"{args.host}:{args.health_port}"
        try:
            health_port = health_server.add_insecure_port(health_address)
        except (OSError, RuntimeError) as exc:
            return _fail(f"--health-port: cannot listen on {health_address}: {exc}")
    metrics_port = None
    if args.metrics_port is not None:
        try:
            metrics_port = service.metrics.serve(args.metrics_port, args.metrics_host)
        except OSError as exc:
            return _fail(f"--metrics-port {args.metrics_port}: {exc}")

    stop = threading.Event()
    outcome = {"rc": 0}

    def on_signal(signum, _frame):
        log_event("signal", signal=signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    server.start()
    if health_server is not None:
        health_server.start()
    log_event("listening", host=args.host, port=port, tls=tls, auth=bool(token), metrics_port=metrics_port,
              health_port=health_port,
              max_queue=args.max_queue, limits=limits.__dict__)

    def load():
        try:
            service.load_engine(getattr(args, "weights", None))
        except Exception as exc:  # the weights are missing or broken: say so and stop
            log_event("engine_failed", error=str(exc), traceback=traceback.format_exc())
            outcome["rc"] = 1
            stop.set()
            return
        for name in ("", SERVICE_NAME):
            health_servicer.set(name, health_pb2.HealthCheckResponse.SERVING)
        log_event("serving", port=port)

    threading.Thread(target=load, name="engine-loader", daemon=True).start()
    stop.wait()
    health_servicer.enter_graceful_shutdown()
    log_event("draining", running=service.jobs.running, queued=service.jobs.queued,
              grace_seconds=args.drain_seconds)
    server.stop(args.drain_seconds).wait()
    if health_server is not None:
        health_server.stop(0).wait()
    log_event("stopped", rc=outcome["rc"])
    return outcome["rc"]

