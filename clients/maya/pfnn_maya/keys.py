"""Writes keys into the Maya scene: a `KeyPlan`'s anim curves, the joint map attribute, the playback range,
in one undo chunk with a cancellable progress window. Maya-facing: `maya.cmds`, OpenMaya 2.0 and
OpenMayaAnim 2.0 only.

Undo: every change goes through an undoable `cmds` command inside one chunk (`undo_chunk`), except the
key values themselves, which `MFnAnimCurve.addKeys` writes fast into anim curves that the chunk created,
so undoing the chunk deletes them with their keys. Each keyed attribute is first `setAttr` (undoable) to
its first key's value, so that undo also restores the static value it had before.
"""

from __future__ import annotations

import contextlib
import math

from maya import cmds
from maya.api import OpenMaya as om
from maya.api import OpenMayaAnim as oma

from pfnn_locomotion.client.retarget import MAYA_MAP_ATTRIBUTE

from .errors import UserError

CHUNK_NAME = "PFNN locomotion"


@contextlib.contextmanager
def undo_chunk(name: str = CHUNK_NAME):
    """One undo step for everything inside; on an exception the step is undone, so the scene is as it was."""
    cmds.undoInfo(openChunk=True, chunkName=name)
    try:
        yield
    except BaseException:
        cmds.undoInfo(closeChunk=True)
        cmds.undo()
        raise
    cmds.undoInfo(closeChunk=True)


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


def apply_plan(plan, units, progress: Progress | None = None) -> int:
    """Key every channel of `plan` (replacing any animation on those attributes). Run it inside
    `undo_chunk`. Returns the number of keys set."""
    time_unit = om.MTime.uiUnit()
    times = om.MTimeArray()
    for f in plan.frames:
        times.append(om.MTime(f, time_unit))
    n = len(plan.channels)
    for i, ch in enumerate(plan.channels):
        if progress is not None and i % 8 == 0:
            progress.step(i / n, f"keying {ch.node.split('|')[-1]} ({i}/{n} channels)")
        plug = f"{ch.node}.{ch.attribute}"
        old = cmds.listConnections(plug, source=True, destination=False, type="animCurve") or []
        if old:
            cmds.delete(old)
        ui = units.angle_rad if ch.angular else units.linear_cm
        cmds.setAttr(plug, ch.values[0] / ui)
        curve = cmds.createNode(
            "animCurveTA" if ch.angular else "animCurveTL", name=f"{ch.node.split('|')[-1]}_{ch.attribute}"
        )
        cmds.connectAttr(curve + ".output", plug)
        fn = oma.MFnAnimCurve(_anim_curve_object(curve))
        fn.addKeys(times, om.MDoubleArray(ch.values), oma.MFnAnimCurve.kTangentAuto, oma.MFnAnimCurve.kTangentAuto)
    return plan.key_count


def write_map_attribute(node: str, text: str) -> None:
    """Store the joint map's JSON text on `node` as a string attribute (added when missing). Undoable."""
    if not cmds.attributeQuery(MAYA_MAP_ATTRIBUTE, node=node, exists=True):
        cmds.addAttr(node, longName=MAYA_MAP_ATTRIBUTE, dataType="string")
    cmds.setAttr(f"{node}.{MAYA_MAP_ATTRIBUTE}", text, type="string")


def set_playback_to_cover(first: float, last: float) -> None:
    """Widen the playback range to show every key (never narrows it)."""
    lo = cmds.playbackOptions(query=True, minTime=True)
    hi = cmds.playbackOptions(query=True, maxTime=True)
    if first < lo or last > hi:
        cmds.playbackOptions(minTime=min(lo, math.floor(first)), maxTime=max(hi, math.ceil(last)))
