"""PFNN Locomotion for Blender: draw a path, get keyed locomotion from the pfnn-locomotion service.

Operators, settings and add-on preferences. The scene is read by `scene_read`, keys are written by
`keying`, the character is built by `character`, the panel is `ui`, and the server calls run in
`session` (off the UI thread when invoked from the UI). All maths is in the shared `dcc_core`.
"""

from __future__ import annotations

import os

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from . import character, keying, scene_read, session, ui
from ._deps import dcc_core as core
from ._deps import pb2, retarget

DEFAULT_SERVER = "127.0.0.1:50051"
GAIT_ITEMS = [(g, g.title(), "") for g in core.GAIT_NAMES]
PRESET_ITEMS = [("AUTO", "Auto-detect", "Pick the preset that matches the most bone names")] + \
    [(name.upper(), label, f"The {label} bone names") for name, label in retarget.rig_presets.PRESET_LABELS.items()]
MODE_ITEMS = [("CONSTANT", "Constant", "Nearest of 50 precomputed phase bins (fastest)"),
              ("LINEAR", "Linear", "Linear interpolation between 10 phase bins"),
              ("CUBIC", "Cubic", "The exact cubic phase function (slowest, smoothest)")]


# ------------------------------------------------------------------------------------------ settings

class PFNN_Preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    server: StringProperty(name="Server", default=DEFAULT_SERVER,
                           description="host:port of the pfnn-locomotion server")
    token: StringProperty(name="Token", subtype="PASSWORD", default="",
                          description="Bearer token of the server (empty: the PFNN_TOKEN environment variable)")
    use_tls: BoolProperty(name="TLS", default=False, description="Connect with TLS")
    tls_ca: StringProperty(name="CA certificate", subtype="FILE_PATH", default="",
                           description="PEM certificate to trust (empty: the system's roots)")
    mesh_dir: StringProperty(name="Demo character folder", subtype="DIR_PATH", default="",
                             description="Folder with character_vertices.bin and character_triangles.bin "
                                         "from the PFNN release (empty: $PFNN_WEIGHTS)")

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "server")
        col.prop(self, "token")
        row = col.row()
        row.prop(self, "use_tls")
        sub = row.row()
        sub.enabled = self.use_tls
        sub.prop(self, "tls_ca", text="")
        col.prop(self, "mesh_dir")


def preferences(context):
    """The add-on preferences, or None when the add-on runs without being enabled (scripts)."""
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def current_connection(context) -> session.Connection:
    prefs = preferences(context)
    if prefs is None:
        return session.connection(os.environ.get("PFNN_SERVER", DEFAULT_SERVER))
    tls = (bpy.path.abspath(prefs.tls_ca) or True) if prefs.use_tls else None
    return session.connection(prefs.server.strip(), prefs.token or None, tls)


def mesh_dir(context):
    prefs = preferences(context)
    return core.find_character_mesh_dir(bpy.path.abspath(prefs.mesh_dir) if prefs and prefs.mesh_dir else None,
                                        os.environ.get("PFNN_WEIGHTS"))


class PFNN_GaitSegment(bpy.types.PropertyGroup):
    gait: EnumProperty(name="Gait", items=GAIT_ITEMS, default="WALK")
    start_unit: EnumProperty(name="Start unit", items=[("DISTANCE", "m", "Distance along the path in metres"),
                                                       ("PERCENT", "%", "Percentage of the path length")],
                             default="DISTANCE")
    start_m: FloatProperty(name="Start", min=0.0, default=0.0, unit="LENGTH",
                           description="Where along the path this gait starts")
    start_percent: FloatProperty(name="Start", min=0.0, max=100.0, default=0.0, subtype="PERCENTAGE")
    speed_scale: FloatProperty(name="Speed", min=0.5, max=1.5, default=1.0,
                               description="x the gait's natural speed")
    stand_seconds: FloatProperty(name="Seconds", min=0.0, default=2.0, description="How long to stand")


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


def load_map_rows(settings):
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
        for joint, bone, required in retarget.mapping_rows(stored["joints"], core.SkeletonDef.bundled().names):
            row = settings.map_rows.add()
            row.joint, row.bone, row.required = joint, bone, required
    finally:
        settings.map_loading = False


