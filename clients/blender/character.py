"""Building the PFNN character in Blender: a 31-bone armature in the network's rest pose and, optionally,
the demo mesh skinned to it (read by `demo_mesh`). The bone layout (`rest_bones`) is plain maths over the
shared client core; the rest calls Blender."""

from __future__ import annotations

import dataclasses

import bpy
from mathutils import Matrix, Quaternion, Vector

from ._deps import SkeletonDef, axes, rotations
from .demo_mesh import CharacterMesh, mesh_positions_blender, skin_groups

ARMATURE_TAG = "pfnn_character"  # custom property on the armature object: marks a PFNN rig


@dataclasses.dataclass(frozen=True)
class RestBone:
    """One bone of a rig built for the network skeleton, in Blender armature space (metres, Z up)."""

    name: str
    parent: int
    head_m: tuple  # (x, y, z)
    rotation: tuple  # (w, x, y, z): bone frame; its +Y axis runs from head to tail
    length_m: float


def _bone_direction_service(sk: SkeletonDef, g_pos, j: int) -> tuple:
    """Service-space direction a bone should point: to the mean of its nearest descendants that do not
    sit on it (zero-length joints are looked through), the spine for the root, else its parent's
    direction (end joints)."""
    if sk.parents[j] < 0:
        return (0.0, 1.0, 0.0)
    targets, frontier = [], list(sk.children(j))
    while frontier:
        c = frontier.pop()
        d = [g_pos[c][k] - g_pos[j][k] for k in range(3)]
        if rotations.vnorm(d) > 1e-3:
            targets.append(d)
        else:
            frontier.extend(sk.children(c))
    if targets:
        mean = [sum(t[k] for t in targets) / len(targets) for k in range(3)]
        if rotations.vnorm(mean) > 1e-3:
            return tuple(mean)
    p = sk.parents[j]
    while p >= 0:
        d = [g_pos[j][k] - g_pos[p][k] for k in range(3)]
        if rotations.vnorm(d) > 1e-3:
            return tuple(d)
        p = sk.parents[p]
    return (0.0, 1.0, 0.0)


def rest_bones(sk: SkeletonDef, min_length_cm: float = 4.0) -> tuple:
    """Bones `[31]` for a Blender armature in the network's rest pose: heads at the rest joint positions
    relative to the ground point under the root (so the object origin is where the character stands),
    each bone's Y axis pointing along the limb. Returns `(bones, origin_offset_cm)` where
    `origin_offset_cm` is the service-space point the armature origin stands for (root x, 0, root z).
    The demo mesh is placed with the same offset."""
    g_rot, g_pos = sk.rest_global()
    origin = (g_pos[0][0], 0.0, g_pos[0][2])
    bones = []
    for j, name in enumerate(sk.names):
        d = _bone_direction_service(sk, g_pos, j)
        # bone frame = joint frame, turned so that its Y axis (the bone's length) points along d; as a
        # matrix it takes bone-local vectors to service space, and Q_Z_UP_FROM_SERVICE then to armature space
        local_d = rotations.quat_rotate(rotations.quat_conj(g_rot[j]), d)
        frame_service = rotations.quat_mul(g_rot[j], rotations.quat_between((0.0, 1.0, 0.0), local_d))
        length_cm = max(min_length_cm, rotations.vnorm(d) if sk.parents[j] >= 0 else 10.0)
        head = tuple(g_pos[j][k] - origin[k] for k in range(3))
        bones.append(
            RestBone(
                name,
                sk.parents[j],
                axes.z_up_from_service(head, axes.CM_PER_M),
                rotations.quat_mul(axes.Q_Z_UP_FROM_SERVICE, frame_service),
                length_cm / axes.CM_PER_M,
            )
        )
    return bones, origin


def create_armature(context, skeleton: SkeletonDef, location=(0.0, 0.0, 0.0), name="PFNN Character"):
    """A new armature object at `location` (world metres; the character stands there, facing -Y) with one
    bone per network joint, named as the joints. Returns the object, linked to the active collection."""
    bones, origin_cm = rest_bones(skeleton)
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    context.collection.objects.link(obj)
    obj.location = Vector(location)
    obj[ARMATURE_TAG] = 1
    obj["pfnn_origin_cm"] = list(origin_cm)

    previous_active = context.view_layer.objects.active
    previous_mode = context.object.mode if context.object else "OBJECT"
    if previous_mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        edit_bones = []
        for b in bones:
            eb = arm.edit_bones.new(b.name)
            eb.head = (0.0, 0.0, 0.0)
            eb.tail = (0.0, b.length_m, 0.0)
            eb.matrix = Matrix.LocRotScale(Vector(b.head_m), Quaternion(b.rotation), None)
            eb.use_connect = False
            eb.use_deform = True
            edit_bones.append(eb)
        for eb, b in zip(edit_bones, bones):
            if b.parent >= 0:
                eb.parent = edit_bones[b.parent]
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    for pb in obj.pose.bones:
        pb.rotation_mode = "QUATERNION"
    arm.display_type = "OCTAHEDRAL"
    obj.show_in_front = True
    if previous_active is not None:
        context.view_layer.objects.active = previous_active
    context.view_layer.objects.active = obj
    return obj


def create_skinned_mesh(context, armature_obj, mesh: CharacterMesh, skeleton: SkeletonDef, name="PFNN Character Mesh"):
    """The demo character mesh, parented to `armature_obj` with an Armature modifier and one vertex
    group per joint carrying the demo's skin weights."""
    origin_cm = tuple(armature_obj.get("pfnn_origin_cm", (0.0, 0.0, 0.0)))
    me = bpy.data.meshes.new(name)
    n_v = mesh.vertex_count
    n_t = len(mesh.triangles) // 3
    me.vertices.add(n_v)
    me.vertices.foreach_set("co", mesh_positions_blender(mesh, origin_cm))
    me.loops.add(3 * n_t)
    me.loops.foreach_set("vertex_index", mesh.triangles)
    me.polygons.add(n_t)
    me.polygons.foreach_set("loop_start", range(0, 3 * n_t, 3))
    me.polygons.foreach_set("loop_total", [3] * n_t)
    me.update(calc_edges=True)
    me.validate(clean_customdata=False)
    me.shade_smooth()

    obj = bpy.data.objects.new(name, me)
    context.collection.objects.link(obj)
    obj.parent = armature_obj
    for joint, pairs in sorted(skin_groups(mesh).items()):
        vg = obj.vertex_groups.new(name=skeleton.names[joint])
        by_weight: dict[float, list[int]] = {}  # weight -> the vertices that have it
        for v, w in pairs:
            by_weight.setdefault(round(w, 6), []).append(v)
        for w, verts in by_weight.items():
            vg.add(verts, w, "REPLACE")
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = armature_obj
    mod.use_vertex_groups = True
    return obj
