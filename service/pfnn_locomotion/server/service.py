"""The Locomotion servicer: a thin translation between the contract and the codec/engine.

Each call is bounded (message size, characters, frames, triangles, a job queue), honours its deadline,
stops generating when cancelled, is counted in the Prometheus metrics and logged as one JSON line.
Errors reach the client as a status and a message naming the field, never as a traceback.
"""

from __future__ import annotations

import contextlib
import threading
import time
import traceback
import uuid

import grpc

from .. import __version__
from ..client.contract import INTERNAL_FPS, MODES, OUTPUT_FPS, RETRY_AFTER_KEY
from ..codec import Locomotion
from ..codec.request import decode_terrain
from ..codec.response import STREAM_CHUNK_FRAMES, character_result, result_events, stats
from ..engine.errors import Cancelled, RequestError, check_cancel
from ..engine.scheduler import Scheduler
from ..engine.specs import Limits
from ..engine.threads import limit_blas_threads
from ..engine.weights import WeightsError
from ..proto import locomotion_pb2 as pb
from ..proto import locomotion_pb2_grpc as pb_grpc
from .limits import JobSlots, ServiceError, check_request_size, check_terrain_size, limits_proto
from .memory import MemoryBudget, default_budget_bytes, estimate
from .metrics import Metrics, log_event
from .streaming import WriteWatchdog, generate_in_worker
from .terrain_cache import TerrainCache
from .warmup import warmup_request

SERVICE_NAME = pb.DESCRIPTOR.services_by_name["Locomotion"].full_name
DEFAULT_MAX_QUEUE = 16
DEFAULT_STREAM_WRITE_TIMEOUT_S = 30.0
SHUTDOWN_MESSAGE = "the server is shutting down: work still running past its drain grace was cancelled; retry"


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
    detail.Pack(
        error_details_pb2.BadRequest(
            field_violations=[error_details_pb2.BadRequest.FieldViolation(field=field, description=reason)]
        )
    )
    return rpc_status.to_status(
        status_pb2.Status(code=grpc.StatusCode[code].value[0], message=message, details=[detail])
    )


def _deadline_seconds(context) -> float | None:
    remaining = context.time_remaining()
    return None if remaining is None or remaining > 1e7 else max(remaining, 0.0)


