"""The add-on's operators: create the character, edit the gait segments, check the server, detect the
joint map, and animate along the path (modal with progress from the UI, synchronous from scripts). Each
reports what happened or what to fix; the work is in `workflow`, `character` and `session`."""

from __future__ import annotations

import contextlib

import bpy
from bpy.props import BoolProperty

from . import character, demo_mesh, keys, session, ui, workflow
from ._deps import SkeletonDef
from .settings import add_segment, current_connection, load_map_rows, mesh_dir, remove_segment


def store_estimate(settings, request, plan) -> None:
    """Keep the server's plan of `request` for the panel (its frame count and how exact it is)."""
    settings.estimate_key = session.request_key(request)
    settings.estimate_frames = plan.characters[0].frame_count
    settings.estimate_tolerance = plan.characters[0].frame_tolerance


def animate_now(context) -> tuple[bool, str]:
    """Read the scene, call the server and key the result, on this thread: (done, what to report)."""
    conn = current_connection(context)
    try:
        prepared = workflow.prepare_request(context, conn.cached_info())
    except ValueError as err:  # SceneError and MapError are ValueErrors
        return False, session.explain(err, conn.target)
    job = session.AnimateJob(conn, prepared.request, prepared.terrain).run()
    return finish_job(context, prepared, job)


def finish_job(context, prepared, job) -> tuple[bool, str]:
    """Apply a finished job's result (the scene is only changed when it is complete): (done, report)."""
    if job.plan is not None:
        store_estimate(context.scene.pfnn, job.request, job.plan)
    if job.error is not None:
        return False, job.message()
    try:
        return True, workflow.apply_result(context, prepared, job.response)
    except (ValueError, KeyError) as err:
        return False, f"Could not key the result: {err}"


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
            try:
                if directory is not None:
                    mesh, where = demo_mesh.load_character_mesh(directory), "the demo mesh folder"
                else:  # no folder: the server has the release's files
                    mesh, where = demo_mesh.from_message(current_connection(context).demo_mesh()), "the server"
                character.create_skinned_mesh(context, arm, mesh, skeleton)
                message += f" with the skinned demo mesh (from {where})"
            except (OSError, ValueError) as err:
                self.report({"WARNING"}, f"{message}; demo mesh not loaded: {err}")
                message = ""
            except Exception as err:  # noqa: BLE001 -- no folder and no server mesh: say where to point
                self.report(
                    {"WARNING"},
                    message + "; demo mesh not found: set its folder in Preferences > Add-ons > PFNN Locomotion "
                    f"(or PFNN_WEIGHTS), or use a server that has it (this one: "
                    f"{session.explain(err, current_connection(context).target)})",
                )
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
        add_segment(context.scene.pfnn)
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
        remove_segment(context.scene.pfnn)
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
        text = (
            f"{conn.target}: pfnn-locomotion {info.version}, gaits "
            f"{', '.join(g.name for g in info.gaits)}, up to {info.limits.max_frames} frames"
        )
        if context.scene.pfnn.armature is not None and context.scene.pfnn.path is not None:
            try:
                prepared = workflow.prepare_request(context, info)
                store_estimate(context.scene.pfnn, prepared.request, conn.plan(prepared.request))
            except Exception as err:  # noqa: BLE001 -- the estimate is extra: say why it is missing
                text += f"; no estimate: {session.explain(err, conn.target)}"
        self.report({"INFO"}, text)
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
        done, text = finish_job(context, prepared, job)
        if not done:
            self.report({"ERROR"} if getattr(job.error, "code", "") != "CANCELLED" else {"WARNING"}, text)
            return {"CANCELLED"}
        self.report({"INFO"}, text)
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
            context.workspace.status_text_set(f"PFNN: {job.status} (Esc to cancel)")
        ui.redraw(context)
        if step == "wait":
            return {"RUNNING_MODAL"}
        self._cleanup(context)
        return self._finish(context)

    def cancel(self, context):
        self._the_job().cancel()
        self._cleanup(context)


class PFNN_OT_retime_from_markers(bpy.types.Operator):
    """Set each moved PFNN timing marker's segment to arrive at the marker's frame and animate again; a frame
    the gaits cannot reach shows the reachable range and leaves the scene as it was"""

    bl_idname = "pfnn.retime_from_markers"
    bl_label = "Retime from Markers"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scene = context.scene
        moved = workflow.moved_markers(scene)
        if not moved:
            self.report({"INFO"}, "No PFNN timing marker was moved")
            return {"CANCELLED"}
        saved = workflow.retime_rows(scene, moved)
        done, text = animate_now(context)
        if not done:  # leave the scene as it was: the arrival frames and the markers go back
            workflow.restore_timing(scene, saved)
            self.report({"ERROR"}, text)
            return {"CANCELLED"}
        self.report({"INFO"}, text)
        return {"FINISHED"}


class PFNN_OT_bake(bpy.types.Operator):
    """Merge the generated layer and your keys on top into one plain action, for export"""

    bl_idname = "pfnn.bake"
    bl_label = "Bake PFNN Layers"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        arm = context.scene.pfnn.armature
        return arm is not None and keys.generated_track(arm) is not None

    def execute(self, context):
        s = context.scene.pfnn
        first, last = s.result_start, s.result_start + max(s.result_frames, 1) - 1
        baked = keys.bake(context.scene, s.armature, first, last)
        self.report({"INFO"}, f"Baked frames {first}-{last} into '{baked.name}'")
        return {"FINISHED"}


classes = (
    PFNN_OT_create_character,
    PFNN_OT_segment_add,
    PFNN_OT_segment_remove,
    PFNN_OT_check_server,
    PFNN_OT_detect_rig_map,
    PFNN_OT_animate_along_path,
    PFNN_OT_retime_from_markers,
    PFNN_OT_bake,
)
