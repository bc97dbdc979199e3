"""The PFNN window and menu (maya.cmds UI). Maya-facing; it only moves values between the controls and
`Settings` and calls `workflow`. Every UserError is shown in a dialog, never raised into Maya.
"""

from __future__ import annotations

from maya import cmds
from maya import utils as maya_utils

from pfnn_locomotion.client import contract

from . import crowd_ui, iterate, live, scene_read, workflow
from .errors import UserError
from .settings import END_FACINGS, RIG_PRESETS, Settings, listed_row, parse_row, set_rows_option, strip_summary

WINDOW = "pfnnLocomotionWindow"
MENU = "pfnnLocomotionMenu"
C = {  # control names
    "server": "pfnnServer",
    "token": "pfnnToken",
    "tls": "pfnnUseTls",
    "tls_ca": "pfnnTlsCa",
    "insecure": "pfnnAllowInsecureToken",
    "root": "pfnnRoot",
    "curve": "pfnnCurve",
    "terrain": "pfnnTerrain",
    "gaits": "pfnnGaits",
    "gait_row": "pfnnGaitRow",
    "mode": "pfnnMode",
    "foot_ik": "pfnnFootIk",
    "start": "pfnnStartFrame",
    "fps": "pfnnFps",
    "status": "pfnnStatus",
    "preset": "pfnnRigPreset",
    "map": "pfnnJointMapList",
    "map_row": "pfnnMapRow",
    "report": "pfnnQualityReport",
    "facing": "pfnnFacing",
    "facing_yaw": "pfnnFacingYaw",
    "facing_target": "pfnnFacingTarget",
    "end_facing": "pfnnEndFacing",
    "end_target": "pfnnEndTarget",
    "live": "pfnnLive",
}
FACING_CHOICES = ("path", "backward", "fixed", "target")
LIVE: dict = {"live": None, "jobs": []}  # the window's live updater and its scriptJob ids
SCENE_FPS = "scene"


def _pick(field: str):
    def pick(*_):
        sel = cmds.ls(selection=True, long=True) or []
        cmds.textFieldButtonGrp(C[field], edit=True, text=sel[0] if sel else "")

    return pick


def _add_gait_row(*_):
    row = cmds.textFieldButtonGrp(C["gait_row"], query=True, text=True).strip()
    rows = _items(cmds.textScrollList(C["gaits"], query=True, allItems=True))
    try:
        cmds.textScrollList(C["gaits"], edit=True, append=listed_row(row, len(rows)))
    except UserError as err:
        show_error(str(err))
        return
    _notify_live()


def _show_rows(rows) -> None:
    """Refill the gait list: each row followed by what it does."""
    cmds.textScrollList(C["gaits"], edit=True, removeAll=True)
    for i, row in enumerate(rows):
        cmds.textScrollList(C["gaits"], edit=True, append=listed_row(row, i))


def _set_facing(*_):
    """The facing controls' choice on every selected gait row (face=...)."""
    choice = cmds.optionMenuGrp(C["facing"], query=True, value=True)
    value = {
        "path": "path",
        "backward": "backward",
        "fixed": f"fixed:{cmds.floatFieldGrp(C['facing_yaw'], query=True, value1=True):g}",
        "target": "target:" + cmds.textFieldButtonGrp(C["facing_target"], query=True, text=True).strip(),
    }[choice]
    rows = _items(cmds.textScrollList(C["gaits"], query=True, allItems=True))
    picked = _items(cmds.textScrollList(C["gaits"], query=True, selectIndexedItem=True))
    try:
        new = set_rows_option(rows, picked, "face", value)
    except UserError as err:
        show_error(str(err))
        return
    _show_rows(new)
    _notify_live()


def _items(answer: object) -> list:
    """A list query's answer as a list: Maya returns None when there is nothing (types-maya 0.6.1 types the
    `allItems` and `selectIndexedItem` queries as bool and int, a stub gap)."""
    return list(answer) if isinstance(answer, list | tuple) else []


def _remove_gait_row(*_):
    for index in sorted(_items(cmds.textScrollList(C["gaits"], query=True, selectIndexedItem=True)), reverse=True):
        cmds.textScrollList(C["gaits"], edit=True, removeIndexedItem=index)
    _notify_live()


