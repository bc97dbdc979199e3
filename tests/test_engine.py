"""The path-following engine on the real weights: following, speeds, cadence, skate, consistency of
rotations and positions, corners, resampling, determinism, and the bad-input table."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.codec.request import decode_request
from pfnn_locomotion.engine import metrics, quat
from pfnn_locomotion.engine import skeleton as S
from pfnn_locomotion.engine.errors import RequestError
from pfnn_locomotion.engine.geometry.terrain import FlatTerrain
from pfnn_locomotion.io.bvh import read_bvh
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character, result_arrays

STRAIGHT = [[0.0, 0.0], [0.0, 1200.0]]


def run(engine, *chars, terrain=None):
    req = pb.AnimateRequest(characters=list(chars))
    if terrain is not None:
        req.terrain.CopyFrom(terrain)
    return engine.animate(req)


@pytest.fixture(scope="module")
def walk(engine):
    return result_arrays(run(engine, character(STRAIGHT, [("walk", 0, 1200)])).characters[0])


@pytest.fixture(scope="module")
def jog(engine):
    return result_arrays(run(engine, character(STRAIGHT, [("jog", 0, 1200)])).characters[0])


@pytest.fixture(scope="module")
def mocap_walk(data_root):
    names, parents, offsets, fps, root, rot = read_bvh(data_root / "animations" / "LocomotionFlat04_000.bvh")
    pos = metrics.mocap_positions(names, parents, offsets, root[:2300:2], rot[:2300:2])
    return pos


def test_straight_walk_follows_the_path_and_arrives(walk):
    dev = metrics.path_deviation(walk["root"][:, [0, 2]], np.array(STRAIGHT))
    assert dev["mean_cm"] < 3.0
    assert dev["max_cm"] < 10.0
    assert abs(walk["root"][-1, 2] - 1200.0) < 5.0
    assert walk["progress"][-1] > 1195.0


def test_walk_and_jog_cadence_near_mocap(walk, jog):
    """Mocap: walk 1.8-2.1, jog 2.6-2.7 steps/s; within 20%. Measured over the steady middle."""
    assert 0.8 * 1.8 <= metrics.cadence_steps_per_s(walk["contacts"][150:-150]) <= 1.2 * 2.1
    assert 0.8 * 2.6 <= metrics.cadence_steps_per_s(jog["contacts"][150:-150]) <= 1.2 * 2.7


def test_gait_default_speed_is_where_the_network_settles(engine):
    """The network's own root speed equals the trajectory speed at the table's natural speed (+-5%)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from calibrate_speeds import fixed_points, measure
    from pfnn_locomotion.engine import gaits

    rows = measure(
        engine.engine, ["walk", "jog"], np.array([1.4, 1.6, 1.8, 2.0, 2.6, 2.8, 3.0]), frames=420, steady_from=240
    )
    fp = fixed_points(rows)
    for g in ("walk", "jog"):
        pts = fp[g]["natural_cm_per_frame"]
        assert pts, f"no fixed point for {g}"
        assert min(abs(p - gaits.NATURAL_SPEED[g]) for p in pts) < 0.05 * gaits.NATURAL_SPEED[g]


def test_foot_skate_no_worse_than_twice_mocap(walk, mocap_walk):
    ref = metrics.foot_skate(mocap_walk, metrics.mocap_contacts(mocap_walk))
    got = metrics.foot_skate(walk["joints"], walk["contacts"])
    assert got["heel"] <= 2 * max(ref["heel"], 0.1)
    assert got["toe"] <= 2 * max(ref["toe"], 0.1)


def test_fk_of_returned_rotations_gives_returned_positions(walk):
    """Rebuild world positions from the local quaternions with an FK written here, not the engine's."""
    sk = S.default_skeleton()
    q, off = walk["rot"], walk["offsets"]
    F = len(q)
    g_rot = np.zeros((F, 31, 3, 3))
    pos = np.zeros((F, 31, 3))
    for j in range(31):
        m = quat.to_matrix(q[:, j])
        p = sk.parents[j]
        if p < 0:
            g_rot[:, j], pos[:, j] = m, walk["joints"][:, 0]
        else:
            g_rot[:, j] = g_rot[:, p] @ m
            pos[:, j] = pos[:, p] + np.einsum("fij,j->fi", g_rot[:, p], off[j])
    assert np.abs(pos - walk["joints"]).max() < 0.5


def test_quaternions_unit_and_hemisphere_continuous(walk):
    q = walk["rot"]
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-4)
    assert (np.sum(q[1:] * q[:-1], -1) > 0).all()


def test_bone_lengths_are_the_skeletons(walk):
    assert metrics.bone_length_change(walk["joints"], S.default_skeleton().parents) < 1e-3


