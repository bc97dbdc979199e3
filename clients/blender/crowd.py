"""A crowd in one request (issue 18): every selected PFNN character with its own path curve and gait segments,
animated by one call, keyed in one undo step, with the avoidance report in the panel.

Each armature keeps its own settings on the object (`Object.pfnn_char`: path, segments, end facing, avoidance
priority and radius). The panel's character (`Scene.pfnn.armature`) uses the panel's path and segments while
its own path is empty, so the single-character flow is the crowd of one it always was. What the crowd shares
is the scene's: terrain, mode, foot IK, start frame and frame rate (`Scene.pfnn`), avoidance on/off and the
corridor (`Scene.pfnn_crowd`). Keying is all or nothing: every character's keys are computed before the
first is written, so an error names the character and leaves the scene unchanged.
"""

from __future__ import annotations

import dataclasses

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import character, key_plan, keys, scene_read, session, workflow
from ._deps import crowd_report, pb2, retarget
from .settings import END_FACING_ITEMS, PFNN_GaitSegment, _is_curve


class PFNN_CharacterSettings(bpy.types.PropertyGroup):
    """One character's own settings in a crowd (on its armature object)."""

    path: PointerProperty(
        name="Path",
        type=bpy.types.Object,
        poll=_is_curve,
        description="The curve this character follows in a crowd (empty on the panel's character: the panel's path)",
    )
    segments: CollectionProperty(type=PFNN_GaitSegment)
    segment_index: IntProperty(default=0)
    end_facing: EnumProperty(name="End facing", items=END_FACING_ITEMS, default="NONE")
    end_facing_target: PointerProperty(name="End target", type=bpy.types.Object)
    avoid_priority: IntProperty(
        name="Priority",
        default=0,
        description="Avoidance: the higher keeps its way, the lower gives way (equal: the later in the crowd yields)",
    )
    avoid_radius_cm: FloatProperty(
        name="Radius (cm)",
        default=0.0,
        min=0.0,
        max=500.0,
        description="Body radius for avoidance in world cm (0: 30 cm x the character's scale)",
    )


class PFNN_CrowdSettings(bpy.types.PropertyGroup):
    avoidance: BoolProperty(
        name="Avoidance",
        default=True,
        description="Characters give way to each other along their own paths (slow down or wait, then go on)",
    )
    corridor_cm: FloatProperty(
        name="Corridor (cm)",
        default=0.0,
        min=0.0,
        max=500.0,
        description="Sideways give for head-on meetings on the same path (0: none)",
    )
    report_text: StringProperty(name="Avoidance report", default="", description="The last crowd's avoidance report")


classes = (PFNN_CharacterSettings, PFNN_CrowdSettings)


def register():
    bpy.types.Object.pfnn_char = PointerProperty(type=PFNN_CharacterSettings)
    bpy.types.Scene.pfnn_crowd = PointerProperty(type=PFNN_CrowdSettings)


def unregister():
    del bpy.types.Scene.pfnn_crowd
    del bpy.types.Object.pfnn_char


def is_pfnn_character(context, obj) -> bool:
    """A PFNN character: an armature made by the add-on, one with a joint map stored, or the panel's."""
    return (
        obj is not None
        and obj.type == "ARMATURE"
        and (character.ARMATURE_TAG in obj or retarget.MAP_PROPERTY in obj or obj == context.scene.pfnn.armature)
    )


def crowd_characters(context) -> list:
    """The selected PFNN characters, by name (the request's order)."""
    return sorted((o for o in context.selected_objects if is_pfnn_character(context, o)), key=lambda o: o.name)


def source_of(context, arm):
    """Where `arm`'s path, segments and end facing are: its own settings, or the panel's for the panel's
    character while its own path is empty."""
    own = arm.pfnn_char
    if own.path is None and arm == context.scene.pfnn.armature:
        return context.scene.pfnn
    return own


@dataclasses.dataclass
class CrowdPrepared:
    """The crowd read from the scene: each character's `workflow.Prepared` and the one request."""

    characters: list
    request: object  # pb2.AnimateRequest with every character
    terrain: object  # pb2.Terrain to upload or None

    @property
    def names(self) -> list:
        return [p.armature_name for p in self.characters]


def prepare_crowd(context, info=None) -> CrowdPrepared:
    """Every selected PFNN character into one request. SceneError naming the character and what to fix."""
    arms = crowd_characters(context)
    if not arms:
        raise scene_read.SceneError("select the PFNN characters to animate (armatures, each with its own path)")
    prepared = []
    for arm in arms:
        src = source_of(context, arm)
        if src.path is None:
            raise scene_read.SceneError(
                f"character '{arm.name}' has no path: make it active and pick its curve in PFNN > Crowd"
            )
        try:
            prepared.append(workflow.prepare_request(context, info, arm=arm, source=src))
        except ValueError as err:
            raise scene_read.SceneError(f"character '{arm.name}': {err}") from None
    crowd = context.scene.pfnn_crowd
    request = crowd_report.combine_requests(
        pb2,
        [p.request for p in prepared],
        avoidance=crowd.avoidance,
        corridor_cm=crowd.corridor_cm,
        priorities=[a.pfnn_char.avoid_priority for a in arms],
        radii=[a.pfnn_char.avoid_radius_cm for a in arms],
    )
    return CrowdPrepared(prepared, request, prepared[0].terrain)


def explain(err: BaseException, target: str, crowd: CrowdPrepared) -> str:
    return crowd_report.explain_crowd_error(err, target, session.SETTINGS_HINT, crowd.names)


def apply_crowd(context, crowd: CrowdPrepared, response) -> str:
    """Key every character of the response (all computed first: an error keys nothing) and keep the
    avoidance report for the panel. Returns what to report; ValueError naming the character."""
    by_id = {r.id: r for r in response.characters}
    work = []
    for p in crowd.characters:
        result = by_id.get(p.armature_name)
        if result is None:
            raise ValueError(f"the server sent no result for '{p.armature_name}': run again")
        arm = bpy.data.objects[p.armature_name]
        try:
            _, _, o_scale = scene_read.object_transform(arm)
            frames = p.rig.solve(result)
            plan_keys = key_plan.pose_keys(p.rig, frames, o_scale, first_frame=p.first_frame)
        except ValueError as err:
            raise ValueError(f"character '{arm.name}': {err}") from None
        work.append((p, arm, frames, plan_keys))
    for p, arm, frames, plan_keys in work:
        keys.apply_keys(arm, frames.names, plan_keys)
        if retarget.MAP_PROPERTY not in arm:
            rig = p.rig
            arm[retarget.MAP_PROPERTY] = retarget.map_to_json(
                {rig.sk.names[j]: rig.rig.names[b] for j, b in rig.joint_bone.items()}, p.preset
            )
    report = crowd_report.avoidance_report(crowd.request, response)  # delays: each result's quality report
    lines = crowd_report.report_lines(report)
    context.scene.pfnn_crowd.report_text = "\n".join(lines)
    longest = max(pk.frame_count for *_, pk in work)
    first = crowd.characters[0].first_frame
    return f"Keyed {len(work)} characters ({first}-{first + longest - 1}, one undo step): {lines[0]}"