def read_settings() -> Settings:
    """The window's fields as Settings."""
    fps = cmds.optionMenuGrp(C["fps"], query=True, value=True)
    start = cmds.intFieldGrp(C["start"], query=True, value1=True)
    return Settings(
        server=cmds.textFieldGrp(C["server"], query=True, text=True),
        token=cmds.textFieldGrp(C["token"], query=True, text=True),
        use_tls=bool(cmds.checkBoxGrp(C["tls"], query=True, value1=True)),
        tls_ca=cmds.textFieldGrp(C["tls_ca"], query=True, text=True),
        allow_insecure_token=bool(cmds.checkBoxGrp(C["insecure"], query=True, value1=True)),
        character_root=cmds.textFieldButtonGrp(C["root"], query=True, text=True),
        path_curve=cmds.textFieldButtonGrp(C["curve"], query=True, text=True),
        terrain_mesh=cmds.textFieldButtonGrp(C["terrain"], query=True, text=True),
        gait_rows=[strip_summary(r) for r in _items(cmds.textScrollList(C["gaits"], query=True, allItems=True))],
        mode=cmds.optionMenuGrp(C["mode"], query=True, value=True),
        foot_ik=bool(cmds.checkBoxGrp(C["foot_ik"], query=True, value1=True)),
        start_frame=float(start),
        fps=0 if fps == SCENE_FPS else int(fps),
        rig_preset=cmds.optionMenuGrp(C["preset"], query=True, value=True),
        end_facing=cmds.optionMenuGrp(C["end_facing"], query=True, value=True),
        end_facing_target=cmds.textFieldButtonGrp(C["end_target"], query=True, text=True),
        live=bool(cmds.checkBoxGrp(C["live"], query=True, value1=True)),
    )


def _status(text: str) -> None:
    cmds.text(C["status"], edit=True, label=text)


def _create_skeleton(settings: Settings) -> str | None:
    try:
        root = workflow.create_skeleton(settings)
    except UserError as err:
        show_error(str(err))
        return None
    show_info(f"created the PFNN skeleton: {root.split('|')[-1]}")
    return root


def on_create_skeleton(*_):
    root = _create_skeleton(read_settings())
    if root:
        cmds.textFieldButtonGrp(C["root"], edit=True, text=root)


def _show_map(rows) -> None:
    cmds.textScrollList(C["map"], edit=True, removeAll=True)
    for row in rows:
        cmds.textScrollList(C["map"], edit=True, append=row)
    mapped = sum(1 for r in rows if not r.endswith("(unmapped)"))
    _status(f"joint map: {mapped} of {len(rows)} joints mapped (* required), stored on the character root")


def on_detect_map(*_):
    try:
        _show_map(workflow.detect_map(read_settings()))
    except UserError as err:
        show_error(str(err))


def on_set_map_row(*_):
    row = cmds.textFieldButtonGrp(C["map_row"], query=True, text=True).strip()
    joint, _sep, bone = row.partition("=")
    try:
        _show_map(workflow.set_map_entry(read_settings(), joint.strip(), bone.strip()))
    except UserError as err:
        show_error(str(err))


def _notify_live() -> None:
    LIVE["live"] and LIVE["live"].changed()


def _stop_live() -> None:
    for job in LIVE["jobs"]:
        if cmds.scriptJob(exists=job):
            cmds.scriptJob(kill=job, force=True)
    if LIVE["live"] is not None:
        LIVE["live"].stop()
    LIVE.update(live=None, jobs=[])


def _live_done(updater) -> None:
    _status(updater.message)
    if updater.outcome is not None:
        _show_report(updater.outcome.report)


def on_live(*_) -> None:
    """The Live checkbox: watch the path curve, the terrain and the facing targets with attribute-change
    scriptJobs (and the gait rows through the window), re-animating through `live.Live`; off: stop."""
    _stop_live()
    settings = read_settings()
    if not settings.live:
        _status("live updates off")
        return
    targets = [parse_row(r, i).target for i, r in enumerate(settings.gait_rows)] + [settings.end_facing_target]
    try:
        plugs = scene_read.watched_plugs(settings.path_curve, settings.terrain_mesh, targets)
    except UserError as err:
        cmds.checkBoxGrp(C["live"], edit=True, value1=False)
        show_error(str(err))
        return
    updater = live.Live(read_settings, maya_utils.executeDeferred)
    updater.on_done = _live_done
    LIVE["live"] = updater
    LIVE["jobs"] = [
        cmds.scriptJob(attributeChange=(plug, updater.changed), allChildren=True, killWithScene=True) for plug in plugs
    ]
    _status(f"live: watching {len(plugs)} attributes; edits re-animate about 150 ms after the last one")


