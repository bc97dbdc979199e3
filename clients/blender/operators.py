"""The add-on's operators: create the character, edit the gait segments, check the server, detect the
joint map, and animate along the path (modal with progress from the UI, synchronous from scripts). Each
reports what happened or what to fix; the work is in `workflow`, `character` and `session`."""

from __future__ import annotations

import contextlib

import bpy
from bpy.props import BoolProperty

from . import character, demo_mesh, session, ui, workflow
from ._deps import SkeletonDef
from .settings import current_connection, load_map_rows, mesh_dir


class PFNN_OT_create_character(bpy.types.Operator):
    """Add the 31-joint PFNN character in its rest pose at the 3D cursor"""

    bl_idname = "pfnn.create_character"
    bl_label = "Create PFNN Character"
    bl_options = {"REGISTER", "UNDO"}

    with_mesh: BoolProperty(
        name="With demo mesh", default=True, description="Bind the PFNN demo character mesh (skinned) to the armature"
    )

    def execute(self, context):
        if context.object is not None and context.object.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        skeleton, source = SkeletonDef.bundled(), "bundled"
        # no server needed to build the rig: the bundled skeleton is the same
        with contextlib.suppress(Exception):
            skeleton, source = current_connection(context).skeleton(timeout=2.0), "server"
        arm = character.create_armature(context, skeleton, tuple(context.scene.cursor.location))
        message = f"Created '{arm.name}' ({len(skeleton.names)} bones, {source} skeleton)"
        if self.with_mesh:
            directory = mesh_dir(context)
            if directory is None:
                self.report(
                    {"WARNING"},
                    message + "; demo mesh not found: set its folder in Preferences > "
                    "Add-ons > PFNN Locomotion (or PFNN_WEIGHTS)",
                )
                message = ""
            else:
                try:
                    character.create_skinned_mesh(context, arm, demo_mesh.load_character_mesh(directory), skeleton)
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
        self.report(
            {"INFO"},
            f"{conn.target}: pfnn-locomotion {info.version}, gaits "
            f"{', '.join(g.name for g in info.gaits)}, up to {info.limits.max_frames} frames",
        )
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
            used = workflow.store_joint_map(s.armature, s.rig_preset)
        except ValueError as err:
            self.report({"ERROR"}, session.explain(err, current_connection(context).target))
            return {"CANCELLED"}
        load_map_rows(s)
        mapped = sum(1 for r in s.map_rows if r.bone)
        self.report({"INFO"}, f"'{s.armature.name}': {used} preset, {mapped} of {len(s.map_rows)} joints mapped")
        return {"FINISHED"}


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
        conn = current_connection(context)
        try:
            self._prepared = workflow.prepare_request(context, conn.cached_info())
        except ValueError as err:  # SceneError and MapError are ValueErrors
            self.report({"ERROR"}, session.explain(err, conn.target))
            return False
        self._job = session.AnimateJob(conn, self._prepared.request, self._prepared.terrain)
        return True

    def _the_job(self) -> session.AnimateJob:
        assert self._job is not None, "_prepare() makes the job first"
        return self._job

    def _finish(self, context):
        job = self._the_job()
        prepared = self._prepared
        assert prepared is not None, "_prepare() reads the scene first"
        if job.error is not None:
            self.report({"ERROR"} if getattr(job.error, "code", "") != "CANCELLED" else {"WARNING"}, job.message())
            return {"CANCELLED"}
        try:
            self.report({"INFO"}, workflow.apply_result(context, prepared, job.response))
        except (ValueError, KeyError) as err:
            self.report({"ERROR"}, f"Could not key the result: {err}")
            return {"CANCELLED"}
        return {"FINISHED"}

    def execute(self, context):
        """Synchronous: scripts and headless runs (the same job, on this thread)."""
        if not self._prepare(context):
            return {"CANCELLED"}
        self._the_job().run()
        return self._finish(context)

    def invoke(self, context, event):
        if not self._prepare(context):
            return {"CANCELLED"}
        wm = context.window_manager
        ui.RUNNING["job"] = self._the_job().start()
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
        job = self._the_job()
        step = session.modal_step(job, event.type, event.value)
        if step == "pass":
            return {"PASS_THROUGH"}
        context.window_manager.progress_update(job.fraction)
        if context.workspace is not None:
            context.workspace.status_text_set(
                f"PFNN: {job.frames_done}/{job.frames_total or '?'} frames (Esc to cancel)"
            )
        ui.redraw(context)
        if step == "wait":
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        return self._finish(context)

    def cancel(self, context):
        self._the_job().cancel()
        self._cleanup(context)


classes = (
    PFNN_OT_create_character,
    PFNN_OT_segment_add,
    PFNN_OT_segment_remove,
    PFNN_OT_check_server,
    PFNN_OT_detect_rig_map,
    PFNN_OT_animate_along_path,
)
