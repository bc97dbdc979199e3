"""Building the PFNN character in Blender: a 31-bone armature in the network's rest pose and, optionally,
the demo mesh skinned to it. Thin: the bone layout and the mesh file format live in the shared core."""

from __future__ import annotations

import bpy
from mathutils import Matrix, Quaternion, Vector

from ._deps import dcc_core as core

ARMATURE_TAG = "pfnn_character"  # custom property on the armature object: marks a PFNN rig


def create_armature(context, skeleton: core.SkeletonDef, location=(0.0, 0.0, 0.0), name="PFNN Character"):
    """A new armature object at `location` (world metres; the character stands there, facing -Y) with one
    bone per network joint, named as the joints. Returns the object, linked to the active collection."""
    bones, origin_cm = core.rest_bones_blender(skeleton)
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


def create_skinned_mesh(context, armature_obj, mesh: core.CharacterMesh, skeleton: core.SkeletonDef,
                        name="PFNN Character Mesh"):
    """The demo character mesh, parented to `armature_obj` with an Armature modifier and one vertex
    group per joint carrying the demo's skin weights."""
    origin_cm = tuple(armature_obj.get("pfnn_origin_cm", (0.0, 0.0, 0.0)))
    me = bpy.data.meshes.new(name)
    n_v = mesh.vertex_count
    n_t = len(mesh.triangles) // 3
    me.vertices.add(n_v)
    me.vertices.foreach_set("co", core.mesh_positions_blender(mesh, origin_cm))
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
    for joint, pairs in sorted(core.skin_groups(mesh).items()):
        vg = obj.vertex_groups.new(name=skeleton.names[joint])
        by_weight = {}
        for v, w in pairs:
            by_weight.setdefault(round(w, 6), []).append(v)
        for w, verts in by_weight.items():
            vg.add(verts, w, "REPLACE")
    mod = obj.modifiers.new("Armature", "ARMATURE")
    mod.object = armature_obj
    mod.use_vertex_groups = True
    return obj
