"""The sidebar panel (3D View > Sidebar > PFNN) and the gait segment list."""

from __future__ import annotations

import math

import bpy

from . import scene_read, session, workflow
from ._deps import request_build
from .settings import current_connection

RUNNING = {"job": None}  # the animate job in flight (at most one), for the panel's progress bar


def redraw(context):
    screen = context.screen
    if screen is None:
        return
    for area in screen.areas:
        if area.type == "VIEW_3D":
            area.tag_redraw()


def expected_frames(context):
    """(frame count, path length cm, tolerance in frames or None) the service should return for the panel's
    settings, or None when the scene cannot make a request. The server's plan (PlanAnimate, asked by 'Check
    Server' and by every run) when it is for these settings; else a local guess (tolerance None)."""
    s = context.scene.pfnn
    if s.path is None:
        return None
    try:
        path = scene_read.path_xz_cm(s.path, context.evaluated_depsgraph_get())
        length = request_build.polyline_length(path)
        if s.armature is not None and s.estimate_key:
            request = workflow.prepare_request(context, current_connection(context).cached_info()).request
            if session.request_key(request) == s.estimate_key:
                return s.estimate_frames, length, s.estimate_tolerance
        marks = scene_read.gait_marks(s)
    except ValueError:
        return None
    info = current_connection(context).cached_info()
    fps = scene_read.output_fps(context.scene)
    segments = request_build.gait_segments(marks, length)
    frames = request_build.estimate_frame_count(length, segments, fps, request_build.natural_speeds(info))
    return frames, length, None


def segment_summary(item) -> str:
    """What a segment row does beyond its gait: facing, target, arrival frame."""
    parts = []
    if item.facing == "FIXED":
        parts.append(f"faces {math.degrees(item.facing_yaw):.0f} deg")
    elif item.facing == "BACKWARD":
        parts.append("backward")
    elif item.facing == "TARGET":
        parts.append(f"faces {item.facing_target.name}" if item.facing_target else "faces (pick a target)")
    if item.arrival_frame and item.gait != "STAND":
        parts.append(f"ends at {item.arrival_frame}")
    return ", ".join(parts)


class PFNN_UL_segments(bpy.types.UIList):
    bl_idname = "PFNN_UL_segments"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.prop(item, "gait", text="")
        row.prop(item, "start_percent" if item.start_unit == "PERCENT" else "start_m", text="from")
        row.prop(item, "start_unit", text="")
        if item.gait == "STAND":
            row.prop(item, "stand_seconds", text="s")
        else:
            row.prop(item, "speed_scale", text="x")
            row.prop(item, "facing", text="")
        summary = segment_summary(item)
        if summary:
            row.label(text=summary)


class PFNN_UL_joint_map(bpy.types.UIList):
    """The armature's joint map: network joint (* required) -> rig bone, picked from the armature's bones."""

    bl_idname = "PFNN_UL_joint_map"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.label(text=item.joint + (" *" if item.required else ""), icon="BONE_DATA" if item.bone else "BLANK1")
        arm = context.scene.pfnn.armature
        if arm is not None and arm.type == "ARMATURE":
            row.prop_search(item, "bone", arm.data, "bones", text="")
        else:
            row.prop(item, "bone", text="")


def map_summary(settings) -> str:
    """One line for the panel: how many joints are mapped and which required ones are not."""
    rows = settings.map_rows
    if not len(rows):
        return "Joint map: detected on Animate (or press the bone button)"
    missing = [r.joint for r in rows if r.required and not r.bone]
    text = f"{sum(1 for r in rows if r.bone)} of {len(rows)} joints mapped (* required)"
    return text + (f"; missing {', '.join(missing)}" if missing else "")


class PFNN_PT_locomotion(bpy.types.Panel):
    bl_idname = "PFNN_PT_locomotion"
    bl_label = "PFNN Locomotion"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PFNN"

    def draw(self, context):
        layout = self.layout
        s = context.scene.pfnn
        row = layout.row(align=True)
        row.label(text=current_connection(context).target, icon="URL")
        row.operator("pfnn.check_server", text="", icon="FILE_REFRESH")
        layout.operator("pfnn.create_character", icon="ARMATURE_DATA")

        col = layout.column()
        col.prop(s, "armature")
        if s.armature is not None:
            box = col.box()
            row = box.row(align=True)
            row.prop(s, "rig_preset")
            row.operator("pfnn.detect_rig_map", text="", icon="BONE_DATA")
            box.label(text=map_summary(s))
            if len(s.map_rows):
                box.template_list("PFNN_UL_joint_map", "", s, "map_rows", s, "map_index", rows=4)
        col.prop(s, "path")
        col.prop(s, "terrain")

        layout.label(text="Gaits along the path (none: walk)")
        row = layout.row()
        row.template_list("PFNN_UL_segments", "", s, "segments", s, "segment_index", rows=3)
        sub = row.column(align=True)
        sub.operator("pfnn.segment_add", text="", icon="ADD")
        sub.operator("pfnn.segment_remove", text="", icon="REMOVE")
        if 0 <= s.segment_index < len(s.segments):
            seg = s.segments[s.segment_index]
            box = layout.box()
            box.prop(seg, "facing")
            if seg.facing == "FIXED":
                box.prop(seg, "facing_yaw")
            elif seg.facing == "TARGET":
                box.prop(seg, "facing_target")
            if seg.gait != "STAND":
                box.prop(seg, "arrival_frame")
        row = layout.row(align=True)
        row.prop(s, "end_facing")
        if s.end_facing == "OBJECT":
            row.prop(s, "end_facing_target", text="")

        col = layout.column()
        col.prop(s, "mode")
        col.prop(s, "foot_ik")
        col.prop(s, "use_current_pose")
        scene = context.scene
        col.label(text=f"Start frame {scene.frame_current}, {scene.render.fps / scene.render.fps_base:g} fps")
        estimate = expected_frames(context)
        if estimate is not None:
            frames, length_cm, tolerance = estimate
            if tolerance is None:
                how = f"~{frames} frames (approximate: Check Server for the plan)"
            elif tolerance <= 2:
                how = f"{frames} frames planned"
            else:
                how = f"{frames} frames planned (approximate, +-{tolerance})"
            col.label(text=f"Path {length_cm / 100:.2f} m: {how}")

        job = RUNNING["job"]
        if job is not None:
            layout.progress(
                factor=job.fraction,
                type="BAR",
                text=f"{job.status} (Esc to cancel)",
            )
        else:
            row = layout.row(align=True)
            row.operator("pfnn.animate_along_path", icon="PLAY")
            row.prop(s, "live", toggle=True, icon="REC")
        if s.live and s.live_message:
            layout.label(text=s.live_message, icon="ERROR")
        if s.result_frames:
            layout.label(text=f"Last result: {s.result_frames} frames from {s.result_start}", icon="ACTION")
            row = layout.row(align=True)
            row.operator("pfnn.retime_from_markers", icon="MARKER_HLT")
            row.operator("pfnn.bake", icon="NLA_PUSHDOWN")
        if s.report_text:
            box = layout.box()
            for k, line in enumerate(s.report_text.split("\n")):
                box.label(text=line, icon=("CHECKMARK" if line.startswith("Good") else "ERROR") if k == 0 else "BLANK1")


classes = (PFNN_UL_segments, PFNN_UL_joint_map, PFNN_PT_locomotion)
