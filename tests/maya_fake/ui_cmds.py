"""The fake `maya.cmds` UI commands (re-exported by `maya.cmds`): each takes only the flags in CONTROL_FLAGS,
all of them Maya's. Create stores a control's flags in `SCENE.ui`, `edit=True` updates, `query=True` reads."""

from __future__ import annotations

import inspect

from maya_fake.scene import SCENE
from maya_fake.scene import recorded as _recorded

__all__ = ["CONTROL_FLAGS", "deleteUI", "menuItem", "setParent"]

# The flags each fake control takes (all of them Maya's): what the client and the tests use.
CONTROL_FLAGS = {
    "window": ("query", "edit", "exists", "title", "widthHeight"),
    "columnLayout": ("query", "edit", "exists", "adjustableColumn", "rowSpacing"),
    "frameLayout": ("query", "edit", "exists", "label", "collapsable", "marginWidth"),
    "menu": ("query", "edit", "exists", "label", "parent", "tearOff"),
    "textFieldGrp": ("query", "edit", "exists", "annotation", "label", "text"),
    "textFieldButtonGrp": ("query", "edit", "exists", "annotation", "label", "text", "buttonLabel", "buttonCommand"),
    "optionMenuGrp": ("query", "edit", "exists", "annotation", "label", "value"),
    "checkBoxGrp": ("query", "edit", "exists", "annotation", "label", "value1", "changeCommand"),
    "floatFieldGrp": ("query", "edit", "exists", "annotation", "label", "value1"),
    "intFieldGrp": ("query", "edit", "exists", "annotation", "label", "value1"),
    "textScrollList": (
        "query",
        "edit",
        "exists",
        "numberOfRows",
        "allowMultiSelection",
        "append",
        "allItems",
        "selectIndexedItem",
        "removeAll",
        "removeIndexedItem",
    ),
    "button": ("query", "edit", "exists", "annotation", "label", "command", "height"),
    "text": ("query", "edit", "exists", "annotation", "label", "align"),
    "showWindow": (),
}
LAYOUTS = ("window", "columnLayout", "frameLayout", "menu")


def _control(kind):
    allowed = CONTROL_FLAGS[kind]

    def control(*args, **flags):
        unknown = sorted(set(flags) - set(allowed))
        if unknown:
            raise TypeError(f"{kind}() got an unexpected keyword argument '{unknown[0]}'")
        query, edit, exists = (flags.pop(k, False) for k in ("query", "edit", "exists"))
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
            return args[0]
        name = args[0] if args else f"{kind}{len(SCENE.ui) + 1}"
        state = dict(flags, kind=kind, parent=SCENE.ui_parent)
        if kind == "textScrollList":
            state["allItems"] = list(flags.get("append", []))
        SCENE.ui[name] = state
        if kind in LAYOUTS:
            SCENE.ui_parent = name
        if kind == "optionMenuGrp":
            SCENE.ui_option_menu = name
        return name

    control.__name__ = kind
    control.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [inspect.Parameter("args", inspect.Parameter.VAR_POSITIONAL)]
        + [inspect.Parameter(f, inspect.Parameter.KEYWORD_ONLY, default=None) for f in allowed]
    )
    return control


for _kind in CONTROL_FLAGS:
    globals()[_kind] = _control(_kind)


@_recorded
def menuItem(*args, label=None, parent=None, command=None):
    target = parent or SCENE.ui_option_menu or SCENE.ui_parent
    name = f"menuItem{len(SCENE.ui) + 1}"
    SCENE.ui[name] = {"kind": "menuItem", "label": label, "parent": target, "command": command}
    owner = SCENE.ui.get(target)
    if owner is not None and owner["kind"] == "optionMenuGrp":
        owner.setdefault("items", []).append(label)
        owner.setdefault("value", label)
    return name


@_recorded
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


@_recorded
def deleteUI(name, window=False):
    for key in [k for k, v in SCENE.ui.items() if k == name or v.get("parent") == name]:
        SCENE.ui.pop(key, None)


__all__ += list(CONTROL_FLAGS)
