"""Fake OpenMaya 2.0: selection lists, DAG paths with world matrices, NURBS curves (degree 1, uniform
parameter per span), meshes, MTime. Internal units (cm), as the real API. Calls are recorded."""

from __future__ import annotations

import math

import numpy as np

from maya_fake.scene import SCENE


def _rec(name, *args, **kwargs):
    SCENE.record("OpenMaya", name, args, kwargs)


class MSpace:
    kObject = 2
    kWorld = 4


class MObject:
    def __init__(self, name):
        self.name = name


class MMatrix:
    """Row-vector 4x4 like Maya's: `m[12:15]` is the translation."""

    def __init__(self, column_matrix):
        self._rows = np.asarray(column_matrix, float).T.copy()

    def __getitem__(self, i):
        return float(self._rows.flat[i])

    def getElement(self, r, c):
        return float(self._rows[r, c])


class MPoint:
    def __init__(self, x=0.0, y=0.0, z=0.0, w=1.0):
        self.x, self.y, self.z, self.w = float(x), float(y), float(z), float(w)

    def __getitem__(self, i):
        return (self.x, self.y, self.z, self.w)[i]


class MDagPath:
    def __init__(self, name):
        self._name = name

    def fullPathName(self):
        _rec("MDagPath.fullPathName", self._name)
        return SCENE.full_path(self._name)

    def inclusiveMatrix(self):
        _rec("MDagPath.inclusiveMatrix", self._name)
        return MMatrix(SCENE.world_matrix(self._name))

    def exclusiveMatrix(self):
        _rec("MDagPath.exclusiveMatrix", self._name)
        node = SCENE.resolve(self._name)
        return MMatrix(SCENE.world_matrix(node.parent) if node.parent else np.eye(4))

    def node(self):
        return MObject(self._name)


class MSelectionList:
    def __init__(self):
        self._items = []

    def add(self, name):
        _rec("MSelectionList.add", name)
        if not SCENE.exists(name.split(".")[0]):
            raise RuntimeError("(kInvalidParameter): Object does not exist")
        self._items.append(SCENE.resolve(name).name)
        return self

    def getDagPath(self, i):
        return MDagPath(self._items[i])

    def getDependNode(self, i):
        return MObject(self._items[i])


def _world_points(shape_name, local_points):
    node = SCENE.resolve(shape_name)
    m = SCENE.world_matrix(node.parent) if node.parent else np.eye(4)
    pts = np.asarray(local_points, float)
    return pts @ m[:3, :3].T + m[:3, 3]


class MFnNurbsCurve:
    """Degree 1: parameter u in [0, n-1] runs span by span through the CVs."""

    def __init__(self, dag):
        node = SCENE.resolve(dag._name)
        if node.type != "nurbsCurve":
            raise RuntimeError("(kInvalidParameter): Object is incompatible with this method")
        self._name = node.name
        self._pts = _world_points(node.name, node.cvs)  # no non-uniform scale in these tests: length is world
        self._seg = np.linalg.norm(np.diff(self._pts, axis=0), axis=1)
        _rec("MFnNurbsCurve", dag._name)

    def length(self, tolerance=0.001):
        _rec("MFnNurbsCurve.length", self._name)
        return float(self._seg.sum())

    def findParamFromLength(self, length):
        _rec("MFnNurbsCurve.findParamFromLength", self._name, length)
        acc = 0.0
        for i, s in enumerate(self._seg):
            if length <= acc + s or i == len(self._seg) - 1:
                return i + (min(max((length - acc) / s, 0.0), 1.0) if s > 0 else 0.0)
            acc += s
        return float(len(self._seg))

    def getPointAtParam(self, param, space=MSpace.kObject):
        _rec("MFnNurbsCurve.getPointAtParam", self._name, param, space)
        if space != MSpace.kWorld:
            raise AssertionError("the client must sample the curve in world space")
        i = min(int(math.floor(param)), len(self._seg) - 1)
        t = param - i
        p = self._pts[i] * (1 - t) + self._pts[i + 1] * t
        return MPoint(*p)


class MFnMesh:
    def __init__(self, dag):
        node = SCENE.resolve(dag._name)
        if node.type != "mesh":
            raise RuntimeError("(kInvalidParameter): Object is incompatible with this method")
        self._node = node
        _rec("MFnMesh", dag._name)

    def getPoints(self, space=MSpace.kObject):
        _rec("MFnMesh.getPoints", self._node.name, space)
        pts = _world_points(self._node.name, self._node.points) if space == MSpace.kWorld else self._node.points
        return [MPoint(*p) for p in pts]

    def getTriangles(self):
        _rec("MFnMesh.getTriangles", self._node.name)
        return [1] * len(self._node.triangles), [v for t in self._node.triangles for v in t]


class MTime:
    """Maya's time units are an enum (values as in Maya 2022+); `uiUnit()` is the scene's `currentUnit` time."""

    kInvalid, kHours, kMinutes, kSeconds, kMilliseconds = 0, 1, 2, 3, 4
    k15FPS = kGames = 5
    k24FPS = kFilm = 6
    k25FPS = kPALFrame = 7
    k30FPS = kNTSCFrame = 8
    k48FPS = kShowScan = 9
    k50FPS = kPALField = 10
    k60FPS = kNTSCField = 11
    FPS = {5: 15.0, 6: 24.0, 7: 25.0, 8: 30.0, 9: 48.0, 10: 50.0, 11: 60.0}  # not Maya's: the fake's lookup
    FROM_CURRENT_UNIT = {"game": 5, "film": 6, "pal": 7, "ntsc": 8, "show": 9, "palf": 10, "ntscf": 11}

    def __init__(self, value=0.0, unit=k24FPS):
        if unit not in self.FPS:
            raise ValueError(f"fake MTime: unit {unit!r} is not a frame-rate MTime.Unit")
        self.value, self.unit = float(value), unit

    @staticmethod
    def uiUnit():
        return MTime.FROM_CURRENT_UNIT[SCENE.units["time"]]


class MTimeArray(list):
    pass


class MDoubleArray(list):
    pass


class MArgList:
    """The arguments of a command call, positional as given."""

    def __init__(self, args=()):
        self._args = list(args)

    def __len__(self):
        return len(self._args)

    def asString(self, index):
        return str(self._args[index])

    def asDouble(self, index):
        return float(self._args[index])

    def asBool(self, index):
        return bool(self._args[index])


class MPxCommand:
    """Base of plug-in commands: Maya calls doIt once, then undoIt/redoIt from the undo queue if isUndoable."""

    def __init__(self):
        pass

    def doIt(self, args):
        raise NotImplementedError

    def undoIt(self):
        pass

    def redoIt(self):
        pass

    def isUndoable(self):
        return False

    @staticmethod
    def setResult(value):
        SCENE.command_result = value

    @staticmethod
    def displayError(message):
        SCENE.dialogs.append({"error": message})


class MFnPlugin:
    def __init__(self, obj, vendor="Unknown", version="Unknown", apiVersion="Any"):
        self._name = obj.name

    def registerCommand(self, name, creator, createSyntax=None):
        _rec("MFnPlugin.registerCommand", self._name, name)
        if name in SCENE.commands:
            raise RuntimeError(f"(kFailure): command {name} is already registered")
        SCENE.commands[name] = creator

    def deregisterCommand(self, name):
        _rec("MFnPlugin.deregisterCommand", self._name, name)
        del SCENE.commands[name]