def _show_report(lines) -> None:
    cmds.textScrollList(C["report"], edit=True, removeAll=True)
    for line in lines:
        cmds.textScrollList(C["report"], edit=True, append=line)


def on_retime(*_):
    settings = read_settings()
    try:
        outcome = iterate.retime(settings)
    except UserError as err:
        _status("nothing changed: " + str(err).split(":")[0])
        show_error(str(err))
        return
    _show_rows(settings.gait_rows)
    _finish(outcome)


def on_bake(*_):
    try:
        text = iterate.bake(read_settings())
    except UserError as err:
        show_error(str(err))
        return
    _status(text)
    show_info(text)


def on_generate(*_):
    try:
        outcome = workflow.generate(read_settings())
    except UserError as err:
        _status("nothing changed: " + str(err).split(":")[0])
        show_error(str(err))
        return
    _finish(outcome)


def _finish(outcome) -> None:
    text = (
        f"keyed {outcome.frames} frames ({outcome.first_frame:g}-{outcome.last_frame:g}) at "
        f"{outcome.fps} fps, {outcome.keys} keys ({outcome.preset} joint map); Ctrl+Z undoes it"
    )
    if outcome.warnings:
        text += "; server: " + "; ".join(outcome.warnings)
    if outcome.report:
        text = f"{outcome.report[0]} -- {text}"
    _status(text)
    _show_report(outcome.report)
    show_info(text)


