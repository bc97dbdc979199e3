"""Reads the Maya scene into plain values. Maya-facing: `maya.cmds` and OpenMaya 2.0 only, no changes.

Everything read through the API is in internal units (cm, radians) whatever the scene's working units;
what `cmds.getAttr` returns is in UI units and converted here.
"""

from __future__ import annotations

import dataclasses
import math

from maya import cmds
from maya.api import OpenMaya as om

from pfnn_locomotion.client.retarget import MAYA_MAP_ATTRIBUTE
from pfnn_locomotion.client.rotations import quat_from_matrix3

from . import rig_math
from .errors import UserError
from .key_plan import Rig, RigJoint, Transform
from .units import Space, angle_unit_rad, linear_unit_cm, time_unit_fps


@dataclasses.dataclass(frozen=True)
class SceneUnits:
    linear_cm: float  # cm per scene linear unit
    angle_rad: float  # radians per scene angular unit
    fps: float  # scene frames per second
    space: Space
    playback_start: float


def read_units() -> SceneUnits:
    return SceneUnits(
        linear_unit_cm(cmds.currentUnit(query=True, linear=True)),
        angle_unit_rad(cmds.currentUnit(query=True, angle=True)),
        time_unit_fps(cmds.currentUnit(query=True, time=True)),
        Space(cmds.upAxis(query=True, axis=True)),
        float(cmds.playbackOptions(query=True, minTime=True)),
    )


def _dag_path(name: str):
    sel = om.MSelectionList()
    try:
        sel.add(name)
    except RuntimeError:
        raise UserError(f"'{name}' does not exist in the scene: pick it again in the PFNN window") from None
    return sel.getDagPath(0)


def _world_transform(matrix) -> Transform:
    """An MMatrix (row vectors, translation in the last row, cm) as a rotation + uniform scale."""
    rows = [[matrix[4 * r + c] for c in range(3)] for r in range(3)]
    scales = [math.sqrt(sum(v * v for v in row)) for row in rows]
    if min(scales) < 1e-9 or max(scales) - min(scales) > 1e-4 * max(scales):
        raise UserError(
            "the character root's parent has a non-uniform or zero scale: freeze its "
            "transformations (Modify > Freeze Transformations) or move the skeleton out of it"
        )
    s = scales[0]
    # Row-vector rows are the images of the axes: the column-vector matrix is their transpose.
    col = [[rows[c][r] / s for c in range(3)] for r in range(3)]
    return Transform(quat_from_matrix3(col), (matrix[12], matrix[13], matrix[14]), s)


def read_rig(root: str, units: SceneUnits) -> Rig:
    """The joints at and under `root` (a joint or a group) with their attributes in API units, and the
    world transforms of the top joints' parents."""
    if not root or not cmds.objExists(root):
        raise UserError(
            f"character root '{root}' does not exist: select the skeleton's root joint (or "
            f"its group) and press '<' next to Character root"
        )
    nodes = [cmds.ls(root, long=True)[0]] if cmds.nodeType(root) == "joint" else []
    nodes += cmds.listRelatives(root, allDescendents=True, type="joint", fullPath=True) or []
    if not nodes:
        raise UserError(f"there are no joints under '{root}': pick the root joint of the character's skeleton")
    index = {n: i for i, n in enumerate(nodes)}
    joints, top_parents = [], {}
    for i, node in enumerate(nodes):
        parents = cmds.listRelatives(node, parent=True, fullPath=True) or []  # None (not []) when it has none
        p = index.get(parents[0], -1) if parents else -1
        if p < 0:
            top_parents[i] = _world_transform(_dag_path(node).exclusiveMatrix())
        order = int(cmds.getAttr(node + ".rotateOrder"))
        jo = [a * units.angle_rad for a in cmds.getAttr(node + ".jointOrient")[0]]
        ra = [a * units.angle_rad for a in cmds.getAttr(node + ".rotateAxis")[0]]
        joints.append(
            RigJoint(
                node,
                node.split("|")[-1],
                p,
                tuple(v * units.linear_cm for v in cmds.getAttr(node + ".translate")[0]),
                tuple(a * units.angle_rad for a in cmds.getAttr(node + ".rotate")[0]),
                order,
                rig_math.quat_from_euler(jo),
                rig_math.quat_from_euler(ra),
            )
        )
    return Rig(tuple(joints), top_parents, units.space)


