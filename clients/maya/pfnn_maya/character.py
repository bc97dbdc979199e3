"""Builds the PFNN character in Maya: the network's 31 joints with their rest pose. Maya-facing
(`maya.cmds`), in one undo chunk."""

from __future__ import annotations

from maya import cmds

from pfnn_locomotion.client.rotations import quat_conj, quat_mul

from . import keys, rig_math
from .errors import UserError


def create_skeleton(sk, units, name_prefix: str = "", parent: str | None = None) -> str:
    """Build the network's joints with their rest pose in `jointOrient` and `rotate` = 0, so keyed rotate
    values are `inverse(jointOrient) * local`. `sk`: a `pfnn_locomotion.client.skeleton.SkeletonDef`;
    `units`: SceneUnits (the root's rest rotation is turned from service into Maya world axes). Returns the
    root joint's name."""
    if not parent and cmds.objExists(name_prefix + sk.names[0]):
        raise UserError(
            f"a joint named '{name_prefix + sk.names[0]}' already exists: delete it, or enter a "
            f"name prefix for the new skeleton"
        )
    nodes: list[str] = []
    with keys.undo_chunk("Create PFNN skeleton"):
        for j, name in enumerate(sk.names):
            p = sk.parents[j]
            kwargs = {"name": name_prefix + name}
            if p >= 0:
                kwargs["parent"] = nodes[p]
            elif parent:
                kwargs["parent"] = parent
            node = cmds.ls(cmds.createNode("joint", **kwargs), long=True)[0]
            keys.changed()
            nodes.append(node)
            rest = sk.rest_rotation[j]
            t_cm = sk.rest_translation_cm[j]
            if p < 0:
                rest = quat_mul(quat_conj(units.space.basis_q), rest)
                t_cm = units.space.point_from_service(t_cm)
            jo = rig_math.euler_from_quat(rest, "xyz")
            cmds.setAttr(node + ".translate", *[c / units.linear_cm for c in t_cm])
            cmds.setAttr(node + ".jointOrient", *[a / units.angle_rad for a in jo])
            cmds.setAttr(node + ".rotate", 0.0, 0.0, 0.0)
            cmds.setAttr(node + ".rotateOrder", 0)
    return nodes[0]
