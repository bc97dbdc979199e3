"""Property tests: random, malformed and extreme requests sent to a real server. Every call gets a status
(never INTERNAL for a well-formed message, never a traceback), and the server stays up and SERVING.

The near-valid requests know what they broke: each is a valid request with at most one field corrupted
(`corrupted_request` draws the field and an invalid value for it), and the rejection must name exactly that
field in its rich status (`google.rpc.BadRequest`, read back with `RemoteError.of(err).field`)."""

from __future__ import annotations

import math

import grpc
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfnn_locomotion.client import RemoteError
from pfnn_locomotion.client.contract import GAIT_BY_VALUE, MODE_BY_VALUE, OUTPUT_FPS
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


def valid_character(draw, index: int) -> pb.CharacterRequest:
    """A valid character: a short straight walk, then walk, jog or crouch."""
    x, z = draw(st.floats(-100, 100)), draw(st.floats(-100, 100))
    angle, length = draw(st.floats(0, 2 * math.pi)), draw(st.floats(20, 120))
    path = [x, z, x + length * math.sin(angle), z + length * math.cos(angle)]
    gait = draw(st.sampled_from([pb.GAIT_WALK, pb.GAIT_JOG, pb.GAIT_CROUCH]))
    split = draw(st.floats(0.2, 0.8)) * length
    segments = [
        pb.GaitSegment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=split),
        pb.GaitSegment(gait=gait, start_cm=split, end_cm=length, speed_scale=draw(st.floats(0.6, 1.4))),
    ]
    return pb.CharacterRequest(
        id=f"c{index}",
        path_xz_cm=path,
        segments=segments,
        options=pb.CharacterOptions(
            mode=draw(st.integers(1, 3)), settle_seconds=0.1, output_fps=draw(st.sampled_from([0, 24, 30]))
        ),
    )


def _outside(low: float, high: float):
    """Values clearly outside [low, high] (a margin, so that the wire's float32 cannot round them in), NaN."""
    margin_low, margin_high = 0.01 * max(1.0, abs(low)), 0.01 * max(1.0, abs(high))
    return st.one_of(st.floats(-1e6, low - margin_low), st.floats(high + margin_high, 1e6), st.just(math.nan))


# field (under characters[i]) -> how to corrupt it: fn(draw, character) sets an invalid value
def _path_value(draw, ch):
    ch.path_xz_cm[draw(st.integers(0, 3))] = draw(st.sampled_from([math.nan, math.inf, -math.inf, 1e30, -3.4e38]))


def _seg1_start_overlaps(draw, ch):
    split = ch.segments[0].end_cm
    ch.segments[1].start_cm = draw(st.floats(0.0, split - 1.5))  # inside the path, before segment 0 ends


def _seg1_past_the_path(draw, ch):
    ch.segments[1].end_cm = ch.segments[1].end_cm + draw(st.floats(2.0, 1000.0))


