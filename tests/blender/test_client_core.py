"""The shared client core (axes, rotations, skeleton and FK, request building) and the add-on's plain-maths
modules (the rest bones of the PFNN armature, the demo mesh reader)."""

from __future__ import annotations

import math
import random

import pytest

from pfnn_locomotion.client import axes, request_build, rotations
from pfnn_locomotion.client.request_build import GaitMark
from pfnn_locomotion.client.skeleton import N_JOINTS, SkeletonDef
from pfnn_locomotion.proto import locomotion_pb2 as pb

from .conftest import WEIGHTS, installed_module


def random_quat(rng):
    q = [rng.gauss(0.0, 1.0) for _ in range(4)]
    return rotations.quat_normalize(tuple(q))


def close(a, b, tol=1e-9):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def test_blender_to_service_axes_are_metres_to_cm_and_z_up_to_y_up():
    assert axes.service_from_z_up((1.0, 2.0, 3.0), axes.CM_PER_M) == (100.0, 300.0, -200.0)
    assert close(axes.z_up_from_service((100.0, 300.0, -200.0), axes.CM_PER_M), (1.0, 2.0, 3.0))
    flat = [1.0, 2.0, 3.0, -0.5, 0.25, 4.0]
    assert close(axes.z_up_from_service_flat(axes.service_from_z_up_flat(flat, axes.CM_PER_M), axes.CM_PER_M), flat)


def test_axis_rotation_matches_the_point_conversion():
    rng = random.Random(3)
    for _ in range(20):
        v = tuple(rng.uniform(-1, 1) for _ in range(3))
        q = random_quat(rng)
        # rotating in service space then converting == converting then rotating with the Z-up-axes quat
        a = axes.z_up_from_service(rotations.quat_rotate(q, v))
        q_z_up = rotations.quat_mul(rotations.quat_mul(axes.Q_Z_UP_FROM_SERVICE, q), axes.Q_SERVICE_FROM_Z_UP)
        b = rotations.quat_rotate(q_z_up, axes.z_up_from_service(v))
        assert close(a, b, 1e-12)


def test_quaternion_matrix_round_trip_and_shortest_arc():
    rng = random.Random(4)
    for _ in range(50):
        q = random_quat(rng)
        r = rotations.quat_from_matrix3(rotations.quat_to_matrix3(q))
        assert abs(abs(sum(x * y for x, y in zip(q, r))) - 1.0) < 1e-9
    for u, v in [((0, 1, 0), (1, 0, 0)), ((0, 1, 0), (0, -1, 0)), ((1, 2, 3), (-3, 0.5, 2))]:
        q = rotations.quat_between(u, v)
        n = math.sqrt(sum(c * c for c in v))
        assert close(
            rotations.quat_rotate(q, [c / math.sqrt(sum(x * x for x in u)) for c in u]), [c / n for c in v], 1e-9
        )


def test_fk_of_the_rest_pose_reproduces_the_rest_offsets():
    sk = SkeletonDef.bundled()
    assert len(sk.names) == N_JOINTS and sk.names[0] == "Hips"
    g_rot, g_pos = sk.rest_global()
    for j in range(1, N_JOINTS):
        p = sk.parents[j]
        d = math.dist(g_pos[j], g_pos[p])
        assert abs(d - math.sqrt(sum(c * c for c in sk.rest_translation_cm[j]))) < 1e-6


def test_skeleton_from_message_equals_the_bundled_json():
    sk = SkeletonDef.bundled()
    msg = pb.Skeleton(
        joint_names=sk.names,
        parents=sk.parents,
        rest_translation_cm=[c for t in sk.rest_translation_cm for c in t],
        rest_rotation=[c for q in sk.rest_rotation for c in q],
    )
    other = SkeletonDef.from_message(msg)
    assert other.names == sk.names and other.parents == sk.parents
    assert all(close(a, b, 1e-5) for a, b in zip(other.rest_rotation, sk.rest_rotation))


