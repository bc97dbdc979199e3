"""Fake `maya.cmds`: the subset the PFNN client calls, on `maya_fake.scene.SCENE`, every call recorded.

Each function takes only flags that Maya's command has (long names, as published in the `types-maya` stubs;
`tests/test_maya_stubs.py` compares them), so a misspelt flag is a TypeError here as it is in Maya.
Undoable commands are steps on the scene's undo queue (see `maya_fake.scene`). UI commands keep their flags
in `SCENE.ui`: create stores them, `edit=True` updates, `query=True` reads. Commands registered by a loaded
plug-in (`loadPlugin`, `MFnPlugin.registerCommand`) are attributes of this module while it is loaded.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

from maya_fake.anim_layers import *  # noqa: F403  (animLayer, setKeyframe, bakeResults)
from maya_fake.scene import SCENE
from maya_fake.scene import recorded as _recorded
from maya_fake.ui_cmds import *  # noqa: F403  (the UI commands)


# --- units, time, undo ---------------------------------------------------------------------------------
@_recorded
def currentUnit(query=False, linear=None, time=None, angle=None):
    if query:
        key = "linear" if linear else "time" if time else "angle"
        return SCENE.units[key]
    for key, value in (("linear", linear), ("time", time), ("angle", angle)):
        if value:
            SCENE.units[key] = value


@_recorded
def upAxis(query=False, axis=False):
    return SCENE.up_axis


@_recorded
def playbackOptions(query=False, minTime=None, maxTime=None, animationStartTime=None, animationEndTime=None):
    flags = dict(
        minTime=minTime, maxTime=maxTime, animationStartTime=animationStartTime, animationEndTime=animationEndTime
    )
    if query:
        (key,) = [k for k, v in flags.items() if v]
        return SCENE.playback[key]
    SCENE.playback.update({k: float(v) for k, v in flags.items() if v is not None})


@_recorded
def undoInfo(openChunk=False, closeChunk=False, chunkName=None):
    if openChunk:
        SCENE.open()
    if closeChunk:
        SCENE.close()


@_recorded
def undo():
    SCENE.undo()


@_recorded
def redo():
    SCENE.redo()


@_recorded
def currentTime(time, update=True):
    SCENE.current_time = float(time)


# --- plug-ins ------------------------------------------------------------------------------------------
@_recorded
def loadPlugin(path, quiet=False):
    """Import the plug-in file and run its `initializePlugin` (as Maya does with a Python plug-in)."""
    name = Path(path).stem
    if name in SCENE.plugins:
        return [name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "maya_useNewAPI"):
        raise RuntimeError(f"fake Maya: {path} does not declare maya_useNewAPI (an API 1.0 plug-in)")
    SCENE.plugins[name] = module
    from maya.api import OpenMaya

    module.initializePlugin(OpenMaya.MObject(name))
    return [name]


@_recorded
def unloadPlugin(name, force=False):
    module = SCENE.plugins.pop(Path(name).stem)
    from maya.api import OpenMaya

    module.uninitializePlugin(OpenMaya.MObject(Path(name).stem))


@_recorded
def pluginInfo(name, query=False, loaded=False, edit=False, autoload=None):
    if query and loaded:
        return Path(name).stem in SCENE.plugins
    if edit and autoload is not None:
        SCENE.autoload[Path(name).stem] = bool(autoload)
    return None


def _run_command(name, creator):
    def command(*args):
        from maya.api import OpenMaya

        SCENE.record("cmds", name, args, {})
        cmd = creator()
        SCENE.command_result = None
        cmd.doIt(OpenMaya.MArgList(args))
        if cmd.isUndoable():
            SCENE.push_step(cmd)
        return SCENE.command_result

    command.__name__ = name
    return command


def __getattr__(name):
    if name in SCENE.commands:
        return _run_command(name, SCENE.commands[name])
    raise AttributeError(f"module 'maya.cmds' has no attribute '{name}'")


# --- nodes ---------------------------------------------------------------------------------------------
@_recorded
def objExists(name):
    return bool(name) and SCENE.exists(name.split(".")[0])


@_recorded
def nodeType(name):
    return SCENE.resolve(name).type


@_recorded
def ls(*names, long=False, selection=False, type=None):
    if selection:
        return [SCENE.full_path(n) if long else n for n in SCENE.selection]
    if type and not names:  # every node of that type, as Maya lists them
        return [SCENE.full_path(n.name) if long else n.name for n in SCENE.nodes.values() if n.type == type]
    out = []
    for n in names:
        if SCENE.exists(n):
            out.append(SCENE.full_path(n) if long else SCENE.resolve(n).name)
    return out


@_recorded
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


@_recorded
def createNode(type_, name=None, parent=None):
    new = SCENE.unique_name(name or type_ + "1")
    with SCENE.change([new]):
        return SCENE.add(type_, new, parent).name


def _subtree(name):
    node = SCENE.resolve(name)
    names = [node.name]
    for child in SCENE.children(node.name):
        names += _subtree(child.name)
    return names


@_recorded
def delete(*names):
    items = [item for n in names for item in (n if isinstance(n, (list, tuple)) else [n])]
    touched = [t for item in items for t in _subtree(item)]
    touched += [n.name for n in SCENE.nodes.values() if n.type.startswith(("animLayer", "animBlend", "animCurve"))]
    with SCENE.change(touched, connections=True):
        for item in items:
            SCENE.delete(item)


@_recorded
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
    with SCENE.change(connections=True):
        SCENE.connections[key] = f"{SCENE.resolve(s_node).name}.{src.split('.', 1)[1]}"


@_recorded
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


@_recorded
def getAttr(plug):
    node_name, attr, comp = SCENE.split_plug(plug)
    node = SCENE.resolve(node_name)
    value = SCENE.value(node, attr, comp)
    ui = SCENE.to_ui(attr, value)
    return [tuple(ui)] if isinstance(ui, list) else ui


@_recorded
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
    with SCENE.change([node.name]):
        if comp is not None:
            node.attrs[attr][comp] = internal
        elif isinstance(node.attrs[attr], list):
            node.attrs[attr] = list(internal)
        else:
            node.attrs[attr] = int(internal) if attr == "rotateOrder" else internal


@_recorded
def addAttr(node, longName=None, dataType=None, attributeType=None):
    target = SCENE.resolve(node)
    if longName in target.attrs:
        raise RuntimeError(f"addAttr: {node} already has an attribute '{longName}'")
    if attributeType not in (None, "double", "long"):
        raise TypeError(f"fake addAttr: attributeType '{attributeType}' is not modelled")
    with SCENE.change([target.name]):
        target.attrs[longName] = "" if dataType == "string" else 0 if attributeType == "long" else 0.0


@_recorded
def attributeQuery(name, node=None, exists=False):
    return name in SCENE.resolve(node).attrs


@_recorded
def select(*names, clear=False):
    SCENE.selection = [] if clear else [SCENE.resolve(n).name for n in names]


@_recorded
def internalVar(userScriptDir=False):
    return SCENE.user_script_dir


# --- progress and messages -----------------------------------------------------------------------------
@_recorded
def progressWindow(
    query=False,
    edit=False,
    endProgress=False,
    isCancelled=False,
    title=None,
    status=None,
    progress=None,
    maxValue=None,
    isInterruptable=None,
):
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


@_recorded
def confirmDialog(title=None, message=None, button=None, icon=None):
    SCENE.dialogs.append(dict(title=title, message=message, button=button, icon=icon))
    return "OK"


@_recorded
def inViewMessage(assistMessage=None, position=None, fade=False):
    SCENE.dialogs.append(dict(assistMessage=assistMessage, position=position, fade=fade))


@_recorded
def warning(message):
    SCENE.dialogs.append({"warning": message})


# --- script jobs -----------------------------------------------------------------------------------------
@_recorded
def scriptJob(attributeChange=None, allChildren=False, killWithScene=False, kill=None, force=False, exists=None):
    """`attributeChange=(plug, callable)` registers a job (its id returned); `kill=id` removes it; `exists=id`.
    Tests fire the jobs with `SCENE.fire_attribute_change(plug)`."""
    if exists is not None:
        return exists in SCENE.script_jobs
    if kill is not None:
        for job in [kill] if isinstance(kill, int) else kill:
            SCENE.script_jobs.pop(job, None)
        return None
    plug, fn = attributeChange
    node, _, attr = plug.partition(".")
    target = SCENE.resolve(node)
    if attr.rstrip("XYZ") not in target.attrs and attr not in ("controlPoints", "pnts"):
        raise RuntimeError(f"scriptJob: {plug} is not an attribute")
    job = max(SCENE.script_jobs, default=0) + 1
    SCENE.script_jobs[job] = (f"{target.name}.{attr}", fn)
    return job
