"""The service's limits: request sizes checked before any work, and the bounded job queue.

`ServiceError` carries a gRPC status code name, a message for people and optional trailing metadata
(`retry-after-ms` when waiting would help). `JobSlots` admits at most `max_concurrent` jobs at once and
lets at most `max_queue` more wait; past that a call is refused at once with RESOURCE_EXHAUSTED and a
retry hint, so latency stays bounded instead of piling up.
"""

from __future__ import annotations

import collections
import contextlib
import threading
import time

from ..client.contract import RETRY_AFTER_KEY
from ..engine.specs import Limits
from ..proto import locomotion_pb2 as pb


class ServiceError(Exception):
    """A call the service refuses: `code` is a grpc.StatusCode name, `str()` the message the client sees."""

    def __init__(self, code: str, message: str, trailing: tuple = ()):
        super().__init__(message)
        self.code = code
        self.trailing = trailing


def limits_proto(limits: Limits) -> pb.Limits:
    """The limits as GetServerInfo reports them."""
    return pb.Limits(**{f.name: getattr(limits, f.name) for f in pb.Limits.DESCRIPTOR.fields})


def terrain_triangles(terrain: pb.Terrain) -> int:
    """Triangles a terrain message stands for, from its field sizes alone (no sampler is built)."""
    kind = terrain.WhichOneof("kind")
    if kind == "mesh":
        return len(terrain.mesh.indices) // 3
    if kind == "heightfield":
        hf = terrain.heightfield
        return 2 * max(hf.rows - 1, 0) * max(hf.cols - 1, 0)
    return 0


def terrain_vertices(terrain: pb.Terrain) -> int:
    """Vertices a terrain message stands for, from its field sizes alone: a mesh's (x, y, z) triples (a
    partial last one counts), a heightfield's rows x cols samples."""
    kind = terrain.WhichOneof("kind")
    if kind == "mesh":
        return (len(terrain.mesh.vertices_cm) + 2) // 3
    if kind == "heightfield":
        return max(terrain.heightfield.rows, 0) * max(terrain.heightfield.cols, 0)
    return 0


def check_terrain_size(terrain: pb.Terrain, limits: Limits, field: str = "terrain") -> int:
    """The terrain's triangle count; ServiceError RESOURCE_EXHAUSTED past `max_mesh_triangles` triangles or
    `max_mesh_vertices` vertices (both bound the memory and time of building its sampler)."""
    kind = terrain.WhichOneof("kind")
    triangles = terrain_triangles(terrain)
    if triangles > limits.max_mesh_triangles:
        raise ServiceError(
            "RESOURCE_EXHAUSTED",
            f"{field}.{kind}: {triangles} triangles is over this server's limit of "
            f"{limits.max_mesh_triangles}; decimate the ground mesh or send a coarser "
            f"heightfield",
        )
    vertices = terrain_vertices(terrain)
    if vertices > limits.max_mesh_vertices:
        what = "vertices_cm" if kind == "mesh" else "heights_cm"
        raise ServiceError(
            "RESOURCE_EXHAUSTED",
            f"{field}.{kind}.{what}: {vertices} vertices is over this server's limit of "
            f"{limits.max_mesh_vertices}; weld duplicate vertices, decimate the ground mesh "
            f"or send a coarser heightfield",
        )
    return triangles


def check_request_size(request: pb.AnimateRequest, limits: Limits) -> None:
    """Refuse a request whose size alone is past the limits (characters, path points, terrain triangles)."""
    n = len(request.characters)
    if n > limits.max_characters:
        raise ServiceError(
            "RESOURCE_EXHAUSTED",
            f"characters: {n} characters is over this server's limit of {limits.max_characters} "
            f"per request; split them over several requests",
        )
    for i, ch in enumerate(request.characters):
        points = len(ch.path_xz_cm) // 2
        if points > limits.max_path_points:
            raise ServiceError(
                "RESOURCE_EXHAUSTED",
                f"characters[{i}].path_xz_cm: {points} points is over this server's limit of "
                f"{limits.max_path_points}; resample the curve more coarsely",
            )
    if request.HasField("terrain"):
        check_terrain_size(request.terrain, limits)


class JobSlots:
    """At most `max_concurrent` jobs run; at most `max_queue` wait for a slot; the rest are refused.

    `running`, `queued` and the mean job time are read by the metrics and the retry hint.
    """

    def __init__(self, max_concurrent: int, max_queue: int):
        self.max_concurrent = max_concurrent
        self.max_queue = max_queue
        self.running = 0
        self.queued = 0
        self._mean_seconds = 1.0
        self._cond = threading.Condition()
        self._waiting: collections.deque = collections.deque()  # first come, first served

    def retry_after_ms(self) -> int:
        """A guess at when a slot frees up: the queue ahead of the caller times the mean job time."""
        ahead = self.queued + self.running + 1
        return max(100, int(1000 * self._mean_seconds * ahead / max(self.max_concurrent, 1)))

    @contextlib.contextmanager
    def slot(self, is_active, timeout_s: float | None):
        """Hold a job slot for the body. Waits in the queue while `is_active()` (the call is still wanted)
        and until `timeout_s` (the call's deadline) runs out; ServiceError when refused or given up."""
        with self._cond:
            if self.running >= self.max_concurrent and self.queued >= self.max_queue:
                hint = self.retry_after_ms()
                raise ServiceError(
                    "RESOURCE_EXHAUSTED",
                    f"server busy: {self.running} jobs running and {self.queued} queued, the "
                    f"limit; retry in {hint / 1000:.1f} s",
                    ((RETRY_AFTER_KEY, str(hint)),),
                )
            self.queued += 1
            ticket = object()
            self._waiting.append(ticket)
            give_up = None if timeout_s is None else time.monotonic() + timeout_s
            try:
                while self.running >= self.max_concurrent or self._waiting[0] is not ticket:
                    if not is_active():
                        raise ServiceError("CANCELLED", "cancelled while queued")
                    wait = 0.05 if give_up is None else min(0.05, give_up - time.monotonic())
                    if wait <= 0:
                        raise ServiceError(
                            "DEADLINE_EXCEEDED",
                            "deadline passed while waiting for a job slot; allow a longer "
                            "deadline or retry when the server is less busy",
                        )
                    self._cond.wait(wait)
            finally:
                self.queued -= 1
                self._waiting.remove(ticket)
                self._cond.notify_all()
            self.running += 1
        started = time.monotonic()
        try:
            yield
        finally:
            with self._cond:
                self.running -= 1
                self._mean_seconds = 0.8 * self._mean_seconds + 0.2 * (time.monotonic() - started)
                self._cond.notify_all()
