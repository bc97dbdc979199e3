"""The crowd's operators and its panel (3D View > Sidebar > PFNN > Crowd): animate every selected PFNN
character in one request (`crowd`), edit the active character's own path, gait segments and avoidance
priority, and read the avoidance report."""

from __future__ import annotations

import bpy

from . import crowd, session, ui
from .operators import PFNN_OT_animate_along_path
from .settings import add_segment, current_connection, remove_segment

SEGMENT_FIELDS = (
    "gait",
    "start_unit",
    "start_m",
    "start_percent",
    "speed_scale",
    "stand_seconds",
    "arrival_frame",
    "facing",
    "facing_yaw",
    "facing_target",
)


_RUN = PFNN_OT_animate_along_path  # its job running (synchronous or modal with progress), shared as functions


class PFNN_OT_animate_crowd(bpy.types.Operator):
    """Animate every selected PFNN character along its own path in one request to the server (they give
    way to each other when Avoidance is on) and key them all in one undo step (Esc cancels)"""

    bl_idname = "pfnn.animate_crowd"
    bl_label = "Animate Selected Characters"
    bl_options = {"REGISTER", "UNDO"}

    _job = None
    _crowd = None
    _timer = None
    # Animate Along Path's running of a job: a registered operator class cannot be subclassed (Blender then
    # loses the base's RNA), so its methods are taken as functions; `_prepare` and `_finish` are this one's.
    _the_job = _RUN._the_job
    execute = _RUN.execute
    invoke = _RUN.invoke
    _cleanup = _RUN._cleanup
    modal = _RUN.modal
    cancel = _RUN.cancel

    @classmethod
    def poll(cls, context):
        return ui.RUNNING["job"] is None and bool(crowd.crowd_characters(context))

    def _prepare(self, context):
        conn = current_connection(context)
        try:
            self._crowd = crowd.prepare_crowd(context, conn.cached_info())
        except ValueError as err:  # SceneError, MapError: the character named
            self.report({"ERROR"}, session.explain(err, conn.target))
            return False
        self._job = session.AnimateJob(conn, self._crowd.request, self._crowd.terrain, ask_plan=False)
        return True

    def _finish(self, context):
        job = self._the_job()
        prepared = self._crowd
        assert prepared is not None, "_prepare() reads the scene first"
        if job.error is not None:
            cancelled = getattr(job.error, "code", "") == "CANCELLED"
            self.report({"WARNING"} if cancelled else {"ERROR"}, crowd.explain(job.error, job.conn.target, prepared))
            return {"CANCELLED"}
        try:
            text = crowd.apply_crowd(context, prepared, job.response)
        except (ValueError, KeyError) as err:
            self.report({"ERROR"}, f"Could not key the crowd (nothing was keyed): {err}")
            return {"CANCELLED"}
        self.report({"INFO"}, text)
        return {"FINISHED"}


def _active_character(context):
    obj = context.active_object
    return obj if crowd.is_pfnn_character(context, obj) else None


class PFNN_OT_crowd_segment_add(bpy.types.Operator):
    """Add a gait segment to the active character's own segments"""

    bl_idname = "pfnn.crowd_segment_add"
    bl_label = "Add Character Gait Segment"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _active_character(context) is not None

    def execute(self, context):
        add_segment(_active_character(context).pfnn_char)
        return {"FINISHED"}


class PFNN_OT_crowd_segment_remove(bpy.types.Operator):
    """Remove the selected gait segment of the active character"""

    bl_idname = "pfnn.crowd_segment_remove"
    bl_label = "Remove Character Gait Segment"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        arm = _active_character(context)
        return arm is not None and len(arm.pfnn_char.segments) > 0

    def execute(self, context):
        remove_segment(_active_character(context).pfnn_char)
        return {"FINISHED"}


class PFNN_OT_crowd_copy_panel(bpy.types.Operator):
    """Copy the panel's path, gait segments and end facing into the active character's own settings"""

    bl_idname = "pfnn.crowd_copy_panel"
    bl_label = "Copy Panel Settings"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _active_character(context) is not None

    def execute(self, context):
        s, own = context.scene.pfnn, _active_character(context).pfnn_char
        own.path, own.end_facing, own.end_facing_target = s.path, s.end_facing, s.end_facing_target
        own.segments.clear()
        for seg in s.segments:
            new = own.segments.add()
            for name in SEGMENT_FIELDS:
                setattr(new, name, getattr(seg, name))
        self.report({"INFO"}, f"'{context.active_object.name}' has {len(own.segments)} gait segments of its own")
        return {"FINISHED"}


def report_icon(k: int, line: str) -> str:
    if k == 0:
        return "CHECKMARK" if line.startswith("Good") else "ERROR"
    return "ERROR" if line.startswith(("collision", "warning")) else "BLANK1"


class PFNN_PT_crowd(bpy.types.Panel):
    bl_idname = "PFNN_PT_crowd"
    bl_label = "Crowd"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PFNN"
    bl_parent_id = "PFNN_PT_locomotion"

    def draw(self, context):
        layout = self.layout
        c = context.scene.pfnn_crowd
        row = layout.row(align=True)
        row.prop(c, "avoidance", toggle=True)
        sub = row.row(align=True)
        sub.enabled = c.avoidance
        sub.prop(c, "corridor_cm")
        arms = crowd.crowd_characters(context)
        layout.label(text=f"{len(arms)} PFNN character(s) selected, each on its own path")
        for arm in arms:
            row = layout.row(align=True)
            row.label(text=arm.name, icon="ARMATURE_DATA")
            if crowd.source_of(context, arm) is context.scene.pfnn:
                row.label(text="(the panel's path)")
            else:
                row.prop(arm.pfnn_char, "path", text="")
            row.prop(arm.pfnn_char, "avoid_priority", text="Priority")
        arm = _active_character(context)
        if arm is not None:
            own = arm.pfnn_char
            box = layout.box()
            box.label(text=f"'{arm.name}' on its own")
            box.prop(own, "path")
            box.prop(own, "avoid_radius_cm")
            row = box.row()
            row.template_list("PFNN_UL_segments", "crowd", own, "segments", own, "segment_index", rows=2)
            col = row.column(align=True)
            col.operator("pfnn.crowd_segment_add", text="", icon="ADD")
            col.operator("pfnn.crowd_segment_remove", text="", icon="REMOVE")
            if 0 <= own.segment_index < len(own.segments):
                seg = own.segments[own.segment_index]
                box.prop(seg, "facing")
                if seg.gait != "STAND":
                    box.prop(seg, "arrival_frame")
            row = box.row(align=True)
            row.prop(own, "end_facing")
            if own.end_facing == "OBJECT":
                row.prop(own, "end_facing_target", text="")
            box.operator("pfnn.crowd_copy_panel", icon="COPYDOWN")
        if ui.RUNNING["job"] is None:
            layout.operator("pfnn.animate_crowd", text=f"Animate {len(arms)} Selected", icon="COMMUNITY")
        if c.report_text:
            box = layout.box()
            for k, line in enumerate(c.report_text.split("\n")):
                box.label(text=line, icon=report_icon(k, line))


classes = (
    PFNN_OT_animate_crowd,
    PFNN_OT_crowd_segment_add,
    PFNN_OT_crowd_segment_remove,
    PFNN_OT_crowd_copy_panel,
    PFNN_PT_crowd,
)
