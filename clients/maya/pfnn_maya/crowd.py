"""A crowd in one request (issue 18), as the Blender add-on's `crowd`: every selected PFNN character root
with its own curve and gait rows, animated by one call, keyed in one undo chunk, with the avoidance report.

Each character keeps its own settings as attributes on its root (`store_character` writes them from the
window): `pfnnPathCurve` (string), `pfnnGaitRows` (string, one row a line), `pfnnAvoidPriority` (long: the
higher keeps its way) and `pfnnAvoidRadius` (double, world cm; 0: 30 cm x scale). The window's character root
uses the window's curve and rows while it has no `pfnnPathCurve`, so the single-character flow is a crowd of
one. What the crowd shares is the window's: server, terrain, mode, foot IK, start frame, fps, rig preset.
Keying is all or nothing: every character's keys are planned before the chunk opens, and the chunk is
undone on any error, so an error names the character and the scene is unchanged.
"""

from __future__ import annotations

import dataclasses

from maya import cmds

from pfnn_locomotion.client import RemoteError, contract, crowd_report, quality
from pfnn_locomotion.client.retarget import MAYA_MAP_ATTRIBUTE
from pfnn_locomotion.client.skeleton import SkeletonDef
from pfnn_locomotion.proto import locomotion_pb2 as pb

from . import key_plan, keys, scene_read, workflow
from .errors import UserError
from .settings import Settings, parse_row, strip_summary, validate

PATH_ATTR = "pfnnPathCurve"
ROWS_ATTR = "pfnnGaitRows"
PRIORITY_ATTR = "pfnnAvoidPriority"
RADIUS_ATTR = "pfnnAvoidRadius"


@dataclasses.dataclass
class CrowdOptions:
    avoidance: bool = True  # characters give way to each other along their own paths
    corridor_cm: float = 0.0  # sideways give for head-on meetings on one path (world cm)


@dataclasses.dataclass
class CrowdOutcome:
    """What a crowd run did: per character root (frames, first, last, keys), and the avoidance report."""

    characters: list  # (root, frames, first frame, last frame, keys)
    report: object  # crowd_report.AvoidanceReport
    lines: list  # the report's lines, verdict first
    quality: dict  # root -> its quality report's lines


def _attr(node: str, name: str):
    if not cmds.attributeQuery(name, node=node, exists=True):
        return None
    return cmds.getAttr(f"{node}.{name}")


def _set(node: str, name: str, value, kind: str) -> None:
    if not cmds.attributeQuery(name, node=node, exists=True):
        if kind == "string":
            cmds.addAttr(node, longName=name, dataType="string")
        else:
            cmds.addAttr(node, longName=name, attributeType=kind)
        keys.changed()
    if kind == "string":
        cmds.setAttr(f"{node}.{name}", value, type="string")
    else:
        cmds.setAttr(f"{node}.{name}", value)
    keys.changed()


def store_character(settings: Settings, priority: int = 0, radius_cm: float = 0.0) -> str:
    """Store the window's path curve and gait rows, and `priority` / `radius_cm`, on the window's character
    root (one undo step). Returns what was done; UserError naming what is missing."""
    root = settings.character_root
    if not root or not cmds.objExists(root):
        raise UserError("Character root is empty or gone: pick the character's root joint ('<') first")
    if not settings.path_curve:
        raise UserError(f"Path curve is empty: pick the curve '{root.split('|')[-1]}' is to follow ('<') first")
    rows = [strip_summary(r) for r in settings.gait_rows]
    for i, row in enumerate(rows):
        parse_row(row, i)
    if radius_cm < 0:
        raise UserError(f"Avoidance radius {radius_cm:g} cm is negative: use 0 (30 cm x scale) or a radius in cm")
    with keys.undo_chunk("PFNN crowd character"):
        _set(root, PATH_ATTR, settings.path_curve, "string")
        _set(root, ROWS_ATTR, "\n".join(rows), "string")
        _set(root, PRIORITY_ATTR, int(priority), "long")
        _set(root, RADIUS_ATTR, float(radius_cm), "double")
    return f"'{root.split('|')[-1]}' follows '{settings.path_curve.split('|')[-1]}' with {len(rows)} gait row(s)"


def is_character_root(settings: Settings, node: str) -> bool:
    """A PFNN character root: one with crowd settings or a stored joint map, or the window's."""
    if not node:
        return False
    if node.split("|")[-1] == settings.character_root.split("|")[-1]:
        return True
    return any(bool(cmds.attributeQuery(a, node=node, exists=True)) for a in (PATH_ATTR, MAYA_MAP_ATTRIBUTE))


def crowd_roots(settings: Settings) -> list:
    """The selected PFNN character roots, by name (the request's order)."""
    selected = cmds.ls(selection=True, long=True) or []
    return sorted({n for n in selected if is_character_root(settings, n)}, key=lambda n: n.split("|")[-1])


