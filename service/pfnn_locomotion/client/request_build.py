"""From plain lists to an `AnimateRequest`, for the DCC clients (no numpy): gait marks as an artist enters
them, the segments they make, the frame-count estimate, the request and its terrain.

Names are the contract's (`contract.GAITS`, `contract.MODES`: lower case, "walk", "cubic"); lengths in
service cm; speeds in cm per 60 fps frame. What a server reports in `GetServerInfo` (its gaits' speeds,
its output frame rates) wins over the contract's defaults: see `natural_speeds` and `output_fps`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

from . import contract


@dataclasses.dataclass
class GaitMark:
    """A gait from a point along the path on, as an artist enters it: `gait` a contract name ("jog"),
    `start` in cm, or in percent of the path length when `percent` is true; `speed_scale` 0 means 1.0;
    `stand_seconds` for "stand" only. `arrival_frame`: reach the segment's end at this output frame (0: no
    constraint); `facing`: a `contract.FACINGS` name with `facing_yaw_rad` ("fixed") or `facing_target_cm`
    (world x, z; "target")."""

    gait: str
    start: float = 0.0
    percent: bool = False
    speed_scale: float = 1.0
    stand_seconds: float = 0.0
    arrival_frame: int = 0
    facing: str = "path"
    facing_yaw_rad: float = 0.0
    facing_target_cm: tuple | None = None


def natural_speeds(info=None) -> dict:
    """Natural gait speeds by contract name (cm per 60 fps frame): the server's (`ServerInfo.gaits`) over
    the contract's."""
    speeds = dict(contract.NATURAL_SPEED_CM_PER_FRAME)
    if info is not None:
        for g in info.gaits:
            name = contract.GAIT_BY_VALUE.get(g.gait)
            if name is not None:
                speeds[name] = g.natural_speed_cm_per_frame
    return speeds


def output_fps(info=None) -> tuple:
    """The output frame rates the server accepts (`ServerInfo.output_fps`), else the contract's."""
    reported = tuple(info.output_fps) if info is not None else ()
    return reported or contract.OUTPUT_FPS


def polyline_length(path_xz_cm: Sequence[float]) -> float:
    """Length in cm of a flat `[N*2]` x,z polyline."""
    total = 0.0
    for i in range(2, len(path_xz_cm) - 1, 2):
        total += math.hypot(path_xz_cm[i] - path_xz_cm[i - 2], path_xz_cm[i + 1] - path_xz_cm[i - 1])
    return total


def marked_segments(marks: Iterable[GaitMark], path_length_cm: float) -> list:
    """Gait marks -> sorted, non-overlapping `(mark index, GaitMark, start_cm, end_cm)`: each segment ends where
    the next mark starts (or at the path end); a "stand" has zero length; a mark of no length is left out."""
    starts = []
    for i, m in enumerate(marks):
        s = m.start * path_length_cm / 100.0 if m.percent else m.start
        starts.append((min(max(s, 0.0), path_length_cm), i, m))
    starts.sort(key=lambda t: t[0])
    out = []
    for k, (s, i, m) in enumerate(starts):
        end = starts[k + 1][0] if k + 1 < len(starts) else path_length_cm
        if m.gait == "stand":
            end = s
        elif end <= s:
            continue
        out.append((i, m, s, end))
    return out


def gait_segments(marks: Iterable[GaitMark], path_length_cm: float) -> list:
    """Gait marks -> sorted, non-overlapping `(gait, start_cm, end_cm, speed_scale, stand_seconds)`
    (`marked_segments` without the marks)."""
    return [
        (m.gait, s, e, m.speed_scale or 1.0, m.stand_seconds) for _, m, s, e in marked_segments(marks, path_length_cm)
    ]


def estimate_frame_count(
    path_length_cm: float,
    segments: Sequence[tuple],
    fps: float,
    speeds_cm_per_frame: dict | None = None,
    settle_seconds: float = 1.0,
) -> int:
    """Expected output frames at `fps` for a path: each stretch of `segments` (from `gait_segments`) at
    its gait's natural speed x speed scale (walking where no segment covers the path), standing time,
    and the settle time at the end. `speeds_cm_per_frame`: `natural_speeds(info)`, default the contract's."""
    speeds = speeds_cm_per_frame or contract.NATURAL_SPEED_CM_PER_FRAME
    frames60, covered = 0.0, 0.0
    for gait, s, e, scale, stand in segments:
        if gait == "stand":
            frames60 += (stand or 2.0) * contract.INTERNAL_FPS
            continue
        frames60 += (e - s) / max(1e-3, speeds[gait] * (scale or 1.0))
        covered += e - s
    frames60 += max(0.0, path_length_cm - covered) / speeds["walk"]
    frames60 += settle_seconds * contract.INTERNAL_FPS
    return int(round(frames60 * fps / contract.INTERNAL_FPS))


