"""Reading paths and terrain from real Blender objects into the service's space."""

from __future__ import annotations

import math

import bpy
import pytest

from .conftest import installed_module


def curve_object(kind, points, location=(0.0, 0.0, 0.0), cyclic=False, name="path"):
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    sp = cu.splines.new(kind)
    if kind == "BEZIER":
        sp.bezier_points.add(len(points) - 1)
        for bp, co in zip(sp.bezier_points, points):
            bp.co = co
            bp.handle_left_type = bp.handle_right_type = "AUTO"
    else:
        sp.points.add(len(points) - 1)
        for p, co in zip(sp.points, points):
            p.co = (*co, 1.0)
        if kind == "NURBS":
            sp.use_endpoint_u = True
            sp.order_u = 3
    sp.use_cyclic_u = cyclic
    obj = bpy.data.objects.new(name, cu)
    obj.location = location
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.update()
    return obj


def read_path(obj):
    return installed_module("scene_read").path_xz_cm(obj, bpy.context.evaluated_depsgraph_get())


def test_poly_curve_becomes_world_xz_centimetres(scene):
    obj = curve_object("POLY", [(0, 0, 0), (1, 0, 0.5), (1, -2, 0)], location=(0.5, 1.0, 3.0))
    # world (x, y) metres -> service (x, z) = 100 * (x, -y); height is dropped
    assert read_path(obj) == pytest.approx([50.0, -100.0, 150.0, -100.0, 150.0, 100.0])


@pytest.mark.parametrize("kind", ["BEZIER", "NURBS"])
def test_smooth_curves_are_read_as_dense_polylines_through_their_ends(scene, kind):
    obj = curve_object(kind, [(0, 0, 0), (2, 1, 0), (4, 0, 0), (6, 2, 0)])
    path = read_path(obj)
    assert len(path) // 2 > 20
    assert path[:2] == pytest.approx([0.0, 0.0], abs=1e-3) and path[-2:] == pytest.approx([600.0, -200.0], abs=1e-3)
    steps = [math.hypot(path[i] - path[i - 2], path[i + 1] - path[i - 1]) for i in range(2, len(path), 2)]
    assert max(steps) < 50.0  # no gap wider than half a metre


def test_cyclic_curve_is_closed(scene):
    path = read_path(curve_object("POLY", [(0, 0, 0), (1, 0, 0), (1, 1, 0)], cyclic=True))
    assert path[-2:] == pytest.approx(path[:2])


def test_path_errors_say_what_to_change(scene):
    scene_read = installed_module("scene_read")
    two = curve_object("POLY", [(0, 0, 0), (1, 0, 0)])
    two.data.splines.new("POLY").points.add(1)
    with pytest.raises(scene_read.SceneError, match="has 2 splines: it needs exactly one"):
        read_path(two)
    with pytest.raises(scene_read.SceneError, match="draw it across the floor"):
        read_path(curve_object("POLY", [(0, 0, 0), (0, 0, 2)], name="vertical"))
    with pytest.raises(scene_read.SceneError, match="pick a path curve"):
        read_path(None)


def test_terrain_mesh_is_world_triangles_in_service_space(scene):
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(1.0, 2.0, 0.5))
    plane = bpy.context.object
    plane.scale = (2.0, 1.0, 1.0)
    bpy.context.view_layer.update()
    vertices, indices = installed_module("scene_read").terrain_triangles_cm(
        plane, bpy.context.evaluated_depsgraph_get()
    )
    assert len(indices) == 6 and len(vertices) == 12
    xs, ys, zs = vertices[0::3], vertices[1::3], vertices[2::3]
    assert {round(y, 4) for y in ys} == {50.0}  # Blender z 0.5 m -> service y 50 cm
    assert (min(xs), max(xs)) == pytest.approx((-100.0, 300.0))
    assert (min(zs), max(zs)) == pytest.approx((-300.0, -100.0))  # service z = -100 * Blender y
