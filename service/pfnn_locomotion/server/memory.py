"""The memory budget: what a request will cost, estimated from the validated request before any work, and
the server-wide budget every running job reserves from.

A job's cost is its planned character-frames times `BYTES_PER_CHARACTER_FRAME` (the frame loop's
arrays, post-processing and the response message, measured: 7.9 KB a character-frame at peak in
process for 8 x 2,332 frames, plus the ~0.9 KB a character-frame grpc's copy of the reply holds), the
inline mesh (its sampler and decoding temporaries), the frame loop's raster of a mesh, and a fixed
overhead. A request alone over the whole budget is refused with RESOURCE_EXHAUSTED naming what to
reduce; one that does not fit beside the jobs running now is refused with a retry hint. A unary response
that would exceed the message limit is refused before the work: the stream has no whole-message limit.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import threading
from pathlib import Path

import numpy as np

from ..client.contract import INTERNAL_FPS, RETRY_AFTER_KEY
from ..engine import gaits
from ..engine.geometry.path import polyline_length
from ..engine.plan import START_STAND_FRAMES
from ..engine.specs import CharacterSpec, Limits
from ..proto import locomotion_pb2 as pb
from .limits import ServiceError, terrain_triangles, terrain_vertices

BYTES_PER_CHARACTER_FRAME = 9_000
# A CharacterResult's per-frame floats (root 3, yaw 1, joints 93, rotations 124, contacts 4, phase 1,
# distance 1) as packed float32 on the wire.
RESPONSE_BYTES_PER_FRAME = 227 * 4
RESPONSE_BYTES_PER_CHARACTER = 31 * 3 * 4 + 256  # bone offsets, id, header
BYTES_PER_MESH_TRIANGLE = 220  # built sampler (~160 B) plus the decoding temporaries
BYTES_PER_MESH_VERTEX = 48  # float64 copy of the message's float32 triples, and its (x, z) projection
MESH_RASTER_BYTES = 48 << 20  # the frame loop's heightfield of a mesh: at most 4M float64 samples + a band
REQUEST_OVERHEAD_BYTES = 8 << 20
# A stand or start is reached at ACCELERATION cm/frame^2: each costs about v / (2 a) more frames.
FRAME_ESTIMATE_SLACK = 1.1
DEFAULT_BUDGET_FRACTION = 0.7  # of the cgroup's (else the machine's) memory
NO_CGROUP_LIMIT = 1 << 60


def planned_frames(spec: CharacterSpec) -> int:
    """Frames (60 fps) a character's plan will take, estimated from its spec without planning: every gait
    segment at its speed, the gaps walked, stands, the start stand and the settle, starts and stops."""
    length = float(polyline_length(spec.path_xz_cm)[-1])
    if spec.pose_cm is not None:
        length += float(np.linalg.norm(spec.pose_cm[0, [0, 2]] - spec.path_xz_cm[0]))
    walk = gaits.NATURAL_SPEED["walk"] * spec.scale
    frames = START_STAND_FRAMES + spec.settle_seconds * INTERNAL_FPS
    covered, fastest, stops = 0.0, walk, 1
    for seg in spec.segments:
        if seg.gait == "stand":
            frames += seg.stand_seconds * INTERNAL_FPS
            stops += 1
            continue
        speed = max(gaits.NATURAL_SPEED[seg.gait] * seg.speed_scale * spec.scale, 1e-3)
        fastest = max(fastest, speed)
        covered += seg.end_cm - seg.start_cm
        frames += (seg.end_cm - seg.start_cm) / speed
        if seg.arrival_frame:
            frames = max(frames, seg.arrival_frame * INTERNAL_FPS / spec.output_fps)
    frames += max(length - covered, 0.0) / walk
    frames += stops * fastest / (gaits.ACCELERATION * spec.scale)
    return int(frames * FRAME_ESTIMATE_SLACK) + 1


@dataclasses.dataclass(frozen=True)
class Estimate:
    """What one request will cost, before any work."""

    character_frames: int  # 60 fps, all characters (each capped at the frame limit)
    response_bytes: int  # the unary AnimateResponse
    mesh_bytes: int  # inline mesh sampler and the frame loop's raster
    total_bytes: int

    def describe(self) -> str:
        frames_mib = self.character_frames * BYTES_PER_CHARACTER_FRAME / 2**20
        mesh_mib, response_mib = self.mesh_bytes / 2**20, self.response_bytes / 2**20
        return (
            f"~{self.character_frames} character-frames ({frames_mib:.0f} MiB), mesh {mesh_mib:.0f} MiB, "
            f"response {response_mib:.0f} MiB"
        )


def estimate(request: pb.AnimateRequest, specs: list[CharacterSpec], limits: Limits) -> Estimate:
    """The cost of `request` (validated into `specs`) from its fields alone."""
    character_frames, response = 0, 0
    for spec in specs:
        frames = min(planned_frames(spec), limits.max_frames)
        character_frames += frames
        response += RESPONSE_BYTES_PER_CHARACTER + RESPONSE_BYTES_PER_FRAME * (
            frames * spec.output_fps // INTERNAL_FPS + 1
        )
    mesh = 0
    if request.HasField("terrain"):
        kind = request.terrain.WhichOneof("kind")
        if kind == "mesh":
            mesh = (
                BYTES_PER_MESH_TRIANGLE * terrain_triangles(request.terrain)
                + BYTES_PER_MESH_VERTEX * terrain_vertices(request.terrain)
                + MESH_RASTER_BYTES
            )
        elif kind == "terrain_id":
            mesh = MESH_RASTER_BYTES  # the cached sampler is counted by the terrain cache; the raster is not
        elif kind == "heightfield":
            mesh = 8 * terrain_vertices(request.terrain)
    total = REQUEST_OVERHEAD_BYTES + character_frames * BYTES_PER_CHARACTER_FRAME + mesh
    return Estimate(character_frames, response, mesh, total)


def cgroup_memory_limit() -> int | None:
    """This process's cgroup memory limit in bytes (v2, else v1), None when unlimited or unknown."""
    candidates: list[Path] = []
    try:
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            _, controllers, group = line.split(":", 2)
            if controllers == "":
                candidates.append(Path("/sys/fs/cgroup") / group.lstrip("/") / "memory.max")
                candidates.append(Path("/sys/fs/cgroup/memory.max"))
            elif "memory" in controllers.split(","):
                candidates.append(Path("/sys/fs/cgroup/memory") / group.lstrip("/") / "memory.limit_in_bytes")
                candidates.append(Path("/sys/fs/cgroup/memory/memory.limit_in_bytes"))
    except (OSError, ValueError):
        pass
    for path in candidates:
        try:
            text = path.read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < NO_CGROUP_LIMIT:
            return int(text)
    return None


