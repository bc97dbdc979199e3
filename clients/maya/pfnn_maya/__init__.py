"""PFNN locomotion for Maya: draw a path, pick gaits, get keyed locomotion from the pfnn-locomotion service.

Maya calls live in `maya_scene` (reads), `maya_keys` (writes) and `maya_ui` (window, menu); everything else
(`keying`, `rig_math`, `units`, `settings`, `workflow`) is plain Python over plain values. Entry points:
`pfnn_maya.maya_ui.show()` opens the window, `pfnn_maya.maya_ui.install_menu()` adds the PFNN menu.
"""

__version__ = "0.1.0"
