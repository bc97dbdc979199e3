"""Every check of the request codec (`codec.request`), one table row each: a valid request with one thing
broken must fail with a RequestError naming exactly that field (in-process, no server). Removing any
check makes its row fail: the request then passes, or fails later naming another field."""

from __future__ import annotations

import dataclasses
import math

import pytest

from pfnn_locomotion.codec.request import decode_request
from pfnn_locomotion.engine.errors import RequestError
from pfnn_locomotion.engine.specs import Limits
from pfnn_locomotion.proto import locomotion_pb2 as pb

C0 = "characters[0]"


def valid_request() -> pb.AnimateRequest:
    """Two characters, two gait segments and a stand, a heightfield: everything the table breaks."""
    chars = [
        pb.CharacterRequest(
            id=f"c{i}",
            path_xz_cm=[100.0 * i, 0.0, 100.0 * i, 300.0],
            segments=[
                pb.GaitSegment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=100.0),
                pb.GaitSegment(gait=pb.GAIT_STAND, start_cm=100.0, end_cm=100.0, stand_seconds=1.0),
                pb.GaitSegment(gait=pb.GAIT_JOG, start_cm=100.0, end_cm=300.0, speed_scale=1.2),
            ],
            options=pb.CharacterOptions(mode=pb.PHASE_MODE_CONSTANT, output_fps=30, corner_radius_cm=20.0),
        )
        for i in range(2)
    ]
    hf = pb.Heightfield(origin_x_cm=-100, origin_z_cm=-100, cell_size_cm=50, rows=3, cols=3, heights_cm=[0.0] * 9)
    return pb.AnimateRequest(characters=chars, terrain=pb.Terrain(heightfield=hf))


def _mesh(r, vertices=(0, 0, 0, 100, 0, 0, 0, 0, 100), indices=(0, 1, 2), off=None):
    r.terrain.mesh.CopyFrom(pb.TriangleMesh(vertices_cm=list(vertices), indices=list(indices)))
    if off is not None:
        r.terrain.mesh.off_mesh_height_cm = off


def _set(msg, **values):
    for k, v in values.items():
        setattr(msg, k, v)


def _seg(r, j, **values):
    _set(r.characters[0].segments[j], **values)


def _path(r, values):
    del r.characters[0].path_xz_cm[:]
    r.characters[0].path_xz_cm.extend(values)


POSE = [float(v) for v in range(93)]