def show(settings: Settings | None = None) -> str:
    """Open (or reopen) the PFNN window, filled from `settings`."""
    s = settings or Settings()
    if cmds.window(WINDOW, exists=True):
        cmds.deleteUI(WINDOW, window=True)
    cmds.window(WINDOW, title="PFNN locomotion", widthHeight=(460, 560))
    cmds.columnLayout(adjustableColumn=True, rowSpacing=4)
    cmds.frameLayout(label="Server", collapsable=False, marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    cmds.textFieldGrp(C["server"], label="Server address", text=s.server)
    cmds.textFieldGrp(C["token"], label="Token", text=s.token)
    cmds.checkBoxGrp(C["tls"], label="TLS", value1=s.use_tls)
    cmds.textFieldGrp(C["tls_ca"], label="CA certificate (PEM)", text=s.tls_ca)
    cmds.checkBoxGrp(
        C["insecure"],
        label="Allow token without TLS",
        value1=s.allow_insecure_token,
        annotation="Send the token in clear to a server on another machine; off: without TLS only to this one",
    )
    cmds.setParent("..")
    cmds.setParent("..")
    cmds.frameLayout(label="Scene", collapsable=False, marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    for field, label, value in (
        ("root", "Character root", s.character_root),
        ("curve", "Path curve", s.path_curve),
        ("terrain", "Terrain mesh (optional)", s.terrain_mesh),
    ):
        cmds.textFieldButtonGrp(C[field], label=label, text=value, buttonLabel="<", buttonCommand=_pick(field))
    cmds.button(label="Create PFNN skeleton", command=on_create_skeleton)
    cmds.setParent("..")
    cmds.setParent("..")
    cmds.frameLayout(label="Joint map: network joint (* required) -> rig joint", marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    cmds.optionMenuGrp(C["preset"], label="Rig preset")
    for preset in ("auto",) + RIG_PRESETS:
        cmds.menuItem(label=preset)
    cmds.optionMenuGrp(C["preset"], edit=True, value=s.rig_preset)
    cmds.button(label="Detect joint map", command=on_detect_map)
    cmds.textScrollList(C["map"], numberOfRows=6, append=[])
    cmds.textFieldButtonGrp(
        C["map_row"], label="Set joint", text="LeftToeBase=", buttonLabel="Set", buttonCommand=on_set_map_row
    )
    cmds.setParent("..")
    cmds.setParent("..")
    cmds.frameLayout(label="Gaits along the path: <gait> <start>[%] [speed] [stand seconds]", marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    cmds.textScrollList(C["gaits"], numberOfRows=5, allowMultiSelection=True, append=[])
    _show_rows(s.gait_rows)
    cmds.textFieldButtonGrp(
        C["gait_row"], label="Add row", text="jog 50%", buttonLabel="Add", buttonCommand=_add_gait_row
    )
    cmds.button(label="Remove selected rows", command=_remove_gait_row)
    cmds.text(label="gaits: " + ", ".join(contract.GAITS) + "; options face=..., arrive=<frame>", align="left")
    cmds.optionMenuGrp(C["facing"], label="Facing")
    for choice in FACING_CHOICES:
        cmds.menuItem(label=choice)
    cmds.floatFieldGrp(C["facing_yaw"], label="Fixed yaw (deg)", value1=0.0)
    cmds.textFieldButtonGrp(
        C["facing_target"],
        label="Target (any transform)",
        text="",
        buttonLabel="<",
        buttonCommand=_pick("facing_target"),
    )
    cmds.button(label="Set facing on selected rows", command=_set_facing)
    cmds.optionMenuGrp(C["end_facing"], label="End facing")
    for choice in END_FACINGS:
        cmds.menuItem(label=choice)
    cmds.optionMenuGrp(C["end_facing"], edit=True, value=s.end_facing)
    cmds.textFieldButtonGrp(
        C["end_target"],
        label="End target",
        text=s.end_facing_target,
        buttonLabel="<",
        buttonCommand=_pick("end_target"),
    )
    cmds.setParent("..")
    cmds.setParent("..")
    cmds.frameLayout(label="Motion", marginWidth=6)
    cmds.columnLayout(adjustableColumn=True)
    cmds.optionMenuGrp(C["mode"], label="Mode")
    for mode in contract.MODES:
        cmds.menuItem(label=mode)
    cmds.optionMenuGrp(C["mode"], edit=True, value=s.mode)
    cmds.checkBoxGrp(C["foot_ik"], label="Foot IK", value1=s.foot_ik)
    start = s.start_frame if s.start_frame is not None else cmds.playbackOptions(query=True, minTime=True)
    cmds.intFieldGrp(C["start"], label="Start frame", value1=int(start))
    cmds.optionMenuGrp(C["fps"], label="Fps")
    for fps in (SCENE_FPS,) + tuple(map(str, contract.OUTPUT_FPS)):
        cmds.menuItem(label=fps)
    cmds.optionMenuGrp(C["fps"], edit=True, value=str(s.fps) if s.fps else SCENE_FPS)
    cmds.setParent("..")
    cmds.setParent("..")
    cmds.button(label="Generate", height=36, command=on_generate)
    cmds.checkBoxGrp(
        C["live"],
        label="Live",
        value1=s.live,
        changeCommand=on_live,
        annotation="Re-animate in the background ~150 ms after the path, a target, the terrain or a row changes",
    )
    cmds.button(label="Retime from bookmarks", command=on_retime)
    cmds.button(label="Bake layers", command=on_bake)
    crowd_ui.add_section()
    cmds.text(C["status"], label="", align="left")
    cmds.textScrollList(C["report"], numberOfRows=5, append=[])
    cmds.showWindow(WINDOW)
    return WINDOW


def install_menu() -> str:
    """A "PFNN" menu in Maya's main window with the window entry (idempotent)."""
    if cmds.menu(MENU, exists=True):
        cmds.deleteUI(MENU)
    cmds.menu(MENU, label="PFNN", parent="MayaWindow", tearOff=True)
    cmds.menuItem(label="Locomotion...", command=lambda *_: show(), parent=MENU)
    cmds.menuItem(label="Create PFNN skeleton", command=lambda *_: _create_skeleton(Settings()), parent=MENU)
    return MENU


def show_error(message: str) -> None:
    """A modal dialog with `message` (what went wrong and what to do)."""
    cmds.confirmDialog(title="PFNN locomotion", message=message, button=["OK"], icon="warning")


def show_info(message: str) -> None:
    """A fading message over the viewport."""
    cmds.inViewMessage(assistMessage=message, position="topCenter", fade=True)