def test_sharp_corner_turns_smoothly(engine):
    path = [[0, 0], [0, 500], [500, 500]]
    r = result_arrays(run(engine, character(path, [("walk", 0, 1000)])).characters[0])
    assert metrics.max_yaw_step_deg(r["yaw"]) <= 6.0
    dev = metrics.path_deviation(r["root"][:, [0, 2]], np.array(path, float))
    assert dev["max_cm"] < 45.0  # within the automatic easing radius (40 cm walking) plus the hip sway
    assert np.linalg.norm(r["root"][-1, [0, 2]] - [500, 500]) < 10.0


def test_several_characters_finish_at_their_own_frames(engine):
    a = character([[0, 0], [0, 300]], [("walk", 0, 300)], id="short")
    b = character([[100, 0], [100, 900]], [("jog", 0, 900)], id="long", mode="cubic")
    resp = run(engine, a, b)
    ra, rb = (result_arrays(c) for c in resp.characters)
    assert [c.id for c in resp.characters] == ["short", "long"]
    assert resp.characters[0].frame_count < resp.characters[1].frame_count
    assert abs(ra["root"][-1, 2] - 300) < 5 and abs(rb["root"][-1, 2] - 900) < 5


def test_output_frame_rates_resample(engine):
    r60 = run(engine, character([[0, 0], [0, 300]], [("walk", 0, 300)])).characters[0]
    r24 = run(engine, character([[0, 0], [0, 300]], [("walk", 0, 300)], fps=24)).characters[0]
    assert r24.fps == 24
    assert abs(r24.frame_count - (r60.frame_count - 1) * 24 / 60 - 1) <= 1
    a60, a24 = result_arrays(r60), result_arrays(r24)
    assert np.abs(a24["joints"][-1] - a60["joints"][-1]).max() < 1.0


def test_same_request_same_bytes(engine):
    ch = character([[0, 0], [200, 200], [0, 400]], [("walk", 0, 200), ("jog", 200, 560)], mode="linear")
    a = run(engine, ch).characters[0].SerializeToString()
    b = run(engine, ch).characters[0].SerializeToString()
    assert a == b


def test_starts_from_given_pose_without_teleport(engine, walk):
    pose = walk["joints"][100] + np.array([40.0, 0.0, -60.0])  # away from the path start
    ch = character(STRAIGHT, [("walk", 0, 1200)])
    ch.joint_positions_cm.extend(pose.reshape(-1).tolist())
    r = result_arrays(run(engine, ch).characters[0])
    assert np.linalg.norm(r["joints"][0, 0, [0, 2]] - pose[0, [0, 2]]) < 5.0
    assert abs(r["root"][-1, 2] - 1200) < 10.0


def test_progress_events_and_cancel(engine):
    events = []
    req = pb.AnimateRequest(characters=[character(STRAIGHT, [("walk", 0, 1200)])])
    engine.animate(req, progress=events.append)
    assert events and events[-1].characters_done == 1 and events[-1].frames_done == events[-1].frames_total
    from pfnn_locomotion.engine.errors import Cancelled

    calls = []
    with pytest.raises(Cancelled):
        engine.animate(req, cancel=lambda: calls.append(1) or len(calls) > 20)


def test_stream_events_reassemble_to_the_unary_result(engine):
    from pfnn_locomotion.client.remote import StreamAssembler

    req = pb.AnimateRequest(characters=[character([[0, 0], [0, 400]], [("walk", 0, 400)])])
    unary = engine.animate(req).characters[0]
    events = list(engine.animate_events(req, chunk_frames=100))
    kinds = [e.WhichOneof("event") for e in events]
    assert kinds[0] == "progress" and kinds[-1] == "done" and "chunk" in kinds
    asm = StreamAssembler(1)
    for e in events:
        if e.WhichOneof("event") == "chunk":
            asm.add(e.chunk)
    merged = asm.response().characters[0]
    assert merged.SerializeToString() == unary.SerializeToString()


# ---- terrain


def test_walks_over_a_slope_without_penetration(engine):
    from pfnn_locomotion.engine.geometry.terrain import HeightfieldTerrain
    from pfnn_locomotion.scenes import heightfield_proto

    z = np.arange(0, 1400, 10.0)
    h = np.tile((np.tan(np.radians(10)) * np.maximum(z - 300, 0))[:, None], (1, 40))
    terrain = HeightfieldTerrain(-200, 0, 10.0, h)
    r = result_arrays(
        run(
            engine, character([[0, 50], [0, 1100]], [("walk", 0, 1050)]), terrain=heightfield_proto(terrain)
        ).characters[0]
    )
    pen = metrics.penetration(r["joints"], terrain.heights)
    assert pen["max_cm"] < 0.5
    assert r["root"][-1, 1] > 100  # climbed


