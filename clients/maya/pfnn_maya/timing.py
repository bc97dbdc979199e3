"""Timing of a run, pure Python: where each moving segment's end was reached (the time-slider bookmarks),
the bookmarks the artist moved, and an arrival the gaits cannot make explained with the server's plan.
`prepared` is a `workflow.Prepared` (its request, start frame, scene fps and the gait row of each segment).
"""

from __future__ import annotations

import math

from pfnn_locomotion.client import RemoteError, contract
from pfnn_locomotion.proto import locomotion_pb2 as pb


def explain_arrival(client, prepared, err: RemoteError, timeout_s: float = 15.0) -> str:
    """An arrival the gaits cannot make, with the scene frames the server's plan (PlanAnimate) says that
    segment's end can be reached in (its arrival and the later ones left out, the earlier ones kept)."""
    ch = prepared.request.characters[0]
    index = next((k for k, seg in enumerate(ch.segments) if f"segments[{k}].arrival_frame" in (err.field or "")), -1)
    if index < 0:
        return str(err)
    trial = pb.AnimateRequest()
    trial.CopyFrom(prepared.request)
    for seg in trial.characters[0].segments[index:]:
        seg.arrival_frame = 0
    row = prepared.segment_rows[index]
    asked = prepared.start + ch.segments[index].arrival_frame * prepared.scene_fps / ch.options.output_fps
    try:
        plan = client.plan(trial, timeout=timeout_s).characters[0]
    except RemoteError:
        return f"gait row {row + 1} cannot arrive at frame {asked:g}: {err}. The scene is unchanged"
    seg = next(s for s in plan.segments if s.segment == index)
    to_scene = prepared.scene_fps / plan.fps
    lo, hi = prepared.start + seg.earliest_end_frame * to_scene, prepared.start + seg.latest_end_frame * to_scene
    gait = contract.GAIT_BY_VALUE.get(ch.segments[index].gait, "walk")
    return (
        f"gait row {row + 1} ({gait}) cannot arrive at frame {asked:g}: its end can be reached between frames "
        f"{math.ceil(lo):.0f} and {math.floor(hi):.0f} at the gaits' speeds; move the bookmark into that range or "
        f"change the gait. The scene is unchanged"
    )


def timing_marks(prepared, result, scene_frames) -> list:
    """(name, scene frame, gait row) of every moving segment's end: where the server measured its arrival for
    a constrained segment (the quality report's `reached_frame`), else where the root's progress reached it."""
    out = []
    progress = list(result.path_distance_cm)
    reached = {}
    if result.HasField("quality"):
        reached = {a.segment: a.reached_frame for a in result.quality.arrivals if a.reached_frame >= 0}
    for k, seg in enumerate(prepared.request.characters[0].segments):
        gait = contract.GAIT_BY_VALUE.get(seg.gait, "walk")
        if gait == "stand":
            continue
        row = prepared.segment_rows[k]
        if k in reached:
            frame = float(round(prepared.start + reached[k] * prepared.scene_fps / (result.fps or 60)))
        else:
            f = next((i for i, d in enumerate(progress) if d >= seg.end_cm - 1.0), len(progress) - 1)
            frame = scene_frames[min(f, len(scene_frames) - 1)]
        out.append((f"PFNN {row + 1} {gait} end", frame, row))
    return out


def moved_bookmarks(bookmarks, row_count: int) -> list:
    """`(row, name, frame placed, frame now)` of the bookmarks (`scene_read.read_bookmarks`) that were moved."""
    return [
        (row, name, placed, now)
        for _node, name, now, row, placed in bookmarks
        if abs(now - placed) > 1e-6 and 0 <= row < row_count
    ]
