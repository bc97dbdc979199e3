"""The recorder's scene graph: what the fake `maya.cmds` / OpenMaya 2.0 calls read and change.

Kept as Maya keeps it: attribute values in internal units (centimetres, radians), `cmds` converting to
and from the UI units of `currentUnit`, the API seeing internal units. Joints compose their local matrix
(column vectors) as `T * JO * R * RA`, transforms as `T * R * S`; rotate orders as Maya's enum. Anim curves
drive their destination attribute at `current_time` (linear between keys).

Undo as Maya's queue: every undoable command is a step with what it changed (the nodes and connections it
touched, before and after); outside a chunk each step is one queue entry, inside one the chunk's steps are one
entry, and a chunk with no step leaves no entry (so `cmds.undo()` after it undoes the entry before). `undo`
reverts an entry's steps in reverse order, `redo` replays them. Changes through the API are not undoable (not
on the queue, so a redo does not bring them back) unless an undoable plug-in command (`MPxCommand`) made them:
its instance is the step, undone with `undoIt` and redone with `redoIt`. Every call lands in `SCENE.calls` with
the undo chunk it ran in.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import math

import numpy as np

ORDERS = ("xyz", "yzx", "zxy", "xzy", "yxz", "zyx")
LINEAR_CM = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54, "ft": 30.48, "yd": 91.44}
TIME_FPS = {"game": 15.0, "film": 24.0, "pal": 25.0, "ntsc": 30.0, "show": 48.0, "palf": 50.0, "ntscf": 60.0}
LINEAR_ATTRS = ("translate",)
ANGULAR_ATTRS = ("rotate", "jointOrient", "rotateAxis")


@dataclasses.dataclass
class Call:
    api: str  # "cmds", "OpenMaya", "OpenMayaAnim"
    name: str
    args: tuple
    kwargs: dict
    chunk: int | None  # the open undo chunk's serial number, None outside any


@dataclasses.dataclass
class Node:
    name: str
    type: str
    parent: str | None = None
    attrs: dict = dataclasses.field(default_factory=dict)
    cvs: list | None = None  # nurbsCurve: object-space control points (degree 1)
    points: list | None = None  # mesh: object-space vertices
    triangles: list | None = None  # mesh: [T,3] vertex indices
    keys: list | None = None  # animCurve: [(frame_in_ui_time_unit, internal value)]


def axis_matrix(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(3)
    a, b = [(1, 2), (2, 0), (0, 1)][axis]
    m[a, a], m[a, b], m[b, a], m[b, b] = c, -s, s, c
    return m


def euler_matrix(angles, order: str = "xyz") -> np.ndarray:
    m = np.eye(3)
    for ax in order:
        i = "xyz".index(ax)
        m = axis_matrix(i, angles[i]) @ m
    return m


class StateStep:
    """What one undoable `cmds` command changed: the touched nodes and connections before and after."""

    def __init__(self, scene, before, after):
        self.scene, self.before, self.after = scene, before, after

    def undoIt(self):  # noqa: N802 (Maya's name)
        self.scene._restore(self.before)

    def redoIt(self):  # noqa: N802 (Maya's name)
        self.scene._restore(self.after)


class Scene:
    def __init__(self):
        self.reset()

    def reset(self):
        self.nodes: dict[str, Node] = {}
        self.connections: dict[str, str] = {}  # destination plug -> source plug
        self.units = {"linear": "cm", "time": "film", "angle": "deg"}
        self.up_axis = "y"
        self.playback = {"minTime": 1.0, "maxTime": 120.0, "animationStartTime": 1.0, "animationEndTime": 120.0}
        self.current_time = 1.0
        self.calls: list[Call] = []
        self.undo_queue: list[list] = []  # entries, each a list of steps (StateStep or an MPxCommand)
        self.redo_queue: list[list] = []
        self.chunk_depth = 0
        self.chunk_serial = 0
        self.open_chunk: int | None = None
        self._chunk_steps: list = []
        self.plugins: dict[str, object] = {}  # loaded plug-in name -> its module
        self.commands: dict[str, object] = {}  # registered command name -> creator
        self.command_result = None
        self.autoload: dict[str, bool] = {}
        self.user_script_dir = ""
        self.progress = {"active": False, "cancel_after_edits": None, "edits": 0, "cancelled": False}
        self.ui: dict[str, dict] = {}
        self.ui_parent: str | None = None
        self.ui_option_menu: str | None = None
        self.selection: list[str] = []
        self.dialogs: list[dict] = []
        self.script_jobs: dict[int, tuple] = {}  # scriptJob id -> (attribute plug, callable)
        self.deferred: list = []  # maya.utils.executeDeferred's queue, run by `run_deferred`
        self.fail_on: dict[str, int] = {}  # cmds name -> raise RuntimeError on that call number (1-based)

    # --- recording and undo -------------------------------------------------------------------
    def record(self, api, name, args, kwargs):
        self.calls.append(Call(api, name, args, dict(kwargs), self.open_chunk))
        if name in self.fail_on:
            self.fail_on[name] -= 1
            if self.fail_on[name] == 0:
                raise RuntimeError(f"fake Maya: injected failure in {name}")

    def _capture(self, names, connections: bool):
        nodes = {n: copy.deepcopy(self.nodes.get(n)) for n in names}
        return nodes, (dict(self.connections) if connections else None)

    def _restore(self, captured):
        nodes, connections = captured
        for name, node in nodes.items():
            if node is None:
                self.nodes.pop(name, None)
            else:
                self.nodes[name] = copy.deepcopy(node)
        if connections is not None:
            self.connections = dict(connections)

    @contextlib.contextmanager
    def change(self, names=(), connections=False):
        """An undoable command's change of nodes `names` (and of the connections): one undo step."""
        before = self._capture(names, connections)
        yield
        self.push_step(StateStep(self, before, self._capture(names, connections)))

    def push_step(self, step):
        self.redo_queue.clear()
        if self.chunk_depth:
            self._chunk_steps.append(step)
        else:
            self.undo_queue.append([step])

    def open(self):
        if self.chunk_depth == 0:
            self.chunk_serial += 1
            self.open_chunk = self.chunk_serial
            self._chunk_steps = []
        self.chunk_depth += 1

    def close(self):
        self.chunk_depth = max(0, self.chunk_depth - 1)
        if self.chunk_depth == 0 and self.open_chunk is not None:
            if self._chunk_steps:  # an empty chunk leaves nothing on the queue, as in Maya
                self.undo_queue.append(self._chunk_steps)
            self._chunk_steps = []
            self.open_chunk = None

    def undo(self):
        if self.undo_queue:
            entry = self.undo_queue.pop()
            for step in reversed(entry):
                step.undoIt()
            self.redo_queue.append(entry)

    def redo(self):
        if self.redo_queue:
            entry = self.redo_queue.pop()
            for step in entry:
                step.redoIt()
            self.undo_queue.append(entry)

    # --- nodes -------------------------------------------------------------------------------
    def resolve(self, name: str) -> Node:
        short = name.split(".")[0].split("|")[-1]
        if short not in self.nodes:
            raise RuntimeError(f"No object matches name: {name}")
        return self.nodes[short]

    def exists(self, name: str) -> bool:
        return name.split("|")[-1] in self.nodes

    def unique_name(self, base: str) -> str:
        if base not in self.nodes:
            return base
        base = base.rstrip("0123456789") or base
        n = 1
        while f"{base}{n}" in self.nodes:
            n += 1
        return f"{base}{n}"

    def add(self, type_: str, name: str, parent: str | None = None) -> Node:
        node = Node(self.unique_name(name), type_, self.resolve(parent).name if parent else None)
        if type_ in ("joint", "transform"):
            node.attrs.update(
                {"translate": [0.0, 0.0, 0.0], "rotate": [0.0, 0.0, 0.0], "rotateOrder": 0, "scale": [1.0, 1.0, 1.0]}
            )
        if type_ == "joint":
            node.attrs.update({"jointOrient": [0.0, 0.0, 0.0], "rotateAxis": [0.0, 0.0, 0.0]})
        if type_.startswith("animCurve"):
            node.keys = []
        if type_ == "timeSliderBookmark":
            node.attrs.update({"name": "", "timeRangeStart": 0.0, "timeRangeStop": 0.0})
        self.nodes[node.name] = node
        return node

    def full_path(self, name: str) -> str:
        node = self.resolve(name)
        parts = [node.name]
        while node.parent:
            node = self.nodes[node.parent]
            parts.append(node.name)
        return "|" + "|".join(reversed(parts))

    def children(self, name: str | None) -> list[Node]:
        short = self.resolve(name).name if name else None
        return [n for n in self.nodes.values() if n.parent == short]

    def delete(self, name: str):
        node = self.resolve(name)
        for c in self.children(node.name):
            self.delete(c.name)
        if node.type == "animLayer" and "_children" not in node.attrs:  # a layer (not the root) goes
            from maya_fake.anim_layers import ROOT, _remove_from_layers

            for plug in list(node.attrs["_plugs"]):
                self.nodes.pop(node.attrs["_plugs"].pop(plug) or "", None)
                if not any(
                    plug in n.attrs["_plugs"]
                    for n in self.nodes.values()
                    if n.type == "animLayer" and n.name != ROOT and n is not node
                ):
                    _remove_from_layers(plug, delete_curves=True)
            self.nodes[ROOT].attrs["_children"].remove(node.name)
        del self.nodes[node.name]
        for other in self.nodes.values():  # a deleted anim curve leaves its layer's plug without a curve
            if other.type == "animLayer":
                for plug, curve in other.attrs["_plugs"].items():
                    if curve == node.name:
                        other.attrs["_plugs"][plug] = None
        for dst, src in list(self.connections.items()):
            if dst.split(".")[0] == node.name or src.split(".")[0] == node.name:
                del self.connections[dst]

    # --- attributes (internal units) -----------------------------------------------------------
    @staticmethod
    def split_plug(plug: str):
        node, attr = plug.split("|")[-1].split(".", 1)
        comp = None
        for base in ("translate", "rotate", "jointOrient", "rotateAxis", "scale"):
            if attr.startswith(base) and attr[len(base) :] in ("X", "Y", "Z"):
                comp = "XYZ".index(attr[len(base) :])
                attr = base
        return node, attr, comp

    def evaluate(self, curve: Node, time: float) -> float:
        keys = sorted(curve.keys)
        if not keys:
            return 0.0
        if time <= keys[0][0]:
            return keys[0][1]
        for (t0, v0), (t1, v1) in zip(keys, keys[1:]):
            if time <= t1:
                return v0 + (v1 - v0) * (time - t0) / (t1 - t0)
        return keys[-1][1]

    def value(self, node: Node, attr: str, comp=None):
        """Internal-unit value of `node.attr[comp]`, evaluated through any input anim curve."""
        if attr not in node.attrs:
            raise RuntimeError(f"No attribute '{attr}' on {node.name}")
        v = node.attrs[attr]
        if isinstance(v, list):
            v = list(v)
            for i, axis in enumerate("XYZ"):
                src = self.connections.get(f"{node.name}.{attr}{axis}")
                if src and self.nodes[src.split(".")[0]].type.startswith("animBlend"):
                    from maya_fake.anim_layers import layered_value

                    v[i] = layered_value(self, f"{node.name}.{attr}{axis}", self.current_time)
                elif src:
                    v[i] = self.evaluate(self.nodes[src.split(".")[0]], self.current_time)
            return v if comp is None else v[comp]
        return v

    def local_matrix(self, node: Node) -> np.ndarray:
        m = np.eye(4)
        if node.type not in ("joint", "transform"):
            return m
        r = euler_matrix(self.value(node, "rotate"), ORDERS[node.attrs["rotateOrder"]])
        if node.type == "joint":
            r = euler_matrix(self.value(node, "jointOrient")) @ r @ euler_matrix(self.value(node, "rotateAxis"))
        m[:3, :3] = r @ np.diag(self.value(node, "scale"))
        m[:3, 3] = self.value(node, "translate")
        return m

    def world_matrix(self, name: str) -> np.ndarray:
        """Column-vector 4x4 world matrix of a node (cm)."""
        node = self.resolve(name)
        m = self.local_matrix(node)
        while node.parent:
            node = self.nodes[node.parent]
            m = self.local_matrix(node) @ m
        return m

    # --- unit conversion for cmds ---------------------------------------------------------------
    def to_ui(self, attr: str, v):
        if attr not in LINEAR_ATTRS + ANGULAR_ATTRS:
            return v
        k = self.ui_factor(attr)
        return [x / k for x in v] if isinstance(v, list) else v / k

    def to_internal(self, attr: str, v):
        if attr not in LINEAR_ATTRS + ANGULAR_ATTRS:
            return v
        k = self.ui_factor(attr)
        return [x * k for x in v] if isinstance(v, list) else v * k

    def ui_factor(self, attr: str) -> float:
        if attr in LINEAR_ATTRS:
            return LINEAR_CM[self.units["linear"]]
        if attr in ANGULAR_ATTRS:
            return math.pi / 180.0 if self.units["angle"] == "deg" else 1.0
        return 1.0

    # --- helpers for tests (not Maya calls) -----------------------------------------------------
    def make_curve(self, name: str, cvs_cm, parent_translate_cm=(0.0, 0.0, 0.0)) -> str:
        """A degree-1 NURBS curve: transform `name` with shape `nameShape` (cvs in object space, cm)."""
        t = self.add("transform", name)
        t.attrs["translate"] = list(parent_translate_cm)
        shape = self.add("nurbsCurve", name + "Shape", t.name)
        shape.cvs = [list(map(float, p)) for p in cvs_cm]
        return t.name

    def make_mesh(self, name: str, points_cm, triangles) -> str:
        t = self.add("transform", name)
        shape = self.add("mesh", name + "Shape", t.name)
        shape.points = [list(map(float, p)) for p in points_cm]
        shape.triangles = [list(map(int, f)) for f in triangles]
        return t.name

    def run_deferred(self) -> int:
        """Run what `maya.utils.executeDeferred` queued (Maya runs it on the main thread when idle)."""
        n = 0
        while self.deferred:
            fn, args, kwargs = self.deferred.pop(0)
            fn(*args, **kwargs)
            n += 1
        return n

    def fire_attribute_change(self, plug: str) -> int:
        """Run the scriptJobs watching `plug` (or its node's compound parent), as Maya does after a change."""
        fired = 0
        for watched, fn in list(self.script_jobs.values()):
            if watched == plug or plug.startswith(watched):
                fn()
                fired += 1
        return fired

    def calls_named(self, name: str) -> list[Call]:
        return [c for c in self.calls if c.name == name]

    def anim_curves(self) -> dict[str, Node]:
        """Destination plug -> anim curve node, for every connected curve; a plug in animation layers maps to
        its curve on the lowest layer holding one (the generated layer)."""
        out = {
            dst: self.nodes[src.split(".")[0]]
            for dst, src in self.connections.items()
            if self.nodes[src.split(".")[0]].type.startswith("animCurve")
        }
        root = self.nodes.get("BaseAnimation")
        for name in root.attrs["_children"] if root is not None else []:
            for plug, curve in self.nodes[name].attrs["_plugs"].items():
                if curve and plug not in out:
                    out[plug] = self.nodes[curve]
        return out


SCENE = Scene()


def recorded(fn):
    """A fake `maya.cmds` command: every call lands in `SCENE.calls` before it runs."""

    @functools.wraps(fn)
    def call(*args, **kwargs):
        SCENE.record("cmds", fn.__name__, args, kwargs)
        return fn(*args, **kwargs)

    return call