# ---- the bad-input table


def good():
    return character([[0, 0], [0, 300]], [("walk", 0, 300)])


def bad_cases():
    cases = []

    def case(field, mutate, terrain=None):
        ch = good()
        mutate(ch)
        req = pb.AnimateRequest(characters=[ch])
        if terrain is not None:
            terrain(req.terrain)
        cases.append(pytest.param(req, field, id=field))

    case("characters[0].path_xz_cm", lambda c: c.path_xz_cm.__setitem__(1, float("nan")))
    case("characters[0].path_xz_cm", lambda c: c.path_xz_cm.append(1.0))
    case("characters[0].path_xz_cm", lambda c: (c.ClearField("path_xz_cm"), c.path_xz_cm.extend([1, 1])))
    case("characters[0].path_xz_cm", lambda c: (c.ClearField("path_xz_cm"), c.path_xz_cm.extend([1, 1, 1, 1])))
    case("characters[0].joint_positions_cm", lambda c: c.joint_positions_cm.extend([0.0] * 10))
    case("characters[0].joint_positions_cm", lambda c: c.joint_positions_cm.extend([float("inf")] * 93))
    case("characters[0].segments[1]", lambda c: c.segments.add(gait=pb.GAIT_JOG, start_cm=300, end_cm=900))
    case("characters[0].segments[1].start_cm", lambda c: c.segments.add(gait=pb.GAIT_JOG, start_cm=100, end_cm=200))
    case("characters[0].segments[0].gait", lambda c: setattr(c.segments[0], "gait", 0))
    case("characters[0].segments[0].gait", lambda c: setattr(c.segments[0], "gait", 42))
    case("characters[0].segments[0].end_cm", lambda c: setattr(c.segments[0], "end_cm", 0.0))
    case("characters[0].segments[0].speed_scale", lambda c: setattr(c.segments[0], "speed_scale", 9.0))
    case("characters[0].options.output_fps", lambda c: setattr(c.options, "output_fps", 23))
    case("characters[0].options.mode", lambda c: setattr(c.options, "mode", 9))
    case("characters[0].scale", lambda c: setattr(c, "scale", -1.0))
    case("terrain.mesh", lambda c: None, terrain=lambda t: t.mesh.SetInParent())
    case(
        "terrain.mesh.indices",
        lambda c: None,
        terrain=lambda t: (t.mesh.vertices_cm.extend([0, 0, 0, 1, 0, 0, 0, 0, 1]), t.mesh.indices.extend([0, 1, 3])),
    )
    case(
        "terrain.heightfield.heights_cm",
        lambda c: None,
        terrain=lambda t: (
            setattr(t.heightfield, "rows", 2),
            setattr(t.heightfield, "cols", 2),
            setattr(t.heightfield, "cell_size_cm", 1.0),
            t.heightfield.heights_cm.extend([0, 0, 0]),
        ),
    )
    return cases


@pytest.mark.parametrize("request_msg,field", bad_cases())
def test_bad_input_names_the_field(engine, request_msg, field):
    with pytest.raises(RequestError) as err:
        engine.animate(request_msg)
    assert err.value.field == field
    assert str(err.value).startswith(field + ": ")


def test_empty_request_and_duplicate_ids(engine):
    with pytest.raises(RequestError, match="^characters: is empty"):
        engine.animate(pb.AnimateRequest())
    with pytest.raises(RequestError) as err:
        engine.animate(pb.AnimateRequest(characters=[good(), good()]))
    assert err.value.field == "characters[1].id"


def test_flat_terrain_default(engine):
    assert isinstance(decode_request(pb.AnimateRequest(characters=[good()]), engine.limits).terrain, FlatTerrain)


def test_a_tiny_path_stands_and_finishes(engine):
    """20 cm with a short settle: the feet never leave the ground (a contact that never ends)."""
    r = result_arrays(run(engine, character([[0, 0], [0, 20]], [], settle_seconds=0.1)).characters[0])
    assert len(r["joints"]) > 10
    assert np.linalg.norm(r["root"][-1, [0, 2]] - [0, 20]) < 10.0


def test_impossible_arrival_frame_says_what_is_possible_in_the_requests_frames(engine):
    ch = character([[0, 0], [0, 500]], [{"gait": "walk", "start_cm": 0, "end_cm": 500, "arrival_frame": 50}], fps=24)
    with pytest.raises(RequestError) as err:
        engine.animate(pb.AnimateRequest(characters=[ch]))
    assert err.value.field == "characters[0].segments[0].arrival_frame"
    assert "(at 24 fps)" in str(err.value) and "asked 50" in str(err.value)