def read_map_attribute(node: str):
    """The JSON text of the joint map stored on `node` (`retarget.MAYA_MAP_ATTRIBUTE`), or None."""
    if not cmds.attributeQuery(MAYA_MAP_ATTRIBUTE, node=node, exists=True):
        return None
    return cmds.getAttr(f"{node}.{MAYA_MAP_ATTRIBUTE}") or None


def _shape(name: str, kind: str, what: str) -> str:
    if not name or not cmds.objExists(name):
        raise UserError(f"{what} '{name}' does not exist: select it and press '<' next to {what}")
    if cmds.nodeType(name) == kind:
        return name
    shapes = cmds.listRelatives(name, shapes=True, type=kind, fullPath=True) or []
    if not shapes:
        raise UserError(
            f"{what} '{name}' is not a {kind}: pick a {'NURBS curve' if kind == 'nurbsCurve' else 'polygon mesh'}"
        )
    return shapes[0]


def sample_curve(curve: str, spacing_cm: float, max_points: int):
    """World points (Maya axes, cm) along the curve at even arc length, at most `max_points`, every
    `spacing_cm` or closer. Returns (points, length_cm)."""
    fn = om.MFnNurbsCurve(_dag_path(_shape(curve, "nurbsCurve", "Path curve")))
    length = fn.length()
    if length <= 1e-6:
        raise UserError(f"path curve '{curve}' has no length: draw a curve with at least two distinct points")
    n = max(2, min(max_points, int(math.ceil(length / spacing_cm)) + 1))
    points = []
    for i in range(n):
        p = fn.getPointAtParam(fn.findParamFromLength(length * i / (n - 1)), om.MSpace.kWorld)
        points.append((p[0], p[1], p[2]))
    return points, length


def mesh_triangles(mesh: str):
    """World-space vertices (Maya axes, cm) and flat triangle indices of a polygon mesh."""
    fn = om.MFnMesh(_dag_path(_shape(mesh, "mesh", "Terrain mesh")))
    points = [(p[0], p[1], p[2]) for p in fn.getPoints(om.MSpace.kWorld)]
    _, vertices = fn.getTriangles()  # per face its triangles, as mesh vertex ids (indices into points)
    return points, [int(v) for v in vertices]


def world_position_cm(node: str, what: str = "Facing target") -> tuple:
    """World position (Maya axes, cm) of a transform (a locator, the camera, any DAG node)."""
    if not node or not cmds.objExists(node):
        raise UserError(f"{what} '{node}' does not exist: pick a locator or any transform")
    m = _dag_path(node).inclusiveMatrix()
    return (m[12], m[13], m[14])


def read_bookmarks(prefix: str) -> list:
    """`(node, name, frame now, row, frame placed)` of this client's time-slider bookmarks (the row and the
    placed frame are stored on each by `keys.place_bookmarks`)."""
    out = []
    for node in cmds.ls(type="timeSliderBookmark") or []:
        if not node.startswith(prefix) or not cmds.attributeQuery("pfnnRow", node=node, exists=True):
            continue
        out.append(
            (
                node,
                str(cmds.getAttr(node + ".name")),
                float(cmds.getAttr(node + ".timeRangeStart")),
                int(cmds.getAttr(node + ".pfnnRow")),
                float(cmds.getAttr(node + ".pfnnPlacedFrame")),
            )
        )
    return out


def watched_plugs(curve: str, terrain: str, targets) -> list:
    """The plugs whose change re-animates a live character: the path curve's CVs and transform, the terrain
    mesh's vertex tweaks and transform, each facing target's translate."""
    plugs = []
    for name, kind, what in ((curve, "nurbsCurve", "Path curve"), (terrain, "mesh", "Terrain mesh")):
        if not name:
            continue
        shape = _shape(name, kind, what)
        plugs.append(shape + (".controlPoints" if kind == "nurbsCurve" else ".pnts"))
        transform = name if cmds.nodeType(name) != kind else (cmds.listRelatives(name, parent=True) or [name])[0]
        plugs += [f"{transform}.{a}" for a in ("translate", "rotate", "scale")]
    plugs += [f"{t}.translate" for t in targets if t and cmds.objExists(t)]
    return plugs


def is_anim_layer(name: str) -> bool:
    return bool(cmds.objExists(name)) and cmds.nodeType(name) == "animLayer"
