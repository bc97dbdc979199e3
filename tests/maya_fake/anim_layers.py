"""The recorder's animation layers: `animLayer`, `setKeyframe(animLayer=...)` and `bakeResults`, with only
flags Maya's commands have (re-exported by `maya.cmds`), and the layered evaluation of a plug.

Kept as data, not as Maya's blend-node chain: an `animLayer` node holds `_plugs` {plug: its anim curve on that
layer, or None}, the root layer (`BaseAnimation`, made with the first layer as Maya does) also `_children` (the
layers in evaluation order, first = just above the base) and, per plug, the base curve. A plug in a layer is
driven by one `animBlendNodeAdditiveDL`/`DA` node (so `setAttr` refuses it and `listConnections(type=
"animCurve")` finds none, as in Maya); its value is the base (curve, else the static value), then each unmuted
layer in order: an override layer replaces it (by weight), an additive one adds its curve's value, per
component (Maya's default rotation accumulation). Every command is one undo step.
"""

from __future__ import annotations

from maya_fake.scene import ANGULAR_ATTRS, SCENE
from maya_fake.scene import recorded as _recorded

__all__ = ["animLayer", "bakeResults", "setKeyframe"]
ROOT = "BaseAnimation"


def _layers():
    return [n for n in SCENE.nodes.values() if n.type == "animLayer"]


def _plug_name(plug: str) -> str:
    node, attr = plug.split("|")[-1].split(".", 1)
    return f"{SCENE.resolve(node).name}.{attr}"


def _all_touched(*extra, curves=False):
    """The nodes a layer command may change: layers, blend nodes (and anim curves), and `extra`."""
    kinds = ("animLayer", "animBlend") + (("animCurve",) if curves else ())
    return [n.name for n in SCENE.nodes.values() if n.type.startswith(kinds)] + [e for e in extra if e]


def _blend_name(plug: str) -> str | None:
    """The blend node `_add_to_layer` makes for `plug` (None when it is in a layer already)."""
    if plug in SCENE.nodes[ROOT].attrs["_plugs"]:
        return None
    node, _, _ = SCENE.split_plug(plug)
    return SCENE.unique_name(f"{node}_{plug.split('.', 1)[1]}_blend")


def _add_to_layer(layer, plug: str) -> None:
    """Put `plug` in `layer`: the first time in any layer, a blend node takes over its input (the base curve,
    if any, moves under the root layer)."""
    root = SCENE.nodes[ROOT]
    name = _blend_name(plug)
    if name is not None:
        old = SCENE.connections.pop(plug, None)
        root.attrs["_plugs"][plug] = old.split(".")[0] if old else None
        _, attr, _ = SCENE.split_plug(plug)
        kind = "animBlendNodeAdditiveDA" if attr in ANGULAR_ATTRS else "animBlendNodeAdditiveDL"
        blend = SCENE.add(kind, name)
        blend.attrs["_plug"] = plug
        SCENE.connections[plug] = blend.name + ".output"
    layer.attrs["_plugs"].setdefault(plug, None)


def _remove_from_layers(plug: str, delete_curves: bool) -> list:
    """Take `plug` out of every layer (its blend node goes; the base curve drives it again). Returns the
    layer curves that were on it."""
    root = SCENE.nodes[ROOT]
    curves = []
    for layer in _layers():
        if layer.name != ROOT and plug in layer.attrs["_plugs"]:
            c = layer.attrs["_plugs"].pop(plug)
            if c:
                curves.append(c)
    base = root.attrs["_plugs"].pop(plug, None)
    src = SCENE.connections.pop(plug, None)
    if src:
        SCENE.nodes.pop(src.split(".")[0], None)
    if base:
        SCENE.connections[plug] = base + ".output"
    if delete_curves:
        for c in curves:
            SCENE.nodes.pop(c, None)
    return curves


def layered_value(scene, plug: str, time: float) -> float:
    node, attr, comp = scene.split_plug(plug)
    root = scene.nodes[ROOT]
    base = root.attrs["_plugs"].get(plug)
    static = scene.nodes[node].attrs[attr]
    value = scene.evaluate(scene.nodes[base], time) if base else (static[comp] if comp is not None else static)
    for name in root.attrs["_children"]:
        layer = scene.nodes[name]
        if layer.attrs["mute"] or plug not in layer.attrs["_plugs"]:
            continue
        curve = layer.attrs["_plugs"][plug]
        mine = scene.evaluate(scene.nodes[curve], time) if curve else (value if layer.attrs["override"] else 0.0)
        w = layer.attrs["weight"]
        value = value + w * (mine - value) if layer.attrs["override"] else value + w * mine
    return value


def layer_curves(layer: str) -> dict:
    """{plug: anim curve node} of one layer (a test helper, not a Maya call)."""
    return {p: SCENE.nodes[c] for p, c in SCENE.nodes[layer].attrs["_plugs"].items() if c}


