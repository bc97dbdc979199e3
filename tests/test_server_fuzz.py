"""Property tests: random, malformed and extreme requests sent to a real server. Every call gets a status
(never INTERNAL for a well-formed message, never a traceback), and the server stays up and SERVING."""

from __future__ import annotations

import math

import grpc
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc

try:
    from tests.server_fixtures import running_server
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import running_server  # noqa: F401

SETTINGS = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large],
)
ANSWERS = {
    grpc.StatusCode.OK,
    grpc.StatusCode.INVALID_ARGUMENT,
    grpc.StatusCode.RESOURCE_EXHAUSTED,
    grpc.StatusCode.NOT_FOUND,
}
EXTREME = [math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, -0.0, 1e-40]

# Small, so that the well-formed requests that are valid stay cheap to animate.
coord = st.one_of(st.floats(-150, 150, width=32), st.sampled_from(EXTREME))
small = st.one_of(st.floats(-2, 3, width=32), st.sampled_from(EXTREME))
floats = lambda n: st.lists(coord, max_size=n)  # noqa: E731

segment = st.builds(
    pb.GaitSegment,
    gait=st.integers(-2, 7),
    start_cm=coord,
    end_cm=coord,
    speed_scale=small,
    stand_seconds=st.sampled_from([0.0, 0.3, -1.0, 1e9, math.nan]),
    arrival_frame=st.integers(-3, 400),
)
options = st.builds(
    pb.CharacterOptions,
    mode=st.integers(-1, 5),
    output_fps=st.sampled_from([0, 24, 25, 30, 50, 60, 23, -1, 1000]),
    foot_ik=st.booleans(),
    corner_radius_cm=st.sampled_from([0.0, 20.0, -5.0, 1e6, math.nan]),
    settle_seconds=st.sampled_from([0.1, 0.0, -1.0, 40.0, math.inf]),
)
pose = st.one_of(st.just([]), st.lists(st.floats(-100, 100, width=32), min_size=93, max_size=93), floats(100))
character = st.builds(
    pb.CharacterRequest,
    id=st.text(max_size=4),
    joint_positions_cm=pose,
    previous_joint_positions_cm=pose,
    path_xz_cm=floats(9),
    segments=st.lists(segment, max_size=3),
    options=options,
    scale=st.sampled_from([0.0, 1.0, 0.5, 0.1, 10.0, math.nan]),
)
terrain = st.one_of(
    st.builds(pb.Terrain, flat=st.builds(pb.FlatTerrain, height_cm=small)),
    st.builds(
        pb.Terrain,
        heightfield=st.builds(
            pb.Heightfield,
            origin_x_cm=coord,
            origin_z_cm=coord,
            cell_size_cm=st.sampled_from([0.0, 50.0, -1.0, math.nan]),
            rows=st.integers(-1, 4),
            cols=st.integers(-1, 4),
            heights_cm=floats(17),
        ),
    ),
    st.builds(
        pb.Terrain,
        mesh=st.builds(pb.TriangleMesh, vertices_cm=floats(19), indices=st.lists(st.integers(0, 8), max_size=13)),
    ),
    st.builds(pb.Terrain, terrain_id=st.text(max_size=8)),
)
wild_request = st.builds(
    pb.AnimateRequest, characters=st.lists(character, max_size=3), terrain=st.one_of(st.none(), terrain)
)