def store_joint_map(armature_obj, preset: str) -> str:
    """Resolve `preset` ("AUTO" or a preset name) on the armature's bones and save the map on it.
    Returns the preset used; MapError naming the missing bones."""
    rig = scene_read.rig_rest(armature_obj)
    joint_map, used = retarget.choose_map(core.SkeletonDef.bundled().names, rig.names, preset.lower(),
                                          rig_name=f"the armature '{armature_obj.name}'")
    armature_obj[retarget.MAP_PROPERTY] = retarget.map_to_json(joint_map, used)
    return used


def _armature_changed(self, context):
    load_map_rows(self)


def _preset_changed(self, context):
    if self.armature is None:
        return
    try:
        store_joint_map(self.armature, self.rig_preset)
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


class PFNN_Settings(bpy.types.PropertyGroup):
    armature: PointerProperty(name="Character", type=bpy.types.Object, poll=_is_armature, update=_armature_changed,
                              description="The armature to animate: the PFNN character or your own rig "
                                          "(Mixamo, HumanIK, Rigify, Unreal names, or any with a joint map)")
    rig_preset: EnumProperty(name="Rig", items=PRESET_ITEMS, default="AUTO", update=_preset_changed,
                             description="Bone names of the rig: choosing one saves its joint map on the armature")
    map_rows: CollectionProperty(type=PFNN_MapRow)
    map_index: IntProperty(default=0)
    map_loading: BoolProperty(default=False, options={"SKIP_SAVE"})
    path: PointerProperty(name="Path", type=bpy.types.Object, poll=_is_curve,
                          description="The curve the character follows (Bezier, NURBS or poly)")
    terrain: PointerProperty(name="Terrain", type=bpy.types.Object, poll=_is_mesh,
                             description="Ground mesh (empty: flat ground at height 0)")
    segments: CollectionProperty(type=PFNN_GaitSegment)
    segment_index: IntProperty(default=0)
    mode: EnumProperty(name="Mode", items=MODE_ITEMS, default="CONSTANT")
    foot_ik: BoolProperty(name="Foot IK", default=True, description="Plant the feet on the terrain")
    use_current_pose: BoolProperty(name="Start from current pose", default=False,
                                   description="Send the character's current pose as the first frame "
                                               "(else it starts in the rest pose at the path start)")
    result_frames: IntProperty(name="Result frames", default=0)
    result_start: IntProperty(name="Result start", default=0)


# ----------------------------------------------------------------------------------------- operators

class PFNN_OT_create_character(bpy.types.Operator):
    """Add the 31-joint PFNN character in its rest pose at the 3D cursor"""
    bl_idname = "pfnn.create_character"
    bl_label = "Create PFNN Character"
    bl_options = {"REGISTER", "UNDO"}

    with_mesh: BoolProperty(name="With demo mesh", default=True,
                            description="Bind the PFNN demo character mesh (skinned) to the armature")

    def execute(self, context):
        if context.object is not None and context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        skeleton, source = core.SkeletonDef.bundled(), "bundled"
        try:
            skeleton, source = current_connection(context).skeleton(timeout=2.0), "server"
        except Exception:  # noqa: BLE001 -- no server needed to build the rig: the bundled one is the same
            pass
        arm = character.create_armature(context, skeleton, tuple(context.scene.cursor.location))
        message = f"Created '{arm.name}' ({len(skeleton.names)} bones, {source} skeleton)"
        if self.with_mesh:
            directory = mesh_dir(context)
            if directory is None:
                self.report({"WARNING"}, message + "; demo mesh not found: set its folder in Preferences > "
                            "Add-ons > PFNN Locomotion (or PFNN_WEIGHTS)")
                message = ""
            else:
                try:
                    character.create_skinned_mesh(context, arm, core.load_character_mesh(directory), skeleton)
                    message += " with the skinned demo mesh"
                except (OSError, ValueError) as err:
                    self.report({"WARNING"}, f"{message}; demo mesh not loaded: {err}")
                    message = ""
        settings = context.scene.pfnn
        if settings.armature is None:
            settings.armature = arm
        if message:
            self.report({"INFO"}, message)
        return {"FINISHED"}


