"""Maya plug-in: the undoable `pfnnAddKeys` command, so that redo brings the PFNN keys back.

`MFnAnimCurve.addKeys` alone is not on Maya's undo queue: undoing a Generate removes the anim curves (the
`cmds` commands that made them are undone), but a redo recreates them empty. This command wraps `addKeys` with
an `MAnimCurveChange`, so Maya's undo calls `undoIt` (the change cache removes the keys) and redo calls
`redoIt` (it puts them back). `pfnn_maya.keys` uses it when the plug-in is loaded; the installer copies this
file next to `pfnn_maya` and `userSetup.py` loads it at every start (`pfnn_maya.keys.load_plugin`).

    cmds.pfnnAddKeys(curve, frames, values)   # frames: "10 11 12" (UI time unit), values: "0.1 0.2 0.3"

`curve` is an anim curve node, `frames` and `values` are space-separated numbers of equal count (values in
internal units: cm, radians); existing keys on the curve are replaced. Tangents: auto. Returns the key count.
"""

from __future__ import annotations

from maya.api import OpenMaya as om
from maya.api import OpenMayaAnim as oma

COMMAND = "pfnnAddKeys"
VENDOR = "pfnn-locomotion"
VERSION = "0.1.0"


def maya_useNewAPI():  # noqa: N802 (Maya's name: the plug-in uses API 2.0)
    """Tells Maya this plug-in passes API 2.0 objects."""


def _numbers(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.split()]
    except ValueError:
        raise ValueError(f"{COMMAND}: {what} must be space-separated numbers") from None


class AddKeysCommand(om.MPxCommand):
    """Key one anim curve from number lists, undoably (the keys' undo and redo go through the change cache)."""

    def __init__(self):
        om.MPxCommand.__init__(self)
        self._change = oma.MAnimCurveChange()

    @staticmethod
    def creator():
        return AddKeysCommand()

    def isUndoable(self):  # noqa: N802 (Maya's name)
        return True

    def doIt(self, args):  # noqa: N802 (Maya's name)
        if len(args) != 3:
            raise ValueError(f"{COMMAND}: takes the curve, the frames and the values")
        frames = _numbers(args.asString(1), "frames")
        values = _numbers(args.asString(2), "values")
        if len(frames) != len(values):
            raise ValueError(f"{COMMAND}: {len(frames)} frames but {len(values)} values")
        sel = om.MSelectionList()
        sel.add(args.asString(0))
        curve = oma.MFnAnimCurve(sel.getDependNode(0))
        unit = om.MTime.uiUnit()
        times = om.MTimeArray()
        for f in frames:
            times.append(om.MTime(f, unit))
        auto = oma.MFnAnimCurve.kTangentAuto
        curve.addKeys(times, om.MDoubleArray(values), auto, auto, False, self._change)
        om.MPxCommand.setResult(len(values))

    def undoIt(self):  # noqa: N802 (Maya's name)
        self._change.undoIt()

    def redoIt(self):  # noqa: N802 (Maya's name)
        self._change.redoIt()


def initializePlugin(plugin):  # noqa: N802 (Maya's name)
    om.MFnPlugin(plugin, VENDOR, VERSION).registerCommand(COMMAND, AddKeysCommand.creator)


def uninitializePlugin(plugin):  # noqa: N802 (Maya's name)
    om.MFnPlugin(plugin).deregisterCommand(COMMAND)
