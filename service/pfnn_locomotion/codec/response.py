"""Results -> messages: `CharacterResult`s with packed-float fields, stream events (progress, frame
chunks, stats), the skeleton and the gaits as `GetServerInfo` reports them. Nothing here knows gRPC."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator

import numpy as np

from ..client.contract import FRAME_FIELDS, GAITS
from ..engine import skeleton as sk_mod
from ..engine.estimate import CharacterEstimate
from ..engine.report import QualityReport
from ..engine.specs import AnimateResult, CharacterMotion, Progress
from ..proto import locomotion_pb2 as pb

# Frames per stream chunk: about 0.5 MB of a chunk's 31-joint arrays, well under any message limit.
STREAM_CHUNK_FRAMES = 240


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _packed_floats(field_number: int, arr: np.ndarray) -> bytes:
    """Wire bytes of a packed `repeated float` field: far faster than filling it from a Python list."""
    data = np.ascontiguousarray(arr, "<f4").tobytes()
    if not data:
        return b""
    return _varint(field_number << 3 | 2) + _varint(len(data)) + data


_PACKED = (
    "root_position_cm",
    "root_yaw_rad",
    "joint_positions_cm",
    "joint_rotations",
    "contacts",
    "phase_rad",
    "path_distance_cm",
    "bone_offsets_cm",
)


def quality_message(q: QualityReport) -> pb.QualityReport:
    """`engine.report.QualityReport` as its message (the facing errors only when a facing was asked)."""
    msg = pb.QualityReport(
        path_deviation_mean_cm=q.path_deviation_mean_cm,
        path_deviation_max_cm=q.path_deviation_max_cm,
        skate_heel_cm=q.skate_heel_cm,
        skate_toe_cm=q.skate_toe_cm,
        penetration_max_cm=q.penetration_max_cm,
        arrivals=[pb.ArrivalReport(**dataclasses.asdict(a)) for a in q.arrivals],
        warnings=q.warnings,
        verdict=q.verdict,
    )
    if q.facing_error_mean_deg is not None and q.facing_error_max_deg is not None:
        msg.facing_error_mean_deg, msg.facing_error_max_deg = q.facing_error_mean_deg, q.facing_error_max_deg
    if q.yield_delay_seconds is not None:
        msg.yield_delay_seconds = q.yield_delay_seconds
    return msg


def character_result(motion: CharacterMotion, res: pb.CharacterResult | None = None) -> pb.CharacterResult:
    """One character's motion as its result message (arrays packed as little-endian float32), filled into
    `res` when given (an element of a response: no copy of the message)."""
    res = pb.CharacterResult() if res is None else res
    res.id, res.fps, res.frame_count = motion.id, motion.fps, motion.frame_count
    res.warnings.extend(motion.warnings)
    fields = pb.CharacterResult.DESCRIPTOR.fields_by_name
    res.MergeFromString(b"".join(_packed_floats(fields[name].number, getattr(motion, name)) for name in _PACKED))
    if motion.quality is not None:
        res.quality.CopyFrom(quality_message(motion.quality))
    return res


def stats(result: AnimateResult) -> pb.AnimateStats:
    """What the job cost (the message's fields are `AnimateResult`'s of the same names)."""
    return pb.AnimateStats(**{f.name: getattr(result, f.name) for f in pb.AnimateStats.DESCRIPTOR.fields})


def animate_response(result: AnimateResult) -> pb.AnimateResponse:
    """The response message; `result.characters` is emptied as each is encoded (its arrays freed at once:
    the motions and the message never both hold every frame)."""
    resp = pb.AnimateResponse(stats=stats(result))
    motions = result.characters
    while motions:
        character_result(motions.pop(0), resp.characters.add())
    return resp


def progress_message(p: Progress) -> pb.Progress:
    return pb.Progress(**dataclasses.asdict(p))


def slice_result(res: pb.CharacterResult, a: int, b: int) -> pb.CharacterResult:
    """Frames [a, b) of a result (the first slice also carries warnings, bone offsets and the report)."""
    b = min(b, res.frame_count)
    part = pb.CharacterResult(id=res.id, fps=res.fps, frame_count=res.frame_count)
    for name, width in FRAME_FIELDS.items():
        getattr(part, name).extend(getattr(res, name)[a * width : b * width])
    if a == 0:
        part.warnings.extend(res.warnings)
        part.bone_offsets_cm.extend(res.bone_offsets_cm)
        if res.HasField("quality"):
            part.quality.CopyFrom(res.quality)
    return part


def result_events(
    results: Iterable[pb.CharacterResult], done: pb.AnimateStats, chunk_frames: int = STREAM_CHUNK_FRAMES
) -> Iterator[pb.AnimateEvent]:
    """Each character's frames in chunks of `chunk_frames`, then the stats: joined, they are the unary result."""
    for ci, res in enumerate(results):
        for first in range(0, max(res.frame_count, 1), chunk_frames):
            yield pb.AnimateEvent(
                chunk=pb.FrameChunk(
                    character_index=ci, first_frame=first, frames=slice_result(res, first, first + chunk_frames)
                )
            )
    yield pb.AnimateEvent(done=done)


def skeleton_message(sk: sk_mod.Skeleton, hip_height_cm: float) -> pb.Skeleton:
    return pb.Skeleton(
        joint_names=list(sk.names),
        parents=[int(p) for p in sk.parents],
        rest_translation_cm=sk.rest_translation_cm.reshape(-1).tolist(),
        rest_rotation=sk.rest_rotation.reshape(-1).tolist(),
        weak_joints=list(sk_mod.WEAK_JOINTS),
        hip_height_cm=hip_height_cm,
        foot_joints=list(sk_mod.FOOT_JOINTS),
    )


def gait_infos(speeds: dict[str, tuple[float, float, float]]) -> list[pb.GaitInfo]:
    """`Engine.gait_speeds()` as GetServerInfo lists them."""
    return [
        pb.GaitInfo(
            # protoc's .pyi types enum fields as the enum class; protobuf takes its int values
            gait=GAITS[n],  # type: ignore[arg-type]
            name=n,
            natural_speed_cm_per_frame=v,
            min_speed_cm_per_frame=lo,
            max_speed_cm_per_frame=hi,
        )
        for n, (v, lo, hi) in speeds.items()
    ]


def plan_response(estimates: list[CharacterEstimate]) -> pb.PlanResponse:
    """`engine.estimate` per character as the PlanAnimate reply."""
    return pb.PlanResponse(
        characters=[
            pb.CharacterPlan(
                id=e.id,
                fps=e.fps,
                frame_count=e.frame_count,
                frame_tolerance=e.frame_tolerance,
                segments=[pb.SegmentPlan(**dataclasses.asdict(s)) for s in e.segments],
            )
            for e in estimates
        ]
    )


def demo_mesh_message(mesh: dict) -> pb.DemoMesh:
    """`io.demo_mesh.load_mesh`'s arrays as the GetDemoMesh reply."""
    msg = pb.DemoMesh()
    fields = pb.DemoMesh.DESCRIPTOR.fields_by_name
    msg.MergeFromString(
        _packed_floats(fields["vertices_cm"].number, mesh["positions_cm"])
        + _packed_floats(fields["normals"].number, mesh["normals"])
        + _packed_floats(fields["joint_weights"].number, mesh["weights"])
    )
    msg.triangles.extend(np.asarray(mesh["triangles"]).reshape(-1).tolist())
    msg.joint_indices.extend(np.asarray(mesh["joints"]).reshape(-1).tolist())
    return msg