class PFNN_OT_segment_add(bpy.types.Operator):
    """Add a gait segment starting where the last one starts"""
    bl_idname = "pfnn.segment_add"
    bl_label = "Add Gait Segment"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        s = context.scene.pfnn
        seg = s.segments.add()
        if len(s.segments) > 1:
            prev = s.segments[-2]
            seg.start_unit, seg.start_m, seg.start_percent = prev.start_unit, prev.start_m, prev.start_percent
        s.segment_index = len(s.segments) - 1
        return {"FINISHED"}


class PFNN_OT_segment_remove(bpy.types.Operator):
    """Remove the selected gait segment"""
    bl_idname = "pfnn.segment_remove"
    bl_label = "Remove Gait Segment"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return len(context.scene.pfnn.segments) > 0

    def execute(self, context):
        s = context.scene.pfnn
        s.segments.remove(s.segment_index)
        s.segment_index = max(0, min(s.segment_index, len(s.segments) - 1))
        return {"FINISHED"}


class PFNN_OT_check_server(bpy.types.Operator):
    """Ask the server for its version, gaits and limits"""
    bl_idname = "pfnn.check_server"
    bl_label = "Check Server"

    def execute(self, context):
        conn = current_connection(context)
        try:
            info = conn.server_info(timeout=5.0)
        except Exception as err:  # noqa: BLE001
            self.report({"ERROR"}, session.explain(err, conn.target))
            return {"CANCELLED"}
        self.report({"INFO"}, f"{conn.target}: pfnn-locomotion {info.version}, gaits "
                    f"{', '.join(g.name for g in info.gaits)}, up to {info.limits.max_frames} frames")
        return {"FINISHED"}


class PFNN_OT_detect_rig_map(bpy.types.Operator):
    """Match the network's joints to the armature's bones by the chosen preset (or auto-detect) and save
    the joint map on the armature"""
    bl_idname = "pfnn.detect_rig_map"
    bl_label = "Detect Joint Map"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene.pfnn.armature is not None

    def execute(self, context):
        s = context.scene.pfnn
        try:
            used = store_joint_map(s.armature, s.rig_preset)
        except ValueError as err:
            self.report({"ERROR"}, f"{err}. The scene is unchanged")
            return {"CANCELLED"}
        load_map_rows(s)
        mapped = sum(1 for r in s.map_rows if r.bone)
        self.report({"INFO"}, f"'{s.armature.name}': {used} preset, {mapped} of {len(s.map_rows)} joints mapped")
        return {"FINISHED"}


class _Prepared:
    """What the operator read from the scene before the call."""

    def __init__(self, armature, first_frame, request, terrain, rig, preset):
        self.armature_name = armature.name
        self.first_frame = first_frame
        self.request = request
        self.terrain = terrain
        self.rig = rig          # retarget.Retarget of the armature's rest pose and joint map
        self.preset = preset


def prepare_request(context) -> _Prepared:
    """Read the scene into a request. Raises SceneError / ValueError with the fix in the message."""
    s = context.scene.pfnn
    arm = s.armature
    if arm is None:
        raise scene_read.SceneError("pick the character armature in the PFNN panel (or 'Create PFNN Character')")
    sk = core.SkeletonDef.bundled()
    names = sk.names
    rig_name = f"the armature '{arm.name}'"
    rest = scene_read.rig_rest(arm)
    joint_map, preset = retarget.choose_map(names, rest.names, s.rig_preset.lower(),
                                            scene_read.stored_joint_map(arm), rig_name)
    rig = retarget.Retarget(sk, rest, joint_map, rig_name)
    if s.use_current_pose and any(joint_map.get(n) != n for n in names):
        raise scene_read.SceneError(f"'Start from current pose' needs the 31 PFNN joints; '{arm.name}' uses the "
                                    f"{preset} joint map: untick it (the character starts at the path start)")
    depsgraph = context.evaluated_depsgraph_get()
    path = scene_read.path_xz_cm(s.path, depsgraph)
    terrain = None
    if s.terrain is not None:
        terrain = core.mesh_terrain(pb2, *scene_read.terrain_triangles_cm(s.terrain, depsgraph))
    pose = scene_read.pose_joint_positions_cm(arm, names, depsgraph) if s.use_current_pose else None
    fps = scene_read.output_fps(context.scene)
    request = core.build_animate_request(pb2, path, scene_read.gait_marks(s), character_id=arm.name,
                                         output_fps=int(fps) if fps == int(fps) else fps, mode=s.mode,
                                         foot_ik=s.foot_ik, joint_positions_cm=pose, scale=rig.scale)
    return _Prepared(arm, context.scene.frame_current, request, terrain, rig, preset)


