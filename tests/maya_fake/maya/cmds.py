"""Fake `maya.cmds`: the subset the PFNN client calls, on `maya_fake.scene.SCENE`, every call recorded.

Undoable commands snapshot the scene when no chunk is open (one undo step each), as Maya's queue does.
UI commands keep their flags in `SCENE.ui`: create stores them, `edit=True` updates, `query=True` reads.
"""

from __future__ import annotations

import functools

from maya_fake.scene import SCENE


def _recorded(undoable=False):
    def wrap(fn):
        @functools.wraps(fn)
        def call(*args, **kwargs):
            SCENE.record("cmds", fn.__name__, args, kwargs)
            if undoable and not (kwargs.get("query") or kwargs.get("q")):
                SCENE.before_change()
            return fn(*args, **kwargs)

        return call

    return wrap


# --- units, time, undo ---------------------------------------------------------------------------------
@_recorded()
def currentUnit(query=False, linear=None, time=None, angle=None):
    if query:
        key = "linear" if linear else "time" if time else "angle"
        return SCENE.units[key]
    for key, value in (("linear", linear), ("time", time), ("angle", angle)):
        if value:
            SCENE.units[key] = value


@_recorded()
def upAxis(query=False, axis=False):
    return SCENE.up_axis


@_recorded()
def playbackOptions(query=False, **flags):
    if query:
        (key,) = [k for k, v in flags.items() if v]
        return SCENE.playback[key]
    SCENE.playback.update({k: float(v) for k, v in flags.items()})


@_recorded()
def undoInfo(openChunk=False, closeChunk=False, chunkName=None, query=False, **_):
    if openChunk:
        SCENE.open()
    if closeChunk:
        SCENE.close()


@_recorded()
def undo():
    SCENE.undo()


@_recorded()
def currentTime(value=None, query=False):
    if query:
        return SCENE.current_time
    SCENE.current_time = float(value)


# --- nodes ---------------------------------------------------------------------------------------------
@_recorded()
def objExists(name):
    return bool(name) and SCENE.exists(name.split(".")[0])


@_recorded()
def nodeType(name):
    return SCENE.resolve(name).type


@_recorded()
def ls(*names, long=False, selection=False, type=None):
    if selection:
        return [SCENE.full_path(n) if long else n for n in SCENE.selection]
    out = []
    for n in names:
        if SCENE.exists(n):
            out.append(SCENE.full_path(n) if long else SCENE.resolve(n).name)
    return out


@_recorded()
def listRelatives(name, allDescendents=False, shapes=False, parent=False, type=None, fullPath=False):
    node = SCENE.resolve(name)
    if parent:
        found = [SCENE.nodes[node.parent]] if node.parent else []
    elif allDescendents:
        found, todo = [], SCENE.children(node.name)
        while todo:
            n = todo.pop(0)
            found.append(n)
            todo.extend(SCENE.children(n.name))
    else:
        found = SCENE.children(node.name)
    if shapes:
        found = [n for n in found if n.type in ("mesh", "nurbsCurve")]
    if type:
        found = [n for n in found if n.type == type]
    if not found:
        return None
    return [SCENE.full_path(n.name) if fullPath else n.name for n in found]


@_recorded(undoable=True)
def createNode(type_, name=None, parent=None):
    return SCENE.add(type_, name or type_ + "1", parent).name


@_recorded(undoable=True)
def delete(*names):
    for n in names:
        for item in n if isinstance(n, (list, tuple)) else [n]:
            SCENE.delete(item)


@_recorded(undoable=True)
def connectAttr(src, dst, force=False):
    s_node, _, _ = SCENE.split_plug(src)
    d_node, attr, comp = SCENE.split_plug(dst)
    SCENE.resolve(s_node)
    node = SCENE.resolve(d_node)
    if attr not in node.attrs:
        raise RuntimeError(f"connectAttr: no attribute {dst}")
    key = f"{node.name}.{dst.split('.', 1)[1]}"
    if key in SCENE.connections and not force:
        raise RuntimeError(f"connectAttr: {dst} is already connected")
    SCENE.connections[key] = f"{SCENE.resolve(s_node).name}.{src.split('.', 1)[1]}"


@_recorded()
def listConnections(plug, source=True, destination=True, type=None):
    node_name, _, _ = SCENE.split_plug(plug)
    key = f"{SCENE.resolve(node_name).name}.{plug.split('.', 1)[1]}"
    src = SCENE.connections.get(key) if source else None
    if not src:
        return None
    node = SCENE.nodes[src.split(".")[0]]
    if type == "animCurve" and not node.type.startswith("animCurve"):
        return None
    return [node.name]


@_recorded()
def getAttr(plug):
    node_name, attr, comp = SCENE.split_plug(plug)
    node = SCENE.resolve(node_name)
    value = SCENE.value(node, attr, comp)
    ui = SCENE.to_ui(attr, value)
    return [tuple(ui)] if isinstance(ui, list) else ui


