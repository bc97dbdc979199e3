"""What the add-on holds (Blender properties): the add-on preferences (server, token, TLS, demo mesh
folder), the scene's PFNN settings the panel edits, and the panel's view of the armature's joint map.
The choices offered (gaits, phase modes, speed range) are the contract's."""

from __future__ import annotations

import os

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

from . import scene_read, session, workflow
from ._deps import SkeletonDef, contract, retarget
from .demo_mesh import find_character_mesh_dir

DEFAULT_SERVER = "127.0.0.1:50051"
# Enum identifiers are the contract's names in upper case (as saved in .blend files); `.lower()` gives the name.
GAIT_ITEMS = [(g.upper(), g.title(), "") for g in contract.GAITS]
_MODE_HELP = {
    "constant": "Nearest of 50 precomputed phase bins (fastest)",
    "linear": "Linear interpolation between 10 phase bins",
    "cubic": "The exact cubic phase function (slowest, smoothest)",
}
FACING_ITEMS = [
    ("PATH", "Along path", "Face the way the path goes"),
    ("FIXED", "Fixed", "Keep one direction while following the path (strafe)"),
    ("BACKWARD", "Backward", "Walk backwards along the path (walk and crouch)"),
    ("TARGET", "Target", "Keep facing an object while moving"),
]
END_FACING_ITEMS = [
    ("NONE", "None", "Stop facing the way it arrives"),
    ("OBJECT", "Object", "Turn in place at the end to face an object"),
    ("CURVE_END", "Curve end", "Turn in place at the end to face along the curve's last direction"),
]
MODE_ITEMS = [(m.upper(), m.title(), _MODE_HELP.get(m, "")) for m in contract.MODES]
PRESET_ITEMS = [("AUTO", "Auto-detect", "Pick the preset that matches the most bone names")] + [
    (name.upper(), label, f"The {label} bone names") for name, label in retarget.rig_presets.PRESET_LABELS.items()
]


class PFNN_Preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    server: StringProperty(name="Server", default=DEFAULT_SERVER, description="host:port of the pfnn-locomotion server")
    token: StringProperty(
        name="Token",
        subtype="PASSWORD",
        default="",
        description="Bearer token of the server (empty: the PFNN_TOKEN environment variable)",
    )
    use_tls: BoolProperty(name="TLS", default=False, description="Connect with TLS")
    tls_ca: StringProperty(
        name="CA certificate",
        subtype="FILE_PATH",
        default="",
        description="PEM certificate to trust (empty: the system's roots)",
    )
    allow_insecure_token: BoolProperty(
        name="Allow token without TLS",
        default=False,
        description="Send the token in clear to a server on another machine (anyone on the network can read "
        "it). Off: a token goes without TLS only to this machine",
    )
    mesh_dir: StringProperty(
        name="Demo character folder",
        subtype="DIR_PATH",
        default="",
        description="Folder with character_vertices.bin and character_triangles.bin "
        "from the PFNN release (empty: $PFNN_WEIGHTS)",
    )

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "server")
        col.prop(self, "token")
        row = col.row()
        row.prop(self, "use_tls")
        sub = row.row()
        sub.enabled = self.use_tls
        sub.prop(self, "tls_ca", text="")
        col.prop(self, "allow_insecure_token")
        if (self.token or os.environ.get("PFNN_TOKEN")) and not self.use_tls:
            reach = "to any server (allowed above)" if self.allow_insecure_token else "only to this machine"
            col.label(text=f"No TLS: the token is sent in clear, {reach}", icon="ERROR")
        col.prop(self, "mesh_dir")


def preferences(context):
    """The add-on preferences, or None when the add-on runs without being enabled (scripts)."""
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def current_connection(context) -> session.Connection:
    """The cached connection to the server the preferences name ($PFNN_SERVER when not enabled)."""
    prefs = preferences(context)
    if prefs is None:
        return session.connection(os.environ.get("PFNN_SERVER", DEFAULT_SERVER))
    tls = (bpy.path.abspath(prefs.tls_ca) or True) if prefs.use_tls else None
    return session.connection(prefs.server.strip(), prefs.token or None, tls, prefs.allow_insecure_token)


def mesh_dir(context):
    """The folder holding the demo character mesh (preferences, then $PFNN_WEIGHTS), or None."""
    prefs = preferences(context)
    return find_character_mesh_dir(
        bpy.path.abspath(prefs.mesh_dir) if prefs and prefs.mesh_dir else None, os.environ.get("PFNN_WEIGHTS")
    )


class PFNN_GaitSegment(bpy.types.PropertyGroup):
    gait: EnumProperty(name="Gait", items=GAIT_ITEMS, default="WALK")
    start_unit: EnumProperty(
        name="Start unit",
        items=[
            ("DISTANCE", "m", "Distance along the path in metres"),
            ("PERCENT", "%", "Percentage of the path length"),
        ],
        default="DISTANCE",
    )
    start_m: FloatProperty(
        name="Start", min=0.0, default=0.0, unit="LENGTH", description="Where along the path this gait starts"
    )
    start_percent: FloatProperty(name="Start", min=0.0, max=100.0, default=0.0, subtype="PERCENTAGE")
    speed_scale: FloatProperty(
        name="Speed",
        min=contract.USER_SPEED_SCALE_RANGE[0],
        max=contract.USER_SPEED_SCALE_RANGE[1],
        default=1.0,
        description="x the gait's natural speed",
    )
    stand_seconds: FloatProperty(name="Seconds", min=0.0, default=2.0, description="How long to stand")
    arrival_frame: IntProperty(
        name="Arrive at",
        default=0,
        min=0,
        description="Scene frame at which the character reaches this segment's end (0: as fast as the gait "
        "goes); moving its timing marker sets it",
    )
    facing: EnumProperty(name="Facing", items=FACING_ITEMS, default="PATH")
    facing_yaw: FloatProperty(
        name="Facing direction",
        subtype="ANGLE",
        default=0.0,
        description="Fixed facing: the direction to keep, turned about Z from -Y (the character's rest facing)",
    )
    facing_target: PointerProperty(
        name="Target", type=bpy.types.Object, description="Face this object (an empty, the camera, a prop...)"
    )