def apply_result(context, prepared: _Prepared, job: session.AnimateJob) -> str:
    """Key the job's result onto the armature; returns the report text."""
    arm = bpy.data.objects[prepared.armature_name]
    result = job.response.characters[0]
    _, _, o_scale = scene_read.object_transform(arm)
    frames = prepared.rig.solve(result)
    keys = prepared.rig.blender_keys(frames, o_scale, first_frame=prepared.first_frame)
    keying.apply_keys(arm, frames.names, keys)
    if retarget.MAP_PROPERTY not in arm:
        rig = prepared.rig
        arm[retarget.MAP_PROPERTY] = retarget.map_to_json(
            {rig.sk.names[j]: rig.rig.names[b] for j, b in rig.joint_bone.items()}, prepared.preset)
    s = context.scene.pfnn
    s.result_frames, s.result_start = keys.frame_count, prepared.first_frame
    text = (f"Keyed {keys.frame_count} frames ({prepared.first_frame}-{prepared.first_frame + keys.frame_count - 1}) "
            f"on '{arm.name}' ({prepared.preset} joint map, {len(frames.names)} bones)")
    if result.warnings:
        text += "; server warnings: " + "; ".join(result.warnings)
    return text


class PFNN_OT_animate_along_path(bpy.types.Operator):
    """Send the path, terrain and character to the PFNN server and key the locomotion it returns
    (Esc cancels)"""
    bl_idname = "pfnn.animate_along_path"
    bl_label = "Animate Along Path"
    bl_options = {"REGISTER", "UNDO"}

    _job = None
    _prepared = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return ui.RUNNING["job"] is None and context.scene.pfnn.armature is not None

    def _prepare(self, context):
        try:
            self._prepared = prepare_request(context)
        except ValueError as err:  # SceneError is a ValueError
            self.report({"ERROR"}, f"{err}. The scene is unchanged")
            return False
        self._job = session.AnimateJob(current_connection(context), self._prepared.request,
                                       self._prepared.terrain)
        return True

    def _finish(self, context):
        job = self._job
        if job.error is not None:
            self.report({"ERROR"} if getattr(job.error, "code", "") != "CANCELLED" else {"WARNING"},
                        job.message())
            return {"CANCELLED"}
        try:
            self.report({"INFO"}, apply_result(context, self._prepared, job))
        except (ValueError, KeyError) as err:
            self.report({"ERROR"}, f"Could not key the result: {err}")
            return {"CANCELLED"}
        return {"FINISHED"}

    def execute(self, context):
        """Synchronous: scripts and headless runs (the same job, on this thread)."""
        if not self._prepare(context):
            return {"CANCELLED"}
        self._job.run()
        return self._finish(context)

    def invoke(self, context, event):
        if not self._prepare(context):
            return {"CANCELLED"}
        wm = context.window_manager
        ui.RUNNING["job"] = self._job.start()
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _cleanup(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        ui.RUNNING["job"] = None
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        ui.redraw(context)

    def modal(self, context, event):
        step = session.modal_step(self._job, event.type, event.value)
        if step == "pass":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(self._job.fraction)
        if context.workspace is not None:
            context.workspace.status_text_set(
                f"PFNN: {self._job.frames_done}/{self._job.frames_total or '?'} frames (Esc to cancel)")
        ui.redraw(context)
        if step == "wait":
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        return self._finish(context)

    def cancel(self, context):
        self._job.cancel()
        self._cleanup(context)


classes = (PFNN_Preferences, PFNN_GaitSegment, PFNN_MapRow, PFNN_Settings, PFNN_OT_create_character,
           PFNN_OT_segment_add, PFNN_OT_segment_remove, PFNN_OT_check_server, PFNN_OT_detect_rig_map,
           PFNN_OT_animate_along_path) + ui.classes


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.pfnn = PointerProperty(type=PFNN_Settings)


def unregister():
    del bpy.types.Scene.pfnn
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    session.close_all()