@_recorded
def animLayer(
    *args,
    query=False,
    edit=False,
    override=None,
    weight=None,
    mute=None,
    attribute=None,
    removeAttribute=None,
    root=False,
    children=False,
    findCurveForPlug=None,
    moveLayerBefore=None,
    moveLayerAfter=None,
    exists=False,
):
    if query:
        if root:
            return ROOT if ROOT in SCENE.nodes else None
        layer = SCENE.resolve(args[0])
        if exists:
            return layer.type == "animLayer"
        if children:
            return list(layer.attrs.get("_children", [])) or None
        if attribute:
            return list(layer.attrs["_plugs"]) or None
        if findCurveForPlug is not None:
            plug = _plug_name(findCurveForPlug)
            curve = layer.attrs["_plugs"].get(plug)
            if layer.name == ROOT and plug not in layer.attrs["_plugs"]:
                src = SCENE.connections.get(plug)
                curve = src.split(".")[0] if src and SCENE.nodes[src.split(".")[0]].type.startswith("animC") else None
            return [curve] if curve else None
        if override:
            return layer.attrs["override"]
        if weight:
            return layer.attrs["weight"]
        raise TypeError("fake animLayer: query one flag the client uses")
    if edit:
        layer = SCENE.resolve(args[0])
        added = [_plug_name(p) for p in ([attribute] if isinstance(attribute, str) else attribute or [])]
        new = [_blend_name(p) for p in added]
        with SCENE.change(_all_touched(*new, curves=removeAttribute is not None), connections=True):
            for plug in added:
                _add_to_layer(layer, plug)
            for plug in [removeAttribute] if isinstance(removeAttribute, str) else removeAttribute or []:
                p = _plug_name(plug)
                layer.attrs["_plugs"].pop(p, None)
                if not any(p in n.attrs["_plugs"] for n in _layers() if n.name != ROOT):
                    _remove_from_layers(p, delete_curves=True)
            for flag, value in (("override", override), ("weight", weight), ("mute", mute)):
                if value is not None:
                    layer.attrs[flag] = value
            order = SCENE.nodes[ROOT].attrs["_children"]
            other = moveLayerBefore or moveLayerAfter
            if other:
                order.remove(layer.name)
                order.insert(order.index(SCENE.resolve(other).name) + (1 if moveLayerAfter else 0), layer.name)
        return layer.name
    name = SCENE.unique_name(args[0] if args else "AnimLayer1")
    with SCENE.change(_all_touched(ROOT, name), connections=True):
        if ROOT not in SCENE.nodes:
            base = SCENE.add("animLayer", ROOT)
            base.attrs.update(_plugs={}, _children=[], override=False, weight=1.0, mute=False)
        layer = SCENE.add("animLayer", name)
        layer.attrs.update(_plugs={}, override=bool(override), weight=1.0 if weight is None else weight, mute=False)
        SCENE.nodes[ROOT].attrs["_children"].append(layer.name)
    return layer.name


@_recorded
def setKeyframe(*args, animLayer=None, time=None, value=None, attribute=None):
    """Key one plug at one time (UI units); on `animLayer` its curve there is made when missing."""
    plug = _plug_name(args[0] if not attribute else f"{args[0]}.{attribute}")
    node, attr, _ = SCENE.split_plug(plug)
    layer = SCENE.nodes[animLayer] if animLayer else None
    if layer is None or layer.name == ROOT:
        raise TypeError("fake setKeyframe: only keys on an animation layer are modelled")
    if plug not in layer.attrs["_plugs"]:
        raise RuntimeError(f"setKeyframe: {plug} is not in layer {layer.name}")
    curve = layer.attrs["_plugs"][plug]
    new = None if curve else SCENE.unique_name(f"{node}_{plug.split('.', 1)[1]}_{layer.name}")
    with SCENE.change([layer.name] + [c for c in (curve, new) if c]):
        if new:
            SCENE.add("animCurveTA" if attr in ANGULAR_ATTRS else "animCurveTL", new)
            layer.attrs["_plugs"][plug] = curve = new
        keys = [k for k in SCENE.nodes[curve].keys if k[0] != float(time)]
        internal = SCENE.to_internal(attr, float(value))
        SCENE.nodes[curve].keys = sorted(keys + [(float(time), internal)])
    return 1


@_recorded
def bakeResults(
    *args,
    time=None,
    sampleBy=1.0,
    simulation=False,
    preserveOutsideKeys=False,
    removeBakedAttributeFromLayer=False,
    removeBakedAnimFromLayer=False,
    minimizeRotation=False,
):
    """Sample each plug's evaluated value on every `sampleBy` frame of `time` into its base curve."""
    plugs = [_plug_name(p) for a in args for p in (a if isinstance(a, list | tuple) else [a])]
    first, last = time
    frames = []
    f = float(first)
    while f <= last + 1e-9:
        frames.append(f)
        f += sampleBy
    new_names = {}
    for p in plugs:
        node, attr, _ = SCENE.split_plug(p)
        new_names[p] = SCENE.unique_name(f"{node}_{p.split('.', 1)[1]}")
    with SCENE.change(list(SCENE.nodes) + list(new_names.values()), connections=True):
        keep = SCENE.current_time
        samples = {}
        for p in plugs:
            node, attr, comp = SCENE.split_plug(p)
            values = []
            for t in frames:
                SCENE.current_time = t
                values.append(SCENE.value(SCENE.nodes[node], attr, comp))
            samples[p] = values
        SCENE.current_time = keep
        for p in plugs:
            if removeBakedAttributeFromLayer:
                _remove_from_layers(p, delete_curves=removeBakedAnimFromLayer)
            src = SCENE.connections.get(p)
            curve = SCENE.nodes[src.split(".")[0]] if src else None
            if curve is None or not curve.type.startswith("animCurve"):
                _, attr, _ = SCENE.split_plug(p)
                curve = SCENE.add("animCurveTA" if attr in ANGULAR_ATTRS else "animCurveTL", new_names[p])
                SCENE.connections[p] = curve.name + ".output"
            outside = [k for k in curve.keys if k[0] < first or k[0] > last] if preserveOutsideKeys else []
            curve.keys = sorted(outside + list(zip(frames, samples[p])))
    return len(plugs)
