"""PFNN locomotion for Maya: draw a path, pick gaits, get keyed locomotion from the pfnn-locomotion service.

Maya calls live in `scene_read` (reads), `keys` (writes keys), `character` (builds the PFNN skeleton) and
`ui` (window, menu, dialogs), named as the Blender add-on's modules for the same jobs; everything else
(`key_plan`, `rig_math`, `units`, `settings`, `workflow`) is plain Python over plain values. Entry points:
`pfnn_maya.ui.show()` opens the window, `pfnn_maya.ui.install_menu()` adds the PFNN menu.
"""

__version__ = "0.1.0"
