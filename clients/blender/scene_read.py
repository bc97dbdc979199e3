"""Reading the Blender scene into plain values in the service's space (cm, Y up): Blender calls, no
changes to the scene. Thin: every conversion is the shared client core's (`axes`, `rotations`)."""

from __future__ import annotations

import math

from ._deps import axes, request_build, retarget, rotations


class SceneError(ValueError):
    """The scene cannot make a request; the message tells the artist what to change."""


def path_xz_cm(curve_obj, depsgraph):
    """The evaluated curve (Bezier, NURBS or poly, with modifiers) as a dense world polyline:
    flat `[N*2]` service x,z in cm. One spline only; a cyclic spline is closed by repeating its start."""
    if curve_obj is None or curve_obj.type != "CURVE":
        raise SceneError("pick a path curve (a Bezier, NURBS or poly curve object) in the PFNN panel")
    splines = curve_obj.data.splines
    if len(splines) != 1:
        raise SceneError(
            f"the path curve '{curve_obj.name}' has {len(splines)} splines: it needs exactly one "
            "(join or separate them in Edit Mode)"
        )
    evaluated = curve_obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mw = evaluated.matrix_world
        pts = [mw @ v.co for v in mesh.vertices]
    finally:
        evaluated.to_mesh_clear()
    if splines[0].use_cyclic_u and pts:
        pts.append(pts[0])
    out: list[float] = []  # x0, z0, x1, z1, ... (service cm)
    for p in pts:
        x, _, z = axes.service_from_z_up(p, axes.CM_PER_M)
        if len(out) >= 2 and abs(out[-2] - x) < 1e-4 and abs(out[-1] - z) < 1e-4:
            continue
        out.extend((x, z))
    if len(out) < 4 or request_build.polyline_length(out) <= 1.0:
        raise SceneError(
            f"the path curve '{curve_obj.name}' is shorter than 1 cm on the ground: "
            "draw it across the floor (x/y), not straight up"
        )
    return out


def terrain_triangles_cm(mesh_obj, depsgraph):
    """The evaluated terrain mesh in world space: (flat `[V*3]` service cm, flat `[T*3]` indices)."""
    if mesh_obj.type != "MESH":
        raise SceneError(f"the terrain '{mesh_obj.name}' is a {mesh_obj.type.lower()}, not a mesh")
    evaluated = mesh_obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        mesh.transform(evaluated.matrix_world)
        mesh.calc_loop_triangles()
        co = [0.0] * (3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
        tris = [0] * (3 * len(mesh.loop_triangles))
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        evaluated.to_mesh_clear()
    if not tris:
        raise SceneError(f"the terrain mesh '{mesh_obj.name}' has no faces")
    return axes.service_from_z_up_flat(co, axes.CM_PER_M), tris


def rig_rest(armature_obj):
    """The armature in its rest pose as a `retarget.RigRest` (service space, world cm): every bone's rest
    frame (`matrix_local` under the object's world rotation), head and tail."""
    mw = armature_obj.matrix_world
    o_rot, _, _ = object_transform(armature_obj)
    bones = list(armature_obj.data.bones)
    index = {b.name: i for i, b in enumerate(bones)}
    frames = tuple(
        rotations.quat_mul(axes.Q_SERVICE_FROM_Z_UP, rotations.quat_mul(o_rot, tuple(b.matrix_local.to_quaternion())))
        for b in bones
    )
    return retarget.RigRest(
        tuple(b.name for b in bones),
        tuple(index[b.parent.name] if b.parent else -1 for b in bones),
        frames,
        tuple(axes.service_from_z_up(mw @ b.head_local, axes.CM_PER_M) for b in bones),
        tuple(axes.service_from_z_up(mw @ b.tail_local, axes.CM_PER_M) for b in bones),
    )


def stored_joint_map(armature_obj):
    """The joint map saved on the armature (`retarget.MAP_PROPERTY`, JSON), or None."""
    text = armature_obj.get(retarget.MAP_PROPERTY)
    if not text:
        return None
    return retarget.map_from_json(str(text), f"the joint map saved on '{armature_obj.name}'")


def object_transform(obj):
    """(rotation (w,x,y,z), location (m), uniform scale) of an object's world matrix. Raises SceneError
    for a non-uniform scale, which no rigid skeleton can follow."""
    loc, rot, scale = obj.matrix_world.decompose()
    s = sum(scale) / 3.0
    if max(abs(c - s) for c in scale) > 1e-4 * max(1.0, abs(s)):
        raise SceneError(
            f"'{obj.name}' has a non-uniform scale {tuple(round(c, 3) for c in scale)}: apply it or make it uniform"
        )
    return tuple(rot), tuple(loc), s


def pose_joint_positions_cm(armature_obj, names, depsgraph):
    """The character's current (evaluated) pose: world head positions of the joints' bones, flat
    `[31*3]` service cm."""
    evaluated = armature_obj.evaluated_get(depsgraph)
    mw = evaluated.matrix_world
    out = []
    for n in names:
        out.extend(axes.service_from_z_up(mw @ evaluated.pose.bones[n].head, axes.CM_PER_M))
    return out


def ground_point_cm(obj) -> tuple:
    """An object's world location as a service ground point (x, z) cm."""
    x, _, z = axes.service_from_z_up(tuple(obj.matrix_world.translation), axes.CM_PER_M)
    return (x, z)


def gait_marks(settings, first_frame: int = 0) -> list:
    """The panel's gait segment list as `request_build.GaitMark`s (contract gait names; start in cm or
    percent; an arrival as an output frame counted from `first_frame`; facings in service terms)."""
    out = []
    for i, s in enumerate(settings.segments):
        facing = s.facing.lower()
        if facing == "target" and s.facing_target is None:
            raise SceneError(f"gait segment {i + 1} faces a target: pick the target object (or another facing)")
        out.append(
            request_build.GaitMark(
                gait=s.gait.lower(),
                start=s.start_percent if s.start_unit == "PERCENT" else s.start_m * axes.CM_PER_M,
                percent=s.start_unit == "PERCENT",
                speed_scale=s.speed_scale,
                stand_seconds=s.stand_seconds if s.gait == "STAND" else 0.0,
                arrival_frame=max(0, s.arrival_frame - first_frame) if s.arrival_frame else 0,
                facing=facing,
                facing_yaw_rad=s.facing_yaw,  # about Z from -Y is the service's yaw about Y from +Z
                facing_target_cm=ground_point_cm(s.facing_target) if facing == "target" else None,
            )
        )
    return out


def end_facing(settings, path_xz_cm) -> tuple | None:
    """The panel's end facing as `build_animate_request`'s `end_facing`, or None."""
    if settings.end_facing == "OBJECT":
        if settings.end_facing_target is None:
            raise SceneError("End facing is 'Object': pick the object to face at the end (or set it to None)")
        return ("target", ground_point_cm(settings.end_facing_target))
    if settings.end_facing == "CURVE_END":
        dx, dz = path_xz_cm[-2] - path_xz_cm[-4], path_xz_cm[-1] - path_xz_cm[-3]
        return ("yaw", math.atan2(dx, dz))
    return None


def output_fps(scene):
    """The scene's frame rate as an integer (fps / fps_base), rounded to 1/1000."""
    return round(scene.render.fps / scene.render.fps_base, 3)
