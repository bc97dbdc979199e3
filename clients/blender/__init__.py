"""PFNN Locomotion for Blender: draw a path, get keyed locomotion from the pfnn-locomotion service.

Registration only. The add-on's modules, named as the Maya client's for the same jobs:
`settings` (preferences and scene properties), `operators`, `workflow` (scene to request, result to keys),
`scene_read` (reads the scene), `key_plan` (what to key, plain maths), `keys` (writes the keys),
`character` (builds the PFNN armature and its demo mesh, read by `demo_mesh`), `ui` (the panel) and
`session` (server calls off the UI thread), `crowd` and `crowd_ui` (every selected character in one
request, the avoidance report), `live` (background re-animation on edits). All shared maths is in
the client core (`pfnn_locomotion.client`).
"""

from __future__ import annotations

import bpy
from bpy.props import PointerProperty

from . import crowd, crowd_ui, live, operators, session, settings, ui

classes = settings.classes + crowd.classes + operators.classes + ui.classes + crowd_ui.classes


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.pfnn = PointerProperty(type=settings.PFNN_Settings)
    crowd.register()
    live.register()


def unregister():
    live.unregister()
    crowd.unregister()
    del bpy.types.Scene.pfnn
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
    session.close_all()
