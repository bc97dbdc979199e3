"""The Crowd section of the PFNN window (maya.cmds UI): avoidance on/off, the corridor, the character's
priority and radius, "Store on character root" and "Animate selected characters", and the avoidance report.
It moves values between the controls and `crowd`; every UserError is shown in a dialog."""

from __future__ import annotations

from maya import cmds

from . import crowd
from .errors import UserError

C = {
    "avoid": "pfnnCrowdAvoidance",
    "corridor": "pfnnCrowdCorridor",
    "priority": "pfnnCrowdPriority",
    "radius": "pfnnCrowdRadius",
    "report": "pfnnCrowdReport",
}


def _ui():
    from . import ui

    return ui


def options() -> crowd.CrowdOptions:
    return crowd.CrowdOptions(
        avoidance=bool(cmds.checkBoxGrp(C["avoid"], query=True, value1=True)),
        corridor_cm=float(cmds.floatFieldGrp(C["corridor"], query=True, value1=True)),
    )


def on_store(*_) -> None:
    ui = _ui()
    try:
        text = crowd.store_character(
            ui.read_settings(),
            int(cmds.intFieldGrp(C["priority"], query=True, value1=True)),
            float(cmds.floatFieldGrp(C["radius"], query=True, value1=True)),
        )
    except UserError as err:
        ui.show_error(str(err))
        return
    ui.show_info(text)


def show_report(lines) -> None:
    cmds.textScrollList(C["report"], edit=True, removeAll=True)
    for line in lines:
        cmds.textScrollList(C["report"], edit=True, append=line)


def on_animate(*_) -> None:
    ui = _ui()
    try:
        outcome = crowd.generate_crowd(ui.read_settings(), options=options())
    except UserError as err:
        cmds.text(ui.C["status"], edit=True, label="nothing changed: " + str(err).split(":")[0])
        ui.show_error(str(err))
        return
    show_report(outcome.lines)
    first = min(c[2] for c in outcome.characters)
    last = max(c[3] for c in outcome.characters)
    text = (
        f"{outcome.lines[0]} -- keyed {len(outcome.characters)} characters ({first:g}-{last:g}), "
        f"{sum(c[4] for c in outcome.characters)} keys; Ctrl+Z undoes them all"
    )
    cmds.text(ui.C["status"], edit=True, label=text)
    ui.show_info(text)


def add_section() -> None:
    """The Crowd frame, in the window's column layout."""
    cmds.frameLayout(label="Crowd: every selected character root on its own curve, one request", marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    cmds.checkBoxGrp(
        C["avoid"],
        label="Avoidance",
        value1=True,
        annotation="Characters give way to each other along their own paths (slow down or wait, then go on)",
    )
    cmds.floatFieldGrp(C["corridor"], label="Corridor (cm)", value1=0.0)
    cmds.intFieldGrp(C["priority"], label="Priority (this root)", value1=0)
    cmds.floatFieldGrp(C["radius"], label="Radius cm (0: 30 x scale)", value1=0.0)
    cmds.button(label="Store curve, rows and priority on character root", command=on_store)
    cmds.button(label="Animate selected characters", height=30, command=on_animate)
    cmds.textScrollList(C["report"], numberOfRows=5, append=[])
    cmds.setParent("..")
    cmds.setParent("..")