CHARACTER_CORRUPTIONS = {
    "path_xz_cm": _path_value,
    "options.mode": lambda d, ch: setattr(
        ch.options, "mode", d(st.integers(-50, 50).filter(lambda v: v not in MODE_BY_VALUE))
    ),
    "options.output_fps": lambda d, ch: setattr(
        ch.options, "output_fps", d(st.integers(-5, 1000).filter(lambda v: v != 0 and v not in OUTPUT_FPS))
    ),
    "options.corner_radius_cm": lambda d, ch: setattr(ch.options, "corner_radius_cm", d(_outside(0, 500))),
    "options.settle_seconds": lambda d, ch: setattr(ch.options, "settle_seconds", d(_outside(0, 30))),
    "scale": lambda d, ch: setattr(ch, "scale", d(_outside(0.2, 5.0).filter(lambda v: not abs(v) < 1e-3))),
    "segments[1].gait": lambda d, ch: setattr(
        ch.segments[1], "gait", d(st.integers(-20, 20).filter(lambda v: v not in GAIT_BY_VALUE))
    ),
    "segments[1].speed_scale": lambda d, ch: setattr(
        ch.segments[1], "speed_scale", d(_outside(0.5, 1.5).filter(lambda v: not abs(v) < 1e-3))
    ),
    "segments[1].stand_seconds": lambda d, ch: setattr(ch.segments[1], "stand_seconds", d(st.floats(0.1, 600))),
    "segments[1].arrival_frame": lambda d, ch: setattr(ch.segments[1], "arrival_frame", d(st.integers(-1000, -1))),
    "segments[1].start_cm": _seg1_start_overlaps,
    "segments[1]": _seg1_past_the_path,
    "joint_positions_cm": lambda d, ch: ch.joint_positions_cm.extend(
        d(st.lists(st.floats(-100, 100), min_size=1, max_size=200).filter(lambda v: len(v) != 93))
    ),
    "previous_joint_positions_cm": lambda d, ch: ch.previous_joint_positions_cm.extend(
        d(st.lists(st.floats(-100, 100), min_size=93, max_size=93))
    ),
}
TERRAIN_CORRUPTIONS = {
    "terrain.flat.height_cm": lambda d, r: r.terrain.flat.CopyFrom(
        pb.FlatTerrain(height_cm=d(st.sampled_from([math.nan, math.inf, -math.inf])))
    ),
    "terrain.heightfield.cell_size_cm": lambda d, r: r.terrain.heightfield.CopyFrom(
        pb.Heightfield(rows=2, cols=2, heights_cm=[0.0] * 4, cell_size_cm=d(st.sampled_from([0.0, -1.0, math.nan])))
    ),
    "terrain.mesh.indices": lambda d, r: r.terrain.mesh.CopyFrom(
        pb.TriangleMesh(vertices_cm=[0, 0, 0, 100, 0, 0, 0, 0, 100], indices=[0, 1, d(st.integers(3, 1000))])
    ),
}


@st.composite
def corrupted_request(draw):
    """(request, field): a valid request of 1-3 characters with exactly one field made invalid, and that
    field's full name; or (a valid request, None)."""
    n = draw(st.integers(1, 3))
    req = pb.AnimateRequest(characters=[valid_character(draw, i) for i in range(n)])
    where = draw(st.sampled_from(["none", "character", "character", "character", "id", "terrain"]))
    if where == "character":
        i = draw(st.integers(0, n - 1))
        name = draw(st.sampled_from(sorted(CHARACTER_CORRUPTIONS)))
        CHARACTER_CORRUPTIONS[name](draw, req.characters[i])
        return req, f"characters[{i}].{name}"
    if where == "id" and n > 1:
        i = draw(st.integers(1, n - 1))
        req.characters[i].id = "c0"
        return req, f"characters[{i}].id"
    if where == "terrain":
        name = draw(st.sampled_from(sorted(TERRAIN_CORRUPTIONS)))
        TERRAIN_CORRUPTIONS[name](draw, req)
        return req, name
    return req, None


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


def _rejection(call) -> tuple[grpc.StatusCode, RemoteError | None]:
    try:
        call()
        return grpc.StatusCode.OK, None
    except grpc.RpcError as err:
        return err.code(), RemoteError.of(err)


@settings(max_examples=300, **SETTINGS)
@given(req=wild_request)
def test_every_structured_request_gets_a_clear_status(channel, req):
    stub = pb_grpc.LocomotionStub(channel)
    code, err = _rejection(lambda: stub.Animate(req, timeout=30))
    assert code in ANSWERS, (code, err, req)
    if err is not None:
        assert "Traceback" not in err.details
    if code == grpc.StatusCode.INVALID_ARGUMENT:
        assert err is not None and err.field, err  # the rich status names a field ...
        assert err.details.startswith(err.field + ":"), err  # ... the one the message names


@settings(max_examples=250, **SETTINGS)
@given(case=corrupted_request())
def test_a_rejection_names_the_field_the_request_broke(channel, case):
    req, broken = case
    stub = pb_grpc.LocomotionStub(channel)
    code, err = _rejection(lambda: stub.Animate(req, timeout=30))
    if broken is None:
        assert code == grpc.StatusCode.OK, (err, req)
        return
    assert code == grpc.StatusCode.INVALID_ARGUMENT, (code, err, broken, req)
    assert err is not None and err.field == broken, (err.field if err else None, broken, err)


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