@st.composite
def near_valid_character(draw, index: int):
    """A valid character (a short walk, jog or crouch) with at most one part swapped for a wild one."""
    x, z = draw(st.floats(-100, 100)), draw(st.floats(-100, 100))
    angle, length = draw(st.floats(0, 2 * math.pi)), draw(st.floats(20, 120))
    path = [x, z, x + length * math.sin(angle), z + length * math.cos(angle)]
    gait = draw(st.sampled_from([pb.GAIT_WALK, pb.GAIT_JOG, pb.GAIT_CROUCH]))
    split = draw(st.floats(0.2, 0.8)) * length
    segments = [
        pb.GaitSegment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=split),
        pb.GaitSegment(gait=gait, start_cm=split, end_cm=length, speed_scale=draw(st.floats(0.6, 1.4))),
    ]
    ch = pb.CharacterRequest(
        id=f"c{index}",
        path_xz_cm=path,
        segments=draw(st.sampled_from([[], segments])),
        options=pb.CharacterOptions(
            mode=draw(st.integers(1, 3)), settle_seconds=0.1, output_fps=draw(st.sampled_from([0, 24, 30]))
        ),
    )
    wild = draw(st.sampled_from(["none", "none", "path", "segments", "options", "pose", "scale", "id"]))
    if wild == "path":
        ch.path_xz_cm[draw(st.integers(0, 3))] = draw(st.sampled_from(EXTREME))
    elif wild == "segments":
        ch.segments.append(draw(segment))
    elif wild == "options":
        ch.options.CopyFrom(draw(options))
    elif wild == "pose":
        ch.joint_positions_cm.extend(draw(pose))
    elif wild == "scale":
        ch.scale = draw(small)
    elif wild == "id" and index:
        ch.id = "c0"
    return ch


@st.composite
def near_valid_request(draw):
    n = draw(st.integers(1, 3))
    req = pb.AnimateRequest(characters=[draw(near_valid_character(i)) for i in range(n)])
    ground = draw(st.one_of(st.none(), st.none(), terrain))
    if ground is not None:
        req.terrain.CopyFrom(ground)
    return req


request = st.one_of(wild_request, near_valid_request())


@pytest.fixture(scope="module")
def channel(running_server):
    with grpc.insecure_channel(running_server.target) as ch:
        yield ch


def _status(call):
    try:
        call()
        return grpc.StatusCode.OK, ""
    except grpc.RpcError as err:
        return err.code(), err.details() or ""


@settings(max_examples=400, **SETTINGS)
@given(req=request)
def test_every_structured_request_gets_a_clear_status(channel, req):
    stub = pb_grpc.LocomotionStub(channel)
    code, details = _status(lambda: stub.Animate(req, timeout=30))
    assert code in ANSWERS, (code, details, req)
    assert "Traceback" not in details
    if code != grpc.StatusCode.OK:
        assert details.split(":")[0].strip(), details  # names a field


@settings(max_examples=1000, **SETTINGS)
@given(data=st.binary(max_size=200), method=st.sampled_from(["Animate", "AnimateStream", "GetSkeleton"]))
def test_random_bytes_get_a_status(channel, data, method):
    path = f"/pfnn.locomotion.v1.Locomotion/{method}"
    if method == "AnimateStream":
        code, details = _status(lambda: list(channel.unary_stream(path)(data, timeout=30)))
    else:
        code, details = _status(lambda: channel.unary_unary(path)(data, timeout=30))
    # bytes that are no message at all fail to deserialize: grpc's own INTERNAL, with no traceback
    assert code in ANSWERS | {grpc.StatusCode.INTERNAL}, (code, details)
    assert "Traceback" not in details


@settings(max_examples=300, **SETTINGS)
@given(chunks=st.lists(st.binary(max_size=64), max_size=4))
def test_random_terrain_uploads_get_a_status(channel, chunks):
    stub = pb_grpc.LocomotionStub(channel)
    code, details = _status(lambda: stub.PutTerrain(iter([pb.TerrainChunk(data=c) for c in chunks]), timeout=30))
    assert code in ANSWERS, (code, details)
    assert "Traceback" not in details


def test_the_server_is_still_serving_with_no_internal_error(running_server):
    """Runs after the property tests of this module."""
    with running_server.client(retries=0) as client:
        assert client.health() == "SERVING"
    assert running_server.proc.poll() is None
    internal = running_server.metric("pfnn_errors_total", method="Animate", code="INTERNAL")
    assert internal == 0, list(running_server.log_events("internal_error"))[:3]