class _Call:
    """Bookkeeping of one RPC: its outcome, metrics and the one log line, written by `finish`."""

    def __init__(self, service: LocomotionService, method: str, context):
        self.service, self.method, self.context = service, method, context
        self.started = time.monotonic()
        self.code, self.details, self.trailing = "OK", "", ()
        self.field, self.reason = "", ""  # the request field at fault, for the rich status
        self.fields: dict = {}
        self._recorded = False
        service.calls_started(self)

    def fail(self, exc: BaseException) -> None:
        self.code, self.details, self.trailing = _status(exc, self.context)
        if self.service.stopping.is_set() and self.code in ("CANCELLED", "DEADLINE_EXCEEDED", "INTERNAL"):
            self.code, self.details, self.trailing = "UNAVAILABLE", SHUTDOWN_MESSAGE, ()
            self.fields["cancelled_by_shutdown"] = True
        if isinstance(exc, RequestError) and exc.field:
            self.field, self.reason = exc.field, exc.detail
        if self.code in ("CANCELLED", "DEADLINE_EXCEEDED"):
            self.service.metrics.cancelled.inc()
        if self.trailing and any(k == RETRY_AFTER_KEY for k, _ in self.trailing) and self.code == "RESOURCE_EXHAUSTED":
            self.service.metrics.rejected.inc()

    def record(self) -> None:
        """Count the call in the metrics and write its log line (once)."""
        if self._recorded:
            return
        self._recorded = True
        self.service.calls_ended(self)
        seconds = time.monotonic() - self.started
        self.service.metrics.observe(self.method, self.code, seconds, self.fields.get("character_frames", 0))
        log_event(
            "call",
            method=self.method,
            code=self.code,
            ms=round(1000 * seconds, 2),
            peer=self.context.peer(),
            **self.fields,
            **({"details": self.details} if self.details else {}),
        )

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
    def __init__(
        self,
        limits: Limits,
        max_queue: int,
        memory_budget_bytes: int | None = None,
        stream_write_timeout_s: float = DEFAULT_STREAM_WRITE_TIMEOUT_S,
        continuous_batching: bool = True,
    ):
        self.limits = limits
        # Continuous batching: every running job's characters step in the scheduler's shared batches
        # (results byte-identical to a job alone); job slots and the memory budget stay the admission control.
        # A job is announced to the scheduler from its admission on (`Scheduler.arriving`): small jobs arriving
        # together then start on one frame and share their network calls.
        self.scheduler = Scheduler() if continuous_batching else None
        self.jobs = JobSlots(limits.max_concurrent_jobs, max_queue)
        self.metrics = Metrics(self.jobs)
        self.terrains = TerrainCache(limits.max_cached_terrains, limits.max_terrain_cache_bytes)
        self.memory = MemoryBudget(default_budget_bytes() if memory_budget_bytes is None else memory_budget_bytes)
        self.metrics.memory_reserved.set_function(lambda: self.memory.reserved)
        self.watchdog = WriteWatchdog(stream_write_timeout_s, lambda _ctx: self.metrics.write_timeouts.inc())
        self.stopping = threading.Event()  # set past the drain grace: every job still running is cancelled
        self.engine: Locomotion | None = None  # set by load_engine once warm
        self._in_flight = 0
        self._in_flight_lock = threading.Lock()

    # --- engine lifecycle -------------------------------------------------------------------------------
    def load_engine(self, weights=None) -> None:
        started = time.monotonic()
        limit_blas_threads()  # numpy's idle BLAS workers busy-wait against the jobs' threads (threads.py)
        engine = Locomotion(weights=weights, limits=self.limits)
        engine.animate(warmup_request(self.limits))
        self.engine = engine
        log_event("engine_ready", seconds=round(time.monotonic() - started, 2), weights_sha256=engine.weights_sha256)

    def _ready_engine(self):
        if self.engine is None:
            raise ServiceError(
                "UNAVAILABLE",
                "the server is still loading its models; retry in a few seconds",
                ((RETRY_AFTER_KEY, "2000"),),
            )
        return self.engine

    # --- calls in flight, for the shutdown ------------------------------------------------------------------
    def calls_started(self, call: _Call) -> None:
        with self._in_flight_lock:
            self._in_flight += 1

    def calls_ended(self, call: _Call) -> None:
        with self._in_flight_lock:
            self._in_flight -= 1

    @property
    def in_flight(self) -> int:
        """Calls whose handler has not finished (jobs, uploads, queued calls)."""
        return self._in_flight

    def _cancel_of(self, context):
        """The job's `cancel()`: the client went away, the deadline passed, or the shutdown's grace ran out."""
        return lambda: self.stopping.is_set() or not context.is_active()

    def _resolve_terrain(self, terrain_id: str):
        """The sampler built when the terrain was uploaded (NOT_FOUND once evicted)."""
        return self.terrains.get_sampler(terrain_id)

    def _admit(self, request: pb.AnimateRequest, call: _Call, unary: bool):
        """Checks every animate call passes before it may queue for a job slot: sizes, fields, and the memory
        the job will need (over the budget, or a unary response over the message limit, is refused now)."""
        engine = self._ready_engine()
        call.fields["characters"] = len(request.characters)
        check_request_size(request, self.limits)
        characters = engine.validate(request)
        cost = estimate(request, characters, self.limits)
        call.fields["estimated_mb"] = round(cost.total_bytes / 2**20, 1)
        self.memory.check(cost, self.limits, unary)
        return engine, characters, cost

    @contextlib.contextmanager
    def _job(self, context, cost):
        """A job slot (queued FIFO) and then the job's memory reservation, for a `with` block."""
        cancel = self._cancel_of(context)
        with (
            self.jobs.slot(lambda: not cancel(), _deadline_seconds(context)),
            self.memory.reserve(cost, self.jobs.retry_after_ms()),
        ):
            yield

    def _announced(self):
        """Announces a job to the scheduler from its first check on (`Scheduler.arriving`); gives its runner."""
        return contextlib.nullcontext(None) if self.scheduler is None else self.scheduler.arriving()

    # --- RPCs -------------------------------------------------------------------------------------------
    def _answer(self, method: str, context, work, empty):
        """One unary call: `work(call)` gives the reply; any failure becomes the call's status."""
        call = _Call(self, method, context)
        reply = empty
        try:
            reply = work(call)
        except Exception as exc:  # noqa: BLE001  (every failure becomes the call's status, never a traceback)
            call.fail(exc)
        call.finish()
        return reply

    def GetSkeleton(self, request, context):
        return self._answer("GetSkeleton", context, lambda call: self._ready_engine().skeleton(), pb.Skeleton())

    def GetServerInfo(self, request, context):
        def work(call):
            engine = self._ready_engine()
            return pb.ServerInfo(
                version=__version__,
                weights_sha256=engine.weights_sha256,
                # protoc's .pyi types enum fields as the enum class; protobuf takes its int values
                modes=list(MODES.values()),  # type: ignore[arg-type]
                gaits=engine.gaits(),
                limits=limits_proto(self.limits),
                internal_fps=INTERNAL_FPS,
                output_fps=OUTPUT_FPS,
            )

        return self._answer("GetServerInfo", context, work, pb.ServerInfo())

    def PutTerrain(self, request_iterator, context):
        return self._answer(
            "PutTerrain", context, lambda call: self._put_terrain(request_iterator, context, call), pb.TerrainRef()
        )

    def _put_terrain(self, chunks, context, call: _Call) -> pb.TerrainRef:
        from google.protobuf.message import DecodeError

        data = bytearray()
        most = min(self.limits.max_message_bytes, self.terrains.max_bytes)
        for chunk in chunks:
            data += chunk.data
            if len(data) > most:
                raise ServiceError(
                    "RESOURCE_EXHAUSTED",
                    f"data: the terrain is over this server's limit of {most} bytes; decimate it",
                )
            if self.stopping.is_set():
                raise Cancelled()
        call.fields["bytes"] = len(data)
        terrain = pb.Terrain()
        try:
            terrain.ParseFromString(bytes(data))
        except DecodeError:
            raise RequestError(
                "data",
                f"the {len(data)} bytes are not a serialized pfnn.locomotion.v1.Terrain "
                f"message; send Terrain.SerializeToString() split into chunks",
            ) from None
        del data
        kind = terrain.WhichOneof("kind")
        if kind is None or kind == "terrain_id":
            raise RequestError("data", f"the terrain must be a flat, heightfield or mesh, got {kind or 'nothing'}")
        check_terrain_size(terrain, self.limits)
        sampler = decode_terrain(terrain, self.limits.max_mesh_triangles, check=check_cancel(self._cancel_of(context)))
        triangles = int(getattr(sampler, "triangle_count", 0))
        terrain_id, already = self.terrains.put(terrain, triangles, sampler)
        if not already:
            self.metrics.terrain_uploads.inc()
        call.fields.update(terrain_id=terrain_id, triangles=triangles, already_cached=already)
        return pb.TerrainRef(terrain_id=terrain_id, triangles=triangles, already_cached=already)

    def Animate(self, request, context):
        return self._answer(
            "Animate", context, lambda call: self._animate(request, context, call), pb.AnimateResponse()
        )

    def _animate(self, request, context, call: _Call) -> pb.AnimateResponse:
        with self._announced() as runner:
            engine, characters, cost = self._admit(request, call, unary=True)
            with self._job(context, cost):
                reply = engine.animate(
                    request,
                    cancel=self._cancel_of(context),
                    terrain_resolver=self._resolve_terrain,
                    characters=characters,
                    runner=runner,
                )
        call.fields["character_frames"] = reply.stats.character_frames
        size = reply.ByteSize()
        if size > self.limits.max_message_bytes:
            raise ServiceError(
                "RESOURCE_EXHAUSTED",
                f"characters: the response would be {size} bytes, over this server's limit "
                f"of {self.limits.max_message_bytes}; use AnimateStream, or send fewer "
                f"characters per request",
            )
        return reply

    def PlanAnimate(self, request, context):
        def work(call):
            engine = self._ready_engine()
            call.fields["characters"] = len(request.characters)
            check_request_size(request, self.limits)
            return engine.plan(request, terrain_resolver=self._resolve_terrain)

        return self._answer("PlanAnimate", context, work, pb.PlanResponse())

    def GetDemoMesh(self, request, context):
        def work(call):
            try:
                return self._ready_engine().demo_mesh()
            except WeightsError as exc:
                raise ServiceError("NOT_FOUND", f"this server has no demo character mesh: {exc}") from None

        return self._answer("GetDemoMesh", context, work, pb.DemoMesh())

    def AnimateStream(self, request, context):
        call = _Call(self, "AnimateStream", context)
        try:
            engine, characters, cost = self._admit(request, call, unary=False)

            def run(progress):
                with self._announced() as runner, self._job(context, cost):
                    return engine.animate_result(
                        request,
                        progress=progress,
                        cancel=self._cancel_of(context),
                        terrain_resolver=self._resolve_terrain,
                        characters=characters,
                        runner=runner,
                    )

            result = None
            for kind, item in generate_in_worker(run):  # the job never waits on this thread's writes
                if kind == "progress":
                    with self.watchdog.writing(context):
                        yield pb.AnimateEvent(progress=item)
                else:
                    result = item
            assert result is not None
            call.fields["character_frames"] = result.character_frames
            done, motions = stats(result), result.characters
            result = None

            def encoded():  # each character encoded when it is sent, and its frames released after
                while motions:
                    yield character_result(motions.pop(0))

            for event in result_events(encoded(), done, STREAM_CHUNK_FRAMES):
                with self.watchdog.writing(context):
                    yield event
        except GeneratorExit:  # the client went away, or stopped reading, between two events
            call.fail(Cancelled())
            call.record()
            raise
        except Exception as exc:  # noqa: BLE001  (every failure becomes the call's status, never a traceback)
            call.fail(exc)
        call.finish()