def build_animate_request(
    pb2,
    path_xz_cm: Sequence[float],
    marks: Iterable[GaitMark] = (),
    *,
    character_id: str = "character",
    output_fps: float = 60,
    mode: str = "constant",
    foot_ik: bool = True,
    joint_positions_cm: Sequence[float] | None = None,
    scale: float = 1.0,
    terrain=None,
    allowed_fps: Sequence[int] | None = None,
    end_facing: tuple | None = None,
):
    """An `AnimateRequest` (of the `pb2` stubs module) for one character from plain lists.

    `path_xz_cm`: flat `[N*2]` world x,z in cm; `marks`: `GaitMark`s; `mode`: a `contract.MODES` name;
    `joint_positions_cm`: optional flat `[31*3]` initial pose in world cm; `scale`: the rig's leg length
    over the network's; `terrain`: a `Terrain` message or None for flat ground; `allowed_fps`: the
    server's `output_fps(info)` (default the contract's); `end_facing`: `("yaw", rad)` or `("target", (x, z))`
    to turn in place after arriving. Raises ValueError with a message for the artist when the inputs cannot
    make a valid request."""
    allowed = tuple(allowed_fps or contract.OUTPUT_FPS)
    if output_fps not in allowed:
        raise ValueError(
            f"scene frame rate {output_fps:g} fps is not supported: set the scene to one of "
            f"{', '.join(map(str, allowed))} fps"
        )
    if mode not in contract.MODES:
        raise ValueError(f"phase mode '{mode}' is not one of {', '.join(contract.MODES)}")
    length = polyline_length(path_xz_cm)
    if len(path_xz_cm) < 4 or length <= 1.0:
        raise ValueError("the path curve is shorter than 1 cm on the ground: draw a longer curve")
    ch = pb2.CharacterRequest(id=character_id, path_xz_cm=path_xz_cm, scale=scale)
    if joint_positions_cm:
        ch.joint_positions_cm.extend(joint_positions_cm)
    for _, m, s, e in marked_segments(marks, length):
        if m.gait not in contract.GAITS:
            raise ValueError(f"unknown gait '{m.gait}': use one of {', '.join(contract.GAITS)}")
        seg = ch.segments.add(gait=contract.GAITS[m.gait], start_cm=s, end_cm=e, speed_scale=m.speed_scale or 1.0)
        if m.stand_seconds:
            seg.stand_seconds = m.stand_seconds
        if m.arrival_frame and m.gait != "stand":
            seg.arrival_frame = int(m.arrival_frame)
        _set_facing(seg, m)
    if end_facing is not None:
        kind, value = end_facing
        if kind == "yaw":
            ch.end_facing.yaw_rad = float(value)
        else:
            ch.end_facing.target.x_cm, ch.end_facing.target.z_cm = float(value[0]), float(value[1])
    ch.options.mode = contract.MODES[mode]
    ch.options.output_fps = int(output_fps)
    ch.options.foot_ik = bool(foot_ik)
    req = pb2.AnimateRequest(characters=[ch])
    if terrain is not None:
        req.terrain.CopyFrom(terrain)
    return req


def _set_facing(seg, mark: GaitMark) -> None:
    if mark.facing not in contract.FACINGS:
        raise ValueError(f"unknown facing '{mark.facing}': use one of {', '.join(contract.FACINGS)}")
    if mark.facing == "path":
        return
    if mark.facing == "target" and mark.facing_target_cm is None:
        raise ValueError("a segment facing a target needs the target: pick its object")
    seg.facing = contract.FACINGS[mark.facing]
    if mark.facing == "fixed":
        seg.facing_yaw_rad = float(mark.facing_yaw_rad)
    elif mark.facing == "target" and mark.facing_target_cm is not None:
        seg.facing_target.x_cm, seg.facing_target.z_cm = (float(c) for c in mark.facing_target_cm)


def mesh_terrain(pb2, vertices_cm: Sequence[float], indices: Sequence[int]):
    """A `Terrain` message holding a triangle mesh (flat `[V*3]` service cm, flat `[T*3]` indices)."""
    return pb2.Terrain(mesh=pb2.TriangleMesh(vertices_cm=vertices_cm, indices=indices))