class PFNN_MapRow(bpy.types.PropertyGroup):
    """One network joint of the armature's joint map, as the panel lists it."""

    joint: StringProperty(name="Joint")
    required: BoolProperty(name="Required")

    def _write(self, context):
        s = context.scene.pfnn
        if s.armature is not None and not s.map_loading:
            rows = {r.joint: r.bone for r in s.map_rows if r.bone}
            s.armature[retarget.MAP_PROPERTY] = retarget.map_to_json(rows, "custom")

    bone: StringProperty(name="Bone", update=_write, description="The rig bone that takes this network joint")


def load_map_rows(settings) -> None:
    """Fill the panel's map list from the armature's stored map (empty when there is none)."""
    settings.map_loading = True
    try:
        settings.map_rows.clear()
        arm = settings.armature
        stored = None
        if arm is not None and arm.type == "ARMATURE":
            try:
                stored = scene_read.stored_joint_map(arm)
            except ValueError:
                stored = None
        if stored is None:
            return
        for joint, bone, required in retarget.mapping_rows(stored["joints"], SkeletonDef.bundled().names):
            row = settings.map_rows.add()
            row.joint, row.bone, row.required = joint, bone, required
    finally:
        settings.map_loading = False


def _armature_changed(self, context):
    load_map_rows(self)


def _preset_changed(self, context):
    if self.armature is None:
        return
    try:
        workflow.store_joint_map(self.armature, self.rig_preset)
    except ValueError:
        if retarget.MAP_PROPERTY in self.armature:
            del self.armature[retarget.MAP_PROPERTY]
    load_map_rows(self)


def _is_armature(_self, obj):
    return obj.type == "ARMATURE"


def _is_curve(_self, obj):
    return obj.type == "CURVE"


def _is_mesh(_self, obj):
    return obj.type == "MESH"


def add_segment(owner) -> None:
    """Append a gait segment to `owner` (the panel's settings or a character's own), starting where the last
    one starts, and select it."""
    seg = owner.segments.add()
    if len(owner.segments) > 1:
        prev = owner.segments[-2]
        seg.start_unit, seg.start_m, seg.start_percent = prev.start_unit, prev.start_m, prev.start_percent
    owner.segment_index = len(owner.segments) - 1


def remove_segment(owner) -> None:
    """Remove `owner`'s selected gait segment and keep the selection in range."""
    owner.segments.remove(owner.segment_index)
    owner.segment_index = max(0, min(owner.segment_index, len(owner.segments) - 1))


class PFNN_Settings(bpy.types.PropertyGroup):
    armature: PointerProperty(
        name="Character",
        type=bpy.types.Object,
        poll=_is_armature,
        update=_armature_changed,
        description="The armature to animate: the PFNN character or your own rig "
        "(Mixamo, HumanIK, Rigify, Unreal names, or any with a joint map)",
    )
    rig_preset: EnumProperty(
        name="Rig",
        items=PRESET_ITEMS,
        default="AUTO",
        update=_preset_changed,
        description="Bone names of the rig: choosing one saves its joint map on the armature",
    )
    map_rows: CollectionProperty(type=PFNN_MapRow)
    map_index: IntProperty(default=0)
    map_loading: BoolProperty(default=False, options={"SKIP_SAVE"})
    path: PointerProperty(
        name="Path",
        type=bpy.types.Object,
        poll=_is_curve,
        description="The curve the character follows (Bezier, NURBS or poly)",
    )
    terrain: PointerProperty(
        name="Terrain", type=bpy.types.Object, poll=_is_mesh, description="Ground mesh (empty: flat ground at height 0)"
    )
    segments: CollectionProperty(type=PFNN_GaitSegment)
    segment_index: IntProperty(default=0)
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default="CONSTANT")
    foot_ik: BoolProperty(name="Foot IK", default=True, description="Plant the feet on the terrain")
    use_current_pose: BoolProperty(
        name="Start from current pose",
        default=False,
        description="Send the character's current pose as the first frame "
        "(else it starts in the rest pose at the path start)",
    )
    end_facing: EnumProperty(name="End facing", items=END_FACING_ITEMS, default="NONE")
    end_facing_target: PointerProperty(name="End target", type=bpy.types.Object)
    live: BoolProperty(
        name="Live",
        default=False,
        description="Re-animate in the background about 150 ms after the path, a segment, a facing, the terrain "
        "or a PFNN timing marker changes (one undo step per update)",
    )
    result_frames: IntProperty(name="Result frames", default=0)
    result_start: IntProperty(name="Result start", default=0)
    report_text: StringProperty(name="Quality report", default="", description="The last result's quality report")
    markers_json: StringProperty(default="", description="Timing markers as placed: {name: [frame, segment]}")
    live_message: StringProperty(default="", options={"SKIP_SAVE"}, description="Why the last live update failed")
    estimate_key: StringProperty(default="", options={"SKIP_SAVE"})
    estimate_frames: IntProperty(default=0, options={"SKIP_SAVE"})
    estimate_tolerance: IntProperty(default=0, options={"SKIP_SAVE"})


classes = (PFNN_Preferences, PFNN_GaitSegment, PFNN_MapRow, PFNN_Settings)