def default_budget_bytes() -> int:
    """The server-wide budget when `--memory-budget-mb` is not given: a share of the cgroup's limit, else of
    the machine's memory (the rest is the loaded engine, the terrain cache and headroom)."""
    limit = cgroup_memory_limit()
    if limit is None:
        limit = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return int(limit * DEFAULT_BUDGET_FRACTION)


class MemoryBudget:
    """Bytes reserved by the jobs running now, at most `total_bytes`."""

    def __init__(self, total_bytes: int):
        self.total_bytes = int(total_bytes)
        self.reserved = 0
        self._lock = threading.Lock()

    def check(self, cost: Estimate, limits: Limits, unary: bool) -> None:
        """Refuse at once what can never run here: over the whole budget, or (unary) a response over the
        message limit. The message names what to reduce."""
        if cost.total_bytes > self.total_bytes:
            what = (
                "decimate the mesh or upload it with PutTerrain"
                if cost.mesh_bytes > cost.total_bytes / 2
                else "send fewer characters or shorter paths per request"
            )
            raise ServiceError(
                "RESOURCE_EXHAUSTED",
                f"characters: this request needs about {cost.total_bytes / 2**20:.0f} MiB ({cost.describe()}), "
                f"over this server's memory budget of {self.total_bytes / 2**20:.0f} MiB "
                f"(--memory-budget-mb); {what}",
            )
        if unary and cost.response_bytes > limits.max_message_bytes:
            raise ServiceError(
                "RESOURCE_EXHAUSTED",
                f"characters: the response would be about {cost.response_bytes / 2**20:.0f} MiB, over this "
                f"server's message limit of {limits.max_message_bytes / 2**20:.0f} MiB; use AnimateStream "
                f"(no whole-message limit), or send fewer characters per request",
            )

    @contextlib.contextmanager
    def reserve(self, cost: Estimate, retry_after_ms: int):
        """Hold `cost` for the body; RESOURCE_EXHAUSTED with a retry hint when the jobs running now leave no room."""
        with self._lock:
            if self.reserved + cost.total_bytes > self.total_bytes:
                raise ServiceError(
                    "RESOURCE_EXHAUSTED",
                    f"server busy: this request needs about {cost.total_bytes / 2**20:.0f} MiB and the jobs "
                    f"running hold {self.reserved / 2**20:.0f} of {self.total_bytes / 2**20:.0f} MiB; retry in "
                    f"{retry_after_ms / 1000:.1f} s",
                    ((RETRY_AFTER_KEY, str(retry_after_ms)),),
                )
            self.reserved += cost.total_bytes
        try:
            yield
        finally:
            with self._lock:
                self.reserved -= cost.total_bytes
