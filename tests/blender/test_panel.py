"""The sidebar panel's draw code, run against the real scene data with a layout that records what it is
asked to show (Blender draws panels only with a window; this catches wrong property and operator names
and shows the labels an artist reads)."""

from __future__ import annotations

import types

import bpy

from .conftest import installed_module
from .test_character import dead_target
from .test_scene_read import curve_object


class RecordingLayout:
    def __init__(self, log):
        self.log = log
        self.enabled = True

    def _child(self, *_, **__):
        return RecordingLayout(self.log)

    row = column = box = split = _child

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{data.bl_rna.identifier} has no property {name!r}"
        self.log.append(("prop", name))

    def operator(self, idname, **kw):
        category, name = idname.split(".")
        assert getattr(getattr(bpy.ops, category), name).poll is not None
        assert idname in {op.bl_idname for op in installed_module().classes if hasattr(op, "bl_idname")}
        self.log.append(("operator", idname))

    def label(self, text="", **kw):
        self.log.append(("label", text))

    def template_list(self, list_id, _name, data, prop, active_data, active_prop, **kw):
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("list", list_id))

    def progress(self, **kw):
        self.log.append(("progress", kw.get("text", "")))


def draw_panel():
    log = []
    ui = installed_module("ui")
    ui.PFNN_PT_locomotion.draw(types.SimpleNamespace(layout=RecordingLayout(log)), bpy.context)
    return log


def test_panel_shows_settings_the_estimate_and_the_last_result(scene, prefs):
    prefs.server = dead_target()
    log = draw_panel()
    assert ("operator", "pfnn.create_character") in log and ("operator", "pfnn.animate_along_path") in log
    assert ("label", prefs.server) in log
    assert not [e for e in log if e[0] == "label" and "frames" in e[1]]  # no path yet

    scene.pfnn.path = curve_object("POLY", [(0, 0, 0), (3.0, 0, 0)])
    scene.render.fps = 30
    labels = [text for kind, text in draw_panel() if kind == "label"]
    assert "Start frame 1, 30 fps" in labels
    assert any(t.startswith("Path 3.00 m: ~") and "approximate" in t for t in labels)  # no server plan

    scene.pfnn.result_frames, scene.pfnn.result_start = 120, 5
    assert ("label", "Last result: 120 frames from 5") in draw_panel()


def test_segment_rows_show_speed_or_stand_time(scene):
    bpy.ops.pfnn.segment_add()
    item = scene.pfnn.segments[0]
    ul = installed_module("ui").PFNN_UL_segments
    for gait, shown in (("WALK", "speed_scale"), ("STAND", "stand_seconds")):
        item.gait = gait
        log = []
        ul.draw_item(None, bpy.context, RecordingLayout(log), scene.pfnn, item, 0, scene.pfnn, "segment_index", 0)
        assert ("prop", shown) in log and ("prop", "gait") in log
