"""Writes keys into the Maya scene: a `KeyPlan`'s anim curves, the joint map attribute, the playback range,
in one undo chunk with a cancellable progress window. Maya-facing: `maya.cmds`, OpenMaya 2.0 and
OpenMayaAnim 2.0 only.

Layers: the generated motion goes on its own animation layer (`PFNN_<root>`, an override layer made the first
child of `BaseAnimation`, so every layer of the artist's evaluates after it and adds to it). A re-run replaces
that layer's curves only; `bake` merges every layer into plain keys on the base (`bakeResults`).

Undo: every change goes through an undoable `cmds` command inside one chunk (`undo_chunk`). The key values
go in through the `pfnnAddKeys` plug-in command (`pfnn_maya_keys_cmd.py`: `MFnAnimCurve.addKeys` with an
`MAnimCurveChange`, so undo and redo both hold) when it is loaded, else through `addKeys` directly into anim
curves that the chunk created (undoing the chunk deletes them with their keys; a redo brings them back empty).
Each keyed attribute is first `setAttr` (undoable) to its first key's value, so that undo also restores the
static value it had before. On an error the chunk is undone only if a command in it succeeded: undoing an
empty chunk would undo the artist's previous action instead.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import Any

from maya import cmds
from maya.api import OpenMaya as om
from maya.api import OpenMayaAnim as oma

from pfnn_locomotion.client.retarget import MAYA_MAP_ATTRIBUTE

from .errors import UserError

CHUNK_NAME = "PFNN locomotion"
PLUGIN = "pfnn_maya_keys_cmd"  # the plug-in file's name (beside the pfnn_maya package)
KEYS_COMMAND = "pfnnAddKeys"


class _Chunk:
    """The open undo chunk: its depth, and whether an undoable command in it succeeded (so it is on the queue)."""

    depth = 0
    changed = False


def changed() -> None:
    """Note that an undoable command inside `undo_chunk` succeeded. Call it after each such command."""
    _Chunk.changed = True


@contextlib.contextmanager
def undo_chunk(name: str = CHUNK_NAME):
    """One undo step for everything inside; on an exception the step is undone, so the scene is as it was.
    Nothing is undone when nothing inside changed the scene (an empty chunk is not on Maya's undo queue)."""
    if _Chunk.depth == 0:
        _Chunk.changed = False
    cmds.undoInfo(openChunk=True, chunkName=name)
    _Chunk.depth += 1
    try:
        yield
    except BaseException:
        _Chunk.depth -= 1
        cmds.undoInfo(closeChunk=True)
        if _Chunk.depth == 0 and _Chunk.changed:
            cmds.undo()
        raise
    _Chunk.depth -= 1
    cmds.undoInfo(closeChunk=True)


def plugin_path() -> Path:
    return Path(__file__).resolve().parent.parent / f"{PLUGIN}.py"


def load_plugin() -> bool:
    """Load the `pfnnAddKeys` plug-in (installed beside this package) unless it is loaded, and mark it for
    autoload. False when the file is missing (keys then go in through addKeys directly)."""
    if cmds.pluginInfo(PLUGIN, query=True, loaded=True):
        return True
    path = plugin_path()
    if not path.is_file():
        return False
    cmds.loadPlugin(str(path), quiet=True)
    cmds.pluginInfo(str(path), edit=True, autoload=True)
    return True


def _add_keys(curve: str, frames, values, times) -> None:
    if cmds.pluginInfo(PLUGIN, query=True, loaded=True):
        # a plug-in command is not in the cmds stubs: looked up by name
        getattr(cmds, KEYS_COMMAND)(curve, " ".join(map(repr, frames)), " ".join(map(repr, values)))
        return
    fn = oma.MFnAnimCurve(_anim_curve_object(curve))
    fn.addKeys(times, om.MDoubleArray(values), oma.MFnAnimCurve.kTangentAuto, oma.MFnAnimCurve.kTangentAuto)


class Progress:
    """`progressWindow` with a cancel button; `step()` raises UserError when the artist pressed Esc."""

    def __init__(self, title: str, status: str):
        cmds.progressWindow(title=title, status=status, progress=0, maxValue=100, isInterruptable=True)

    def cancelled(self) -> bool:
        return bool(cmds.progressWindow(query=True, isCancelled=True))

    def update(self, fraction: float, status: str) -> None:
        cmds.progressWindow(edit=True, progress=int(round(100 * max(0.0, min(1.0, fraction)))), status=status)

    def step(self, fraction: float, status: str) -> None:
        if self.cancelled():
            raise UserError("cancelled: the scene was left as it was")
        self.update(fraction, status)

    def close(self) -> None:
        cmds.progressWindow(endProgress=True)


def _anim_curve_object(name: str):
    sel = om.MSelectionList()
    sel.add(name)
    return sel.getDependNode(0)


def layer_name(root: str) -> str:
    """The generated layer of the character under `root`."""
    return "PFNN_" + "".join(c if c.isalnum() else "_" for c in root.split("|")[-1])


def _list(answer: object) -> list:
    """A list answer as a list: Maya returns None for none (types-maya types some list queries as bool/str)."""
    return list(answer) if isinstance(answer, list | tuple) else []


def layer_curve(layer: str, plug: str) -> str | None:
    """The anim curve holding `plug`'s keys on `layer`, or None. `findCurveForPlug` takes the plug in query
    mode (Maya's documentation: "In query mode, this flag needs a value"); types-maya 0.6.1 types that query
    as a bool flag, a stub gap, so this one call goes through an untyped reference."""
    query: Any = cmds.animLayer
    found = _list(query(layer, query=True, findCurveForPlug=plug))
    return str(found[0]) if found else None


def ensure_layer(name: str) -> str:
    """The generated layer `name` (an override layer), made when missing as the first child of the root
    layer: under every layer of the artist's. Undoable."""
    if cmds.objExists(name) and cmds.nodeType(name) == "animLayer":
        return name
    layer = cmds.animLayer(name, override=True)
    changed()
    root = cmds.animLayer(query=True, root=True)
    others = [k for k in _list(cmds.animLayer(root, query=True, children=True)) if k != layer]
    if others:
        cmds.animLayer(layer, edit=True, moveLayerBefore=others[0])
    return layer


def layer_plugs(layer: str) -> list:
    return [str(p) for p in _list(cmds.animLayer(layer, query=True, attribute=True))]


def apply_plan(plan, units, layer: str, progress: Progress | None = None) -> int:
    """Key every channel of `plan` on the animation layer `layer` (replacing that layer's curves on those
    attributes; other layers and the base keep theirs). Run it inside `undo_chunk`. Returns the keys set."""
    time_unit = om.MTime.uiUnit()
    times = om.MTimeArray()
    for f in plan.frames:
        times.append(om.MTime(f, time_unit))
    n = len(plan.channels)
    in_layer = set(layer_plugs(layer))
    for i, ch in enumerate(plan.channels):
        if progress is not None and i % 8 == 0:
            progress.step(i / n, f"keying {ch.node.split('|')[-1]} ({i}/{n} channels)")
        plug = f"{ch.node}.{ch.attribute}"
        short = f"{ch.node.split('|')[-1]}.{ch.attribute}"
        if short not in in_layer:
            cmds.animLayer(layer, edit=True, attribute=plug)
            changed()
        old = layer_curve(layer, plug)
        if old:
            cmds.delete(old)  # a new curve, so that an undo without the plug-in brings the old keys back
            changed()
        ui = units.angle_rad if ch.angular else units.linear_cm
        cmds.setKeyframe(plug, animLayer=layer, time=plan.frames[0], value=ch.values[0] / ui)
        changed()
        curve = layer_curve(layer, plug)
        if curve is None:
            raise RuntimeError(f"no curve for {plug} on animation layer {layer}")
        _add_keys(curve, plan.frames, ch.values, times)
    for attr, value in (("pfnnFirstFrame", plan.frames[0]), ("pfnnLastFrame", plan.frames[-1])):
        if not cmds.attributeQuery(attr, node=layer, exists=True):
            cmds.addAttr(layer, longName=attr, attributeType="double")
        cmds.setAttr(f"{layer}.{attr}", value)
    return plan.key_count


def bake(layer: str) -> tuple:
    """Merge every animation layer on the generated layer's attributes into plain keys on the base (one key
    per frame of the generated range, as evaluated: the generated motion plus the artist's layers), then
    delete the generated layer. Run inside `undo_chunk`. Returns (first, last, plug count)."""
    plugs = layer_plugs(layer)
    if not plugs:
        raise RuntimeError(f"the animation layer {layer} holds no attributes")
    first = float(cmds.getAttr(layer + ".pfnnFirstFrame"))
    last = float(cmds.getAttr(layer + ".pfnnLastFrame"))
    cmds.bakeResults(
        plugs,
        time=(first, last),
        sampleBy=1.0,
        simulation=False,
        preserveOutsideKeys=True,
        removeBakedAttributeFromLayer=True,
        removeBakedAnimFromLayer=True,
        minimizeRotation=True,
    )
    changed()
    cmds.delete(layer)
    return first, last, len(plugs)


def write_map_attribute(node: str, text: str) -> None:
    """Store the joint map's JSON text on `node` as a string attribute (added when missing). Undoable."""
    if not cmds.attributeQuery(MAYA_MAP_ATTRIBUTE, node=node, exists=True):
        cmds.addAttr(node, longName=MAYA_MAP_ATTRIBUTE, dataType="string")
        changed()
    cmds.setAttr(f"{node}.{MAYA_MAP_ATTRIBUTE}", text, type="string")
    changed()


def set_playback_to_cover(first: float, last: float) -> None:
    """Widen the playback range to show every key (never narrows it)."""
    lo = cmds.playbackOptions(query=True, minTime=True)
    hi = cmds.playbackOptions(query=True, maxTime=True)
    if first < lo or last > hi:
        cmds.playbackOptions(minTime=min(lo, math.floor(first)), maxTime=max(hi, math.ceil(last)))


BOOKMARK_TYPE = "timeSliderBookmark"  # Maya 2020+'s time-slider bookmark node (its plug-in ships with Maya)
BOOKMARK_PREFIX = "pfnnTiming"


def place_bookmarks(marks) -> list:
    """A time-slider bookmark per `(name, scene frame, gait row)`, replacing this client's earlier ones, each
    with its row and the frame it was placed at (`pfnnRow`, `pfnnPlacedFrame`: what "Retime from bookmarks"
    compares with). Undoable (run it inside `undo_chunk`). Returns `marks`."""
    old = [n for n in (cmds.ls(type=BOOKMARK_TYPE) or []) if n.startswith(BOOKMARK_PREFIX)]
    if old:
        cmds.delete(old)
        changed()
    for name, frame, row in marks:
        node = cmds.createNode(BOOKMARK_TYPE, name=BOOKMARK_PREFIX + "1")
        changed()
        cmds.setAttr(node + ".name", name, type="string")
        cmds.setAttr(node + ".timeRangeStart", frame)
        cmds.setAttr(node + ".timeRangeStop", frame + 1)
        cmds.addAttr(node, longName="pfnnRow", attributeType="long")
        cmds.setAttr(node + ".pfnnRow", row)
        cmds.addAttr(node, longName="pfnnPlacedFrame", attributeType="double")
        cmds.setAttr(node + ".pfnnPlacedFrame", frame)
    return list(marks)
