"""Invalid input over both Animate RPCs: INVALID_ARGUMENT naming the field, in the message and as data
(a google.rpc.BadRequest field violation), never a traceback."""

from __future__ import annotations

import math

import grpc
import pytest
from google.rpc import error_details_pb2
from grpc_status import rpc_status

from pfnn_locomotion.client import RemoteError
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc

try:
    from tests.server_fixtures import ROOT, running_server, serve_command, server_env, walk_request
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import ROOT, running_server, serve_command, server_env, walk_request  # noqa: F401

# A walk long enough to take seconds on the server (thousands of frames), for cancel and deadline tests.


def _set(path, value):
    def mutate(request):
        *head, last = path
        msg = request
        for part in head:
            msg = msg[part] if isinstance(part, int) else getattr(msg, part)
        if isinstance(value, list):
            field = getattr(msg, last)
            del field[:]
            field.extend(value)
        else:
            setattr(msg, last, value)

    return mutate


def _add_segment(**kw):
    def mutate(request):
        request.characters[0].segments.add(**kw)

    return mutate


def _terrain(terrain):
    def mutate(request):
        request.terrain.CopyFrom(terrain)

    return mutate


NAN = float("nan")
INVALID = [
    ("nan in the path", _set(("characters", 0, "path_xz_cm"), [0.0, 0.0, NAN, 100.0]), "characters[0].path_xz_cm"),
    ("odd path length", _set(("characters", 0, "path_xz_cm"), [0.0, 0.0, 100.0]), "characters[0].path_xz_cm"),
    ("one point", _set(("characters", 0, "path_xz_cm"), [0.0, 0.0]), "characters[0].path_xz_cm"),
    ("zero length", _set(("characters", 0, "path_xz_cm"), [5.0, 5.0, 5.0, 5.0]), "characters[0].path_xz_cm"),
    (
        "pose of wrong length",
        _set(("characters", 0, "joint_positions_cm"), [0.0] * 92),
        "characters[0].joint_positions_cm",
    ),
    (
        "inf in the pose",
        _set(("characters", 0, "joint_positions_cm"), [0.0] * 92 + [math.inf]),
        "characters[0].joint_positions_cm",
    ),
    (
        "segment past the path end",
        _add_segment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=5000.0),
        "characters[0].segments[0]",
    ),
    (
        "unspecified gait",
        _add_segment(gait=pb.GAIT_UNSPECIFIED, start_cm=0.0, end_cm=50.0),
        "characters[0].segments[0]",
    ),
    ("unknown gait value", _add_segment(gait=99, start_cm=0.0, end_cm=50.0), "characters[0].segments[0]"),
    (
        "speed scale out of range",
        _add_segment(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=50.0, speed_scale=7.0),
        "characters[0].segments[0]",
    ),
    ("unknown mode", _set(("characters", 0, "options", "mode"), 42), "characters[0].options.mode"),
    ("unknown constant route", _set(("constant_route",), 9), "constant_route"),
    ("bad output fps", _set(("characters", 0, "options", "output_fps"), 23), "characters[0].options.output_fps"),
    ("empty mesh", _terrain(pb.Terrain(mesh=pb.TriangleMesh())), "terrain.mesh"),
    (
        "mesh index out of range",
        _terrain(pb.Terrain(mesh=pb.TriangleMesh(vertices_cm=[0, 0, 0, 1, 0, 0, 0, 0, 1], indices=[0, 1, 3]))),
        "terrain.mesh.indices",
    ),
    (
        "heightfield of wrong size",
        _terrain(pb.Terrain(heightfield=pb.Heightfield(cell_size_cm=10.0, rows=3, cols=3, heights_cm=[0.0] * 8))),
        "terrain.heightfield.heights_cm",
    ),
]


def _overlapping(request):
    request.characters[0].segments.add(gait=pb.GAIT_WALK, start_cm=0.0, end_cm=100.0)
    request.characters[0].segments.add(gait=pb.GAIT_JOG, start_cm=50.0, end_cm=140.0)


INVALID.append(("overlapping segments", _overlapping, "characters[0].segments[1]"))


def _duplicate_ids(request):
    request.characters.add().CopyFrom(request.characters[0])


INVALID.append(("duplicate ids", _duplicate_ids, "characters[1].id"))


@pytest.mark.parametrize("mutate,field", [(m, f) for _, m, f in INVALID], ids=[n for n, _, _ in INVALID])
@pytest.mark.parametrize("rpc", ["Animate", "AnimateStream"])
def test_invalid_input_is_invalid_argument_naming_the_field(running_server, rpc, mutate, field):
    request = walk_request()
    mutate(request)
    with grpc.insecure_channel(running_server.target) as channel:
        stub = pb_grpc.LocomotionStub(channel)
        with pytest.raises(grpc.RpcError) as err:
            if rpc == "Animate":
                stub.Animate(request, timeout=30)
            else:
                list(stub.AnimateStream(request, timeout=30))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT, err.value.details()
    assert err.value.details().startswith(field), err.value.details()
    assert "Traceback" not in err.value.details()
    # Errors as data: the rich status names the same field in a google.rpc.BadRequest detail.
    status = rpc_status.from_call(err.value)
    bad = error_details_pb2.BadRequest()
    assert status is not None and status.details[0].Unpack(bad), err.value.details()
    violation = bad.field_violations[0]
    assert violation.field.startswith(field) and err.value.details() == f"{violation.field}: {violation.description}"
    assert RemoteError.of(err.value).field == violation.field