# (id, how the valid request is broken, the field the error must name, limits)
CASES = [
    # validate_request
    ("no-characters", lambda r: r.ClearField("characters"), "characters", {}),
    ("too-many-characters", lambda r: None, "characters", {"max_characters": 1}),
    ("duplicate-id", lambda r: _set(r.characters[1], id="c0"), "characters[1].id", {}),
    # the path
    ("path-odd", lambda r: r.characters[0].path_xz_cm.append(1.0), f"{C0}.path_xz_cm", {}),
    ("path-too-many-points", lambda r: None, f"{C0}.path_xz_cm", {"max_path_points": 1}),
    ("path-nan", lambda r: _path(r, [0, 0, math.nan, 300]), f"{C0}.path_xz_cm", {}),
    ("path-far", lambda r: _path(r, [0, 0, 0, 1e9]), f"{C0}.path_xz_cm", {}),
    ("path-one-point", lambda r: _path(r, [5, 5, 5, 5]), f"{C0}.path_xz_cm", {}),
    ("path-short", lambda r: _path(r, [0, 0, 0, 0.5]), f"{C0}.path_xz_cm", {}),
    ("path-too-long", lambda r: None, f"{C0}.path_xz_cm", {"max_frames": 10}),
    # options, scale
    ("mode", lambda r: _set(r.characters[0].options, mode=9), f"{C0}.options.mode", {}),
    ("output-fps", lambda r: _set(r.characters[0].options, output_fps=23), f"{C0}.options.output_fps", {}),
    (
        "corner-negative",
        lambda r: _set(r.characters[0].options, corner_radius_cm=-5),
        f"{C0}.options.corner_radius_cm",
        {},
    ),
    (
        "corner-large",
        lambda r: _set(r.characters[0].options, corner_radius_cm=501),
        f"{C0}.options.corner_radius_cm",
        {},
    ),
    (
        "corner-nan",
        lambda r: _set(r.characters[0].options, corner_radius_cm=math.nan),
        f"{C0}.options.corner_radius_cm",
        {},
    ),
    ("settle-negative", lambda r: _set(r.characters[0].options, settle_seconds=-1), f"{C0}.options.settle_seconds", {}),
    ("settle-large", lambda r: _set(r.characters[0].options, settle_seconds=31), f"{C0}.options.settle_seconds", {}),
    (
        "settle-inf",
        lambda r: _set(r.characters[0].options, settle_seconds=math.inf),
        f"{C0}.options.settle_seconds",
        {},
    ),
    ("scale-small", lambda r: _set(r.characters[0], scale=0.1), f"{C0}.scale", {}),
    ("scale-large", lambda r: _set(r.characters[0], scale=6.0), f"{C0}.scale", {}),
    ("scale-nan", lambda r: _set(r.characters[0], scale=math.nan), f"{C0}.scale", {}),
    # gait segments
    ("gait-unspecified", lambda r: _seg(r, 0, gait=0), f"{C0}.segments[0].gait", {}),
    ("gait-unknown", lambda r: _seg(r, 2, gait=42), f"{C0}.segments[2].gait", {}),
    ("start-nan", lambda r: _seg(r, 0, start_cm=math.nan), f"{C0}.segments[0].start_cm", {}),
    ("end-inf", lambda r: _seg(r, 0, end_cm=math.inf), f"{C0}.segments[0].end_cm", {}),
    ("speed-nan", lambda r: _seg(r, 2, speed_scale=math.nan), f"{C0}.segments[2].speed_scale", {}),
    ("stand-seconds-nan", lambda r: _seg(r, 1, stand_seconds=math.nan), f"{C0}.segments[1].stand_seconds", {}),
    ("segment-before-path", lambda r: _seg(r, 0, start_cm=-5.0), f"{C0}.segments[0]", {}),
    ("segment-past-path", lambda r: _seg(r, 2, end_cm=350.0), f"{C0}.segments[2]", {}),
    ("end-before-start", lambda r: _seg(r, 0, start_cm=50.0, end_cm=40.0), f"{C0}.segments[0].end_cm", {}),
    ("zero-length-walk", lambda r: _seg(r, 0, end_cm=0.0), f"{C0}.segments[0].end_cm", {}),
    ("overlap", lambda r: _seg(r, 2, start_cm=50.0), f"{C0}.segments[2].start_cm", {}),
    ("speed-low", lambda r: _seg(r, 2, speed_scale=0.3), f"{C0}.segments[2].speed_scale", {}),
    ("speed-high", lambda r: _seg(r, 2, speed_scale=1.6), f"{C0}.segments[2].speed_scale", {}),
    ("stand-too-long", lambda r: _seg(r, 1, stand_seconds=601.0), f"{C0}.segments[1].stand_seconds", {}),
    ("stand-negative", lambda r: _seg(r, 1, stand_seconds=-1.0), f"{C0}.segments[1].stand_seconds", {}),
    ("stand-on-walk", lambda r: _seg(r, 0, stand_seconds=2.0), f"{C0}.segments[0].stand_seconds", {}),
    ("arrival-negative", lambda r: _seg(r, 2, arrival_frame=-1), f"{C0}.segments[2].arrival_frame", {}),
    # poses
    ("pose-count", lambda r: r.characters[0].joint_positions_cm.extend([0.0] * 92), f"{C0}.joint_positions_cm", {}),
    ("pose-nan", lambda r: r.characters[0].joint_positions_cm.extend([math.nan] * 93), f"{C0}.joint_positions_cm", {}),
    (
        "previous-count",
        lambda r: (
            r.characters[0].joint_positions_cm.extend(POSE),
            r.characters[0].previous_joint_positions_cm.extend([0.0] * 3),
        ),
        f"{C0}.previous_joint_positions_cm",
        {},
    ),
    (
        "previous-without-pose",
        lambda r: r.characters[0].previous_joint_positions_cm.extend(POSE),
        f"{C0}.previous_joint_positions_cm",
        {},
    ),
    # decode_terrain: flat, heightfield, mesh, id
    ("flat-nan", lambda r: r.terrain.flat.CopyFrom(pb.FlatTerrain(height_cm=math.nan)), "terrain.flat.height_cm", {}),
    ("heightfield-rows", lambda r: _set(r.terrain.heightfield, rows=1), "terrain.heightfield", {}),
    (
        "heightfield-cell",
        lambda r: _set(r.terrain.heightfield, cell_size_cm=0.0),
        "terrain.heightfield.cell_size_cm",
        {},
    ),
    (
        "heightfield-cell-nan",
        lambda r: _set(r.terrain.heightfield, cell_size_cm=math.nan),
        "terrain.heightfield.cell_size_cm",
        {},
    ),
    (
        "heightfield-origin",
        lambda r: _set(r.terrain.heightfield, origin_z_cm=math.inf),
        "terrain.heightfield.origin_x_cm",
        {},
    ),
    ("heightfield-triangles", lambda r: None, "terrain.heightfield", {"max_mesh_triangles": 7}),
    ("heightfield-count", lambda r: r.terrain.heightfield.heights_cm.append(0.0), "terrain.heightfield.heights_cm", {}),
    (
        "heightfield-nan",
        lambda r: r.terrain.heightfield.heights_cm.__setitem__(4, math.nan),
        "terrain.heightfield.heights_cm",
        {},
    ),
    ("mesh-empty", lambda r: _mesh(r, vertices=(), indices=()), "terrain.mesh", {}),
    ("mesh-vertices-3", lambda r: _mesh(r, vertices=(0, 0, 0, 1)), "terrain.mesh.vertices_cm", {}),
    ("mesh-indices-3", lambda r: _mesh(r, indices=(0, 1)), "terrain.mesh.indices", {}),
    ("mesh-triangles", lambda r: _mesh(r, indices=(0, 1, 2, 2, 1, 0)), "terrain.mesh", {"max_mesh_triangles": 1}),
    (
        "mesh-vertices-nan",
        lambda r: _mesh(r, vertices=(0, 0, 0, 100, math.nan, 0, 0, 0, 100)),
        "terrain.mesh.vertices_cm",
        {},
    ),
    ("mesh-index-range", lambda r: _mesh(r, indices=(0, 1, 3)), "terrain.mesh.indices", {}),
    ("mesh-off-height", lambda r: _mesh(r, off=math.nan), "terrain.mesh.off_mesh_height_cm", {}),
    ("terrain-id-here", lambda r: r.terrain.CopyFrom(pb.Terrain(terrain_id="abc")), "terrain.terrain_id", {}),
]


