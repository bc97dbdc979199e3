"""Fake OpenMayaAnim 2.0: MFnAnimCurve.addKeys on anim curve nodes (not undoable, as in Maya)."""

from __future__ import annotations

from maya_fake.scene import SCENE, TIME_FPS


class MFnAnimCurve:
    kTangentGlobal, kTangentFixed, kTangentLinear, kTangentFlat, kTangentSmooth = 0, 1, 2, 3, 4
    kTangentStep, kTangentClamped, kTangentPlateau, kTangentAuto = 5, 8, 9, 10

    def __init__(self, obj=None):
        self._node = SCENE.resolve(obj.name) if obj is not None else None
        if self._node is not None and not self._node.type.startswith("animCurve"):
            raise RuntimeError("(kInvalidParameter): Object is incompatible with this method")

    def addKeys(self, times, values, tangentInType=0, tangentOutType=0, keepExistingKeys=False, change=None):
        SCENE.record(
            "OpenMayaAnim",
            "MFnAnimCurve.addKeys",
            (self._node.name, list(times), list(values)),
            {"tangentInType": tangentInType, "tangentOutType": tangentOutType},
        )
        if len(times) != len(values):
            raise RuntimeError("(kInvalidParameter): times and values differ in length")
        ui = SCENE.units["time"]
        keys = [] if not keepExistingKeys else list(self._node.keys)
        for t, v in zip(times, values):
            keys.append((t.value * TIME_FPS[ui] / TIME_FPS[t.unit], float(v)))
        self._node.keys = keys
        self._node.attrs["tangents"] = (tangentInType, tangentOutType)
        return self

    def numKeys(self):
        return len(self._node.keys)
