"""The scene-to-keys workflow of the add-on (as Maya's `pfnn_maya.workflow`): resolve and store the joint
map, read the scene into a request (`prepare_request`), and key a finished job's result
(`apply_result`). The operators call these; `session` runs the server call in between. Anything an
artist can fix is a ValueError (SceneError, MapError) whose text says what to do; the scene is changed
only by `apply_result`, after the server's result is complete.
"""

from __future__ import annotations

import dataclasses
import json

import bpy

from . import key_plan, keys, scene_read
from ._deps import SkeletonDef, pb2, quality, request_build, retarget

MARKER_PREFIX = "PFNN "  # timing markers this add-on places: "PFNN <row> <gait> end"


def store_joint_map(armature_obj, preset: str) -> str:
    """Resolve `preset` ("AUTO" or a preset name) on the armature's bones and save the map on it.
    Returns the preset used; MapError naming the missing bones."""
    rig = scene_read.rig_rest(armature_obj)
    joint_map, used = retarget.choose_map(
        SkeletonDef.bundled().names, rig.names, preset.lower(), rig_name=f"the armature '{armature_obj.name}'"
    )
    armature_obj[retarget.MAP_PROPERTY] = retarget.map_to_json(joint_map, used)
    return used


@dataclasses.dataclass
class Prepared:
    """What was read from the scene before the call."""

    armature_name: str
    first_frame: int
    request: object  # pb2.AnimateRequest
    terrain: object  # pb2.Terrain to upload (once per content) or None
    rig: retarget.Retarget  # the armature's rest pose and joint map
    preset: str
    segments: list = dataclasses.field(default_factory=list)  # (panel row, gait, start cm, end cm) as sent


def prepare_request(context, info=None, arm=None, source=None) -> Prepared:
    """Read the scene into a request; `info`: the server's ServerInfo when known (its output frame rates),
    else the contract's. Raises SceneError / MapError (ValueErrors) with the fix in the message.
    `arm`, `source`: another character and where its path, gait segments and end facing are (a crowd's
    per-character settings, `crowd`); default the panel's armature and settings."""
    s = context.scene.pfnn
    src = s if source is None else source
    arm = s.armature if arm is None else arm
    if arm is None:
        raise scene_read.SceneError("pick the character armature in the PFNN panel (or 'Create PFNN Character')")
    sk = SkeletonDef.bundled()
    names = sk.names
    rig_name = f"the armature '{arm.name}'"
    rest = scene_read.rig_rest(arm)
    joint_map, preset = retarget.choose_map(
        names, rest.names, (s.rig_preset if src is s else "AUTO").lower(), scene_read.stored_joint_map(arm), rig_name
    )
    rig = retarget.Retarget(sk, rest, joint_map, rig_name)
    if s.use_current_pose and any(joint_map.get(n) != n for n in names):
        raise scene_read.SceneError(
            f"'Start from current pose' needs the 31 PFNN joints; '{arm.name}' uses the "
            f"{preset} joint map: untick it (the character starts at the path start)"
        )
    depsgraph = context.evaluated_depsgraph_get()
    path = scene_read.path_xz_cm(src.path, depsgraph)
    terrain = None
    if s.terrain is not None:
        terrain = request_build.mesh_terrain(pb2, *scene_read.terrain_triangles_cm(s.terrain, depsgraph))
    pose = scene_read.pose_joint_positions_cm(arm, names, depsgraph) if s.use_current_pose else None
    fps = scene_read.output_fps(context.scene)
    first = context.scene.frame_current
    marks = scene_read.gait_marks(src, first)
    length = request_build.polyline_length(path)
    segments = [(i, m.gait, a, b) for i, m, a, b in request_build.marked_segments(marks, length)]
    request = request_build.build_animate_request(
        pb2,
        path,
        marks,
        character_id=arm.name,
        output_fps=int(fps) if fps == int(fps) else fps,
        mode=s.mode.lower(),
        foot_ik=s.foot_ik,
        joint_positions_cm=pose,
        scale=rig.scale,
        allowed_fps=request_build.output_fps(info),
        end_facing=scene_read.end_facing(src, path),
    )
    return Prepared(arm.name, first, request, terrain, rig, preset, segments)


def apply_result(context, prepared: Prepared, response) -> str:
    """Key the response's character onto the armature (one action, replacing an earlier result) and store
    the joint map it used; returns the report text. ValueError on an incomplete result."""
    arm = bpy.data.objects[prepared.armature_name]
    result = response.characters[0]
    _, _, o_scale = scene_read.object_transform(arm)
    frames = prepared.rig.solve(result)
    plan = key_plan.pose_keys(prepared.rig, frames, o_scale, first_frame=prepared.first_frame)
    keys.apply_keys(arm, frames.names, plan)
    if retarget.MAP_PROPERTY not in arm:
        rig = prepared.rig
        arm[retarget.MAP_PROPERTY] = retarget.map_to_json(
            {rig.sk.names[j]: rig.rig.names[b] for j, b in rig.joint_bone.items()}, prepared.preset
        )
    s = context.scene.pfnn
    s.result_frames, s.result_start = plan.frame_count, prepared.first_frame
    s.report_text = "\n".join(quality.report_lines(result.quality if result.HasField("quality") else None))
    place_markers(context.scene, prepared, result)
    text = (
        f"Keyed {plan.frame_count} frames ({prepared.first_frame}-{prepared.first_frame + plan.frame_count - 1}) "
        f"on '{arm.name}' ({prepared.preset} joint map, {len(frames.names)} bones)"
    )
    if result.warnings:
        text += "; server warnings: " + "; ".join(result.warnings)
    return text


def _crossing(progress_cm, distance_cm: float) -> int:
    """The first frame whose progress along the path `[F]` reaches `distance_cm` (within 1 cm)."""
    for f, d in enumerate(progress_cm):
        if d >= distance_cm - 1.0:
            return f
    return len(progress_cm) - 1


def place_markers(scene, prepared: Prepared, result) -> None:
    """A timeline marker at the end of every moving segment, named after its row and gait (earlier PFNN
    markers replaced); where they were put is kept to tell later which one the artist moved."""
    for m in [m for m in scene.timeline_markers if m.name.startswith(MARKER_PREFIX)]:
        scene.timeline_markers.remove(m)
    placed = {}
    for row, gait, _start, end in prepared.segments:
        if gait == "stand":
            continue
        name = f"{MARKER_PREFIX}{row + 1} {gait} end"
        frame = prepared.first_frame + _crossing(result.path_distance_cm, end)
        scene.timeline_markers.new(name, frame=frame)
        placed[name] = [frame, row]
    scene.pfnn.markers_json = json.dumps(placed)


def moved_markers(scene) -> list:
    """`(row, marker name, frame placed, frame now)` of the PFNN markers the artist moved."""
    placed = json.loads(scene.pfnn.markers_json or "{}")
    out = []
    for name, (frame, row) in placed.items():
        marker = scene.timeline_markers.get(name)
        if marker is not None and marker.frame != frame and row < len(scene.pfnn.segments):
            out.append((row, name, frame, marker.frame))
    return out
