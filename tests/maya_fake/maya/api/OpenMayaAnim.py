"""Fake OpenMayaAnim 2.0: MFnAnimCurve.addKeys on anim curve nodes, and MAnimCurveChange. As in Maya, addKeys
is not undoable unless it is given a change cache, whose undoIt/redoIt an undoable plug-in command calls."""

from __future__ import annotations

from maya.api.OpenMaya import MTime

from maya_fake.scene import SCENE, TIME_FPS


class MAnimCurveChange:
    """Records what addKeys changed, so that `undoIt` and `redoIt` can revert and replay it."""

    def __init__(self):
        self._changes = []  # (curve node name, keys before, keys after)

    def undoIt(self):
        SCENE.record("OpenMayaAnim", "MAnimCurveChange.undoIt", (len(self._changes),), {})
        for name, before, _ in reversed(self._changes):
            SCENE.nodes[name].keys = list(before)

    def redoIt(self):
        SCENE.record("OpenMayaAnim", "MAnimCurveChange.redoIt", (len(self._changes),), {})
        for name, _, after in self._changes:
            SCENE.nodes[name].keys = list(after)


class MFnAnimCurve:
    # Maya's TangentType values (kTangentStepNext is 10, kTangentAuto 11)
    kTangentGlobal, kTangentFixed, kTangentLinear, kTangentFlat, kTangentSmooth = 0, 1, 2, 3, 4
    kTangentStep, kTangentSlow, kTangentFast, kTangentClamped, kTangentPlateau = 5, 6, 7, 8, 9
    kTangentStepNext, kTangentAuto = 10, 11

    def __init__(self, obj=None):
        self._node = SCENE.resolve(obj.name) if obj is not None else None
        if self._node is not None and not self._node.type.startswith("animCurve"):
            raise RuntimeError("(kInvalidParameter): Object is incompatible with this method")

    def addKeys(self, times, values, tangentInType=0, tangentOutType=0, keepExistingKeys=False, change=None):
        SCENE.record(
            "OpenMayaAnim",
            "MFnAnimCurve.addKeys",
            (self._node.name, list(times), list(values)),
            {"tangentInType": tangentInType, "tangentOutType": tangentOutType, "change": change is not None},
        )
        if len(times) != len(values):
            raise RuntimeError("(kInvalidParameter): times and values differ in length")
        ui = TIME_FPS[SCENE.units["time"]]
        before = list(self._node.keys)
        keys = [] if not keepExistingKeys else list(self._node.keys)
        for t, v in zip(times, values):
            keys.append((t.value * ui / MTime.FPS[t.unit], float(v)))
        self._node.keys = keys
        self._node.attrs["tangents"] = (tangentInType, tangentOutType)
        if change is not None:
            change._changes.append((self._node.name, before, list(keys)))
        return self

    @property
    def numKeys(self):
        return len(self._node.keys)