@_recorded(undoable=True)
def setAttr(plug, *values, type=None):
    node_name, attr, comp = SCENE.split_plug(plug)
    node = SCENE.resolve(node_name)
    if attr not in node.attrs:
        raise RuntimeError(f"setAttr: no attribute {plug}")
    axes = "XYZ" if comp is None and isinstance(node.attrs[attr], list) else (None,)
    for axis in axes:
        sub = f"{node.name}.{attr}{axis}" if axis else f"{node.name}.{plug.split('.', 1)[1]}"
        if sub in SCENE.connections:
            raise RuntimeError(f"setAttr: The attribute '{sub}' is locked or connected and cannot be modified.")
    internal = SCENE.to_internal(attr, list(values) if len(values) > 1 else values[0])
    if comp is not None:
        node.attrs[attr][comp] = internal
    elif isinstance(node.attrs[attr], list):
        node.attrs[attr] = list(internal)
    else:
        node.attrs[attr] = int(internal) if attr == "rotateOrder" else internal


@_recorded(undoable=True)
def addAttr(node, longName=None, dataType=None):
    target = SCENE.resolve(node)
    if longName in target.attrs:
        raise RuntimeError(f"addAttr: {node} already has an attribute '{longName}'")
    target.attrs[longName] = "" if dataType == "string" else 0.0


@_recorded()
def attributeQuery(name, node=None, exists=False):
    return name in SCENE.resolve(node).attrs


@_recorded()
def select(*names, clear=False):
    SCENE.selection = [] if clear else [SCENE.resolve(n).name for n in names]


# --- progress and messages -----------------------------------------------------------------------------
@_recorded()
def progressWindow(query=False, edit=False, endProgress=False, isCancelled=False, **flags):
    p = SCENE.progress
    if query and isCancelled:
        return p["cancelled"]
    if endProgress:
        p["active"] = False
        return None
    if edit:
        p["edits"] += 1
        if p["cancel_after_edits"] is not None and p["edits"] >= p["cancel_after_edits"]:
            p["cancelled"] = True
        return None
    p.update(active=True, edits=0, cancelled=False)
    return True


@_recorded()
def confirmDialog(**flags):
    SCENE.dialogs.append(flags)
    return "OK"


@_recorded()
def inViewMessage(**flags):
    SCENE.dialogs.append(flags)


@_recorded()
def warning(message):
    SCENE.dialogs.append({"warning": message})


# --- UI ------------------------------------------------------------------------------------------------
_QUERY_ALIASES = {"value": ("value", "value1", "text", "select"), "text": ("text",)}


def _control(kind):
    def control(*args, query=False, edit=False, exists=False, **flags):
        SCENE.record("cmds", kind, args, dict(flags, query=query, edit=edit))
        if exists:
            return bool(args) and args[0] in SCENE.ui
        if query:
            state = SCENE.ui[args[0]]
            (flag,) = flags
            return state.get(flag)
        if edit:
            state = SCENE.ui[args[0]]
            if kind == "textScrollList":
                if flags.pop("removeAll", False):
                    state["allItems"] = []
                if "append" in flags:
                    state.setdefault("allItems", []).append(flags.pop("append"))
                if "removeIndexedItem" in flags:
                    del state["allItems"][flags.pop("removeIndexedItem") - 1]
            state.update(flags)
            if kind == "optionMenuGrp" and "value" in flags:
                state["value"] = flags["value"]
            return args[0]
        name = args[0] if args else f"{kind}{len(SCENE.ui) + 1}"
        state = dict(flags, kind=kind, parent=SCENE.ui_parent)
        if kind == "textScrollList":
            state["allItems"] = list(flags.get("append", []))
        SCENE.ui[name] = state
        if kind in ("window", "columnLayout", "rowLayout", "frameLayout", "formLayout", "rowColumnLayout", "menu"):
            SCENE.ui_parent = name
        if kind == "optionMenuGrp":
            SCENE.ui_option_menu = name
        return name

    control.__name__ = kind
    return control


for _kind in (
    "window",
    "columnLayout",
    "rowLayout",
    "frameLayout",
    "formLayout",
    "rowColumnLayout",
    "menu",
    "textFieldGrp",
    "textFieldButtonGrp",
    "optionMenuGrp",
    "checkBoxGrp",
    "intFieldGrp",
    "floatFieldGrp",
    "textScrollList",
    "button",
    "text",
    "separator",
    "showWindow",
):
    globals()[_kind] = _control(_kind)


@_recorded()
def menuItem(*args, label=None, parent=None, command=None, **flags):
    target = parent or SCENE.ui_option_menu or SCENE.ui_parent
    name = f"menuItem{len(SCENE.ui) + 1}"
    SCENE.ui[name] = {"kind": "menuItem", "label": label, "parent": target, "command": command}
    owner = SCENE.ui.get(target)
    if owner is not None and owner["kind"] == "optionMenuGrp":
        owner.setdefault("items", []).append(label)
        owner.setdefault("value", label)
    return name


@_recorded()
def setParent(*args, menu=False):
    if menu:
        SCENE.ui_option_menu = None
        return
    if args and args[0] == "..":
        parent = SCENE.ui.get(SCENE.ui_parent, {}).get("parent")
        SCENE.ui_parent = parent
    elif args:
        SCENE.ui_parent = args[0]
    SCENE.ui_option_menu = None


@_recorded()
def deleteUI(name, window=False):
    for key in [k for k, v in SCENE.ui.items() if k == name or v.get("parent") == name]:
        SCENE.ui.pop(key, None)