def test_rest_bones_stand_on_the_origin_and_point_along_the_limbs(addon):
    sk = SkeletonDef.bundled()
    bones, origin = installed_module("character").rest_bones(sk)
    feet_z = min(b.head_m[2] for b in bones)
    assert -0.02 < feet_z < 0.05  # toes near the ground at z = 0
    assert abs(bones[0].head_m[0]) < 1e-9 and abs(bones[0].head_m[1]) < 1e-9  # hips above the origin
    thigh, knee = bones[2], bones[3]
    axis_y = rotations.quat_rotate(thigh.rotation, (0.0, 1.0, 0.0))
    to_knee = [k - h for k, h in zip(knee.head_m, thigh.head_m)]
    n = math.sqrt(sum(c * c for c in to_knee))
    assert sum(a * c / n for a, c in zip(axis_y, to_knee)) > 0.999
    assert abs(thigh.length_m - n) < 1e-6


def test_gait_marks_become_sorted_segments_that_end_at_the_next_start():
    marks = [
        GaitMark("jog", 50.0, percent=True, speed_scale=1.2),
        GaitMark("walk", 0.0),
        GaitMark("stand", 300.0, stand_seconds=1.5),
    ]
    segs = request_build.gait_segments(marks, 400.0)
    assert segs == [("walk", 0.0, 200.0, 1.0, 0.0), ("jog", 200.0, 300.0, 1.2, 0.0), ("stand", 300.0, 300.0, 1.0, 1.5)]


def test_request_is_valid_protobuf_with_units_of_the_contract():
    req = request_build.build_animate_request(
        pb, [0.0, 0.0, 0.0, 250.0], [GaitMark("jog", 100.0)], output_fps=24, mode="cubic", foot_ik=False
    )
    ch = req.characters[0]
    assert ch.options.output_fps == 24 and ch.options.mode == pb.PHASE_MODE_CUBIC and not ch.options.foot_ik
    assert [(s.gait, s.start_cm, s.end_cm) for s in ch.segments] == [(pb.GAIT_JOG, 100.0, 250.0)]
    with pytest.raises(ValueError, match="23.976 fps is not supported"):
        request_build.build_animate_request(pb, [0.0, 0.0, 0.0, 250.0], output_fps=23.976)
    with pytest.raises(ValueError, match="shorter than 1 cm"):
        request_build.build_animate_request(pb, [0.0, 0.0, 0.0, 0.5])


@pytest.mark.skipif(not (WEIGHTS / "network" / "character_vertices.bin").is_file(), reason="no PFNN demo mesh")
def test_demo_mesh_reads_with_normalised_skin_weights_on_valid_joints(addon):
    demo_mesh = installed_module("demo_mesh")
    mesh = demo_mesh.load_character_mesh(demo_mesh.find_character_mesh_dir(str(WEIGHTS)))
    assert mesh.vertex_count == 11200 and len(mesh.triangles) == 66918
    sums = [sum(mesh.weights[4 * i : 4 * i + 4]) for i in range(mesh.vertex_count)]
    assert min(sums) > 0.999 and max(sums) < 1.001
    assert min(mesh.joints) >= 0 and max(mesh.joints) < N_JOINTS


def test_errors_name_the_field_the_server_sent_and_where_the_settings_are(addon):
    from pfnn_locomotion.client.remote import RemoteError

    session = installed_module("session")
    err = RemoteError("INVALID_ARGUMENT", "characters[0].path_xz_cm: needs about 900 frames, the limit is 120")
    err.field = "characters[0].path_xz_cm"
    assert session.explain(err, "h:1") == (
        "The server rejected path curve: needs about 900 frames, the limit is 120. The scene is unchanged"
    )
    assert "Preferences > Add-ons > PFNN Locomotion" in session.explain(RemoteError("UNAUTHENTICATED", "no"), "h:1")
    assert session.explain(ValueError("pick a path curve"), "h:1") == "pick a path curve. The scene is unchanged"