# where two checks name the same field, the message tells them apart
MESSAGES = {"path-one-point": "at least 2 distinct points", "path-short": "at least 1 cm long"}


def test_the_valid_request_is_valid():
    spec = decode_request(valid_request(), Limits())
    assert len(spec.characters) == 2 and len(spec.characters[0].segments) == 3


def test_a_terrain_id_is_looked_up_with_the_resolver():
    from pfnn_locomotion.engine.geometry.terrain import FlatTerrain

    request = valid_request()
    request.terrain.CopyFrom(pb.Terrain(terrain_id="abc"))
    ground = FlatTerrain(12.0)
    asked: list[str] = []

    def resolve(terrain_id: str):
        asked.append(terrain_id)
        return ground

    spec = decode_request(request, Limits(), terrain_resolver=resolve)
    assert spec.terrain is ground and asked == ["abc"]


@pytest.mark.parametrize("name, case, field, limits", CASES, ids=[c[0] for c in CASES])
def test_each_check_names_the_field_it_checks(name, case, field, limits):
    request = valid_request()
    case(request)
    with pytest.raises(RequestError) as err:
        decode_request(request, dataclasses.replace(Limits(), **limits))
    assert err.value.field == field, str(err.value)
    assert MESSAGES.get(name, "") in err.value.detail
    assert str(err.value).startswith(f"{field}: ") and err.value.detail
    expected_code = "NOT_FOUND" if field == "terrain.terrain_id" else "INVALID_ARGUMENT"
    assert err.value.code == expected_code