def character_settings(settings: Settings, root: str) -> tuple:
    """`(Settings for root, priority, radius cm)`: the window's settings with the root's own curve and rows
    (the window's own root without them: the window's curve and rows, and its end facing)."""
    name = root.split("|")[-1]
    path = _attr(root, PATH_ATTR)
    priority = int(_attr(root, PRIORITY_ATTR) or 0)
    radius = float(_attr(root, RADIUS_ATTR) or 0.0)
    if not path:
        if name == settings.character_root.split("|")[-1] and settings.path_curve:
            return dataclasses.replace(settings, character_root=root), priority, radius
        raise UserError(
            f"character '{name}' has no path: pick its root and its curve in the window and press "
            f"'Store on character root'"
        )
    rows = [r for r in str(_attr(root, ROWS_ATTR) or "").split("\n") if r.strip()] or ["walk 0"]
    own = dataclasses.replace(
        settings, character_root=root, path_curve=str(path), gait_rows=rows, end_facing="none", end_facing_target=""
    )
    return own, priority, radius


def prepare_crowd(settings: Settings, roots, sk, info, units, start: float, options: CrowdOptions) -> tuple:
    """Every root's request joined into one: `(list of workflow.Prepared, request)`. UserError naming the
    character and the fix."""
    prepared, priorities, radii = [], [], []
    for root in roots:
        name = root.split("|")[-1]
        try:
            own, priority, radius = character_settings(settings, root)
            validate(own)
            prepared.append(workflow.build_request(own, sk, info, units, start))
        except UserError as err:
            text = str(err)
            raise UserError(text if text.startswith(f"character '{name}'") else f"character '{name}': {text}") from None
        priorities.append(priority)
        radii.append(radius)
    try:
        request = crowd_report.combine_requests(
            pb,
            [p.request for p in prepared],
            avoidance=options.avoidance,
            corridor_cm=options.corridor_cm,
            priorities=priorities,
            radii=radii,
        )
    except ValueError as err:
        raise UserError(str(err)) from None
    return prepared, request


def _plans(prepared: list, response) -> list:
    """Every character's key plan, before anything is keyed; UserError naming the character."""
    units = scene_read.read_units()
    by_id = {r.id: r for r in response.characters}
    out = []
    for p in prepared:
        name = p.root.split("|")[-1]
        result = by_id.get(p.request.characters[0].id)
        if result is None:
            raise UserError(f"the server sent no result for '{name}': run again")
        c = p.character
        try:
            frames = c.solver.solve(result)
        except ValueError as err:
            raise UserError(f"character '{name}': the server sent an incomplete result ({err}): run again") from None
        out.append((p, result, key_plan.key_plan(c.solver, frames, c.rig, result, p.start, units.fps, c.rest)))
    return out


def generate_crowd(settings: Settings, roots=None, options: CrowdOptions | None = None) -> CrowdOutcome:
    """Animate every selected PFNN character root (or `roots`) along its own curve in one request and key
    them all on their generated layers in one undo chunk. UserError on anything that stops it (the
    character named); the scene is then unchanged."""
    roots = list(roots) if roots is not None else crowd_roots(settings)
    if not roots:
        raise UserError("select the PFNN character roots to animate (each with its curve stored on it)")
    units = scene_read.read_units()
    start = units.playback_start if settings.start_frame is None else float(settings.start_frame)
    progress = keys.Progress("PFNN crowd", f"asking {settings.server} ...")
    try:
        with workflow.client_for(settings) as client:
            try:
                sk = SkeletonDef.from_message(client.skeleton(timeout=workflow.CALL_TIMEOUT_S))
                info = client.server_info(timeout=workflow.CALL_TIMEOUT_S)
            except RemoteError as err:
                raise UserError(workflow.explain(err, settings.server)) from None
            prepared, request = prepare_crowd(settings, roots, sk, info, units, start, options or CrowdOptions())
            names = [p.root.split("|")[-1] for p in prepared]
            progress.step(0.0, f"generating {len(roots)} characters (Esc cancels)")

            def on_progress(p):
                fraction, text = contract.progress_line(p)
                progress.update(0.8 * fraction, f"{text} (Esc cancels)")

            try:
                if request.terrain.WhichOneof("kind") == "mesh":
                    request.terrain.CopyFrom(client.terrain_reference(request.terrain))
                response = client.animate(
                    request, progress=on_progress, cancel=progress.cancelled, timeout=workflow.ANIMATE_TIMEOUT_S
                )
            except RemoteError as err:
                raise UserError(
                    crowd_report.explain_crowd_error(err, settings.server, workflow.SETTINGS_HINT, names)
                ) from None
        return _apply(prepared, request, response, progress)
    finally:
        progress.close()


def _apply(prepared, request, response, progress) -> CrowdOutcome:
    work = _plans(prepared, response)
    units = scene_read.read_units()
    done = []
    try:
        with keys.undo_chunk("PFNN crowd"):
            for p, result, kp in work:
                keys.write_map_attribute(p.root, p.character.map_json())
                layer = keys.ensure_layer(keys.layer_name(p.root))
                n = keys.apply_plan(kp, units, layer, progress)
                done.append((p.root, int(result.frame_count), kp.frames[0], kp.frames[-1], n))
    except RuntimeError as err:  # Maya refused a change (a locked or referenced attribute)
        raise UserError(
            f"Maya refused to key the crowd ({err}); the scene was restored: unlock or disconnect the "
            f"characters' translate/rotate attributes and run again"
        ) from None
    keys.set_playback_to_cover(min(d[2] for d in done), max(d[3] for d in done))
    report = crowd_report.avoidance_report(request, response)  # delays: each result's quality report
    per_char = {p.root: quality.report_lines(r.quality if r.HasField("quality") else None) for p, r, _ in work}
    return CrowdOutcome(done, report, crowd_report.report_lines(report), per_char)
