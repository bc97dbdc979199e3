"""Bad directing input (issue 15): facing, targets, end facing, turn threshold and jump height are refused
with INVALID_ARGUMENT naming the field, in-process and through a real server."""

from __future__ import annotations

import grpc
import pytest

from pfnn_locomotion.engine.errors import RequestError
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc
from pfnn_locomotion.scenes import character

try:
    from tests.server_fixtures import running_server
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import running_server  # noqa: F401

NAN = float("nan")
SEG = "characters[0].segments[0]"


def _request(seg: dict | None = None, **fields) -> pb.AnimateRequest:
    segment = {"gait": "walk", "start_cm": 0.0, "end_cm": 300.0, **(seg or {})}
    ch = character([[0, 0], [0, 300]], [segment])
    for k, v in fields.items():
        target = ch
        *path, last = k.split(".")
        for p in path:
            target = getattr(target, p)
        setattr(target, last, v)
    return pb.AnimateRequest(characters=[ch])


def _cases():
    rows = [
        ("unknown facing", _request({"facing": 42}), f"{SEG}.facing"),
        ("target without a target", _request({"facing": pb.FACING_TARGET}), f"{SEG}.facing_target"),
        (
            "NaN target",
            _request({"facing": pb.FACING_TARGET, "facing_target": pb.GroundPoint(x_cm=NAN, z_cm=0)}),
            f"{SEG}.facing_target.x_cm",
        ),
        ("NaN fixed yaw", _request({"facing": pb.FACING_FIXED, "facing_yaw_rad": NAN}), f"{SEG}.facing_yaw_rad"),
        ("yaw without FIXED", _request({"facing_yaw_rad": 1.0}), f"{SEG}.facing_yaw_rad"),
        ("jog backwards", _request({"gait": "jog", "facing": pb.FACING_BACKWARD}), f"{SEG}.facing"),
        ("jump height on a walk", _request({"jump_height_cm": 30.0}), f"{SEG}.jump_height_cm"),
        ("jump height too high", _request({"gait": "jump", "jump_height_cm": 500.0}), f"{SEG}.jump_height_cm"),
        ("turn threshold", _request(**{"options.turn_in_place_deg": 200.0}), "characters[0].options.turn_in_place_deg"),
        ("NaN end yaw", _request(**{"end_facing.yaw_rad": NAN}), "characters[0].end_facing.yaw_rad"),
        ("NaN end target", _request(**{"end_facing.target.z_cm": NAN}), "characters[0].end_facing.target.z_cm"),
    ]
    stand = _request()
    stand.characters[0].segments.add(gait=pb.GAIT_STAND, start_cm=300, end_cm=300, facing=pb.FACING_BACKWARD)
    rows.append(("facing on a stand", stand, "characters[0].segments[1].facing"))
    empty_end = _request()
    empty_end.characters[0].end_facing.SetInParent()
    rows.append(("empty end facing", empty_end, "characters[0].end_facing"))
    return [pytest.param(r, f, id=n) for n, r, f in rows]


@pytest.mark.parametrize("request_msg,field", _cases())
def test_bad_directing_input_in_process(engine, request_msg, field):
    with pytest.raises(RequestError) as err:
        engine.animate(request_msg)
    assert err.value.field == field
    assert str(err.value).startswith(field + ": ")


@pytest.mark.parametrize("request_msg,field", _cases())
def test_bad_directing_input_over_grpc(running_server, request_msg, field):
    with grpc.insecure_channel(running_server.target) as channel, pytest.raises(grpc.RpcError) as err:
        pb_grpc.LocomotionStub(channel).Animate(request_msg, timeout=30)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT, err.value.details()
    assert err.value.details().startswith(field + ": "), err.value.details()


# Jogging sideways: the network reaches about 85% of its forward speed there; the result says so.
_JOG_STRAFE = {"gait": "jog", "facing": pb.FACING_FIXED, "facing_yaw_rad": 1.5708}
_WARNS = ("GAIT_JOG with FACING_FIXED", "85%", "use GAIT_WALK for strafing")


def _check_jog_warning(res: pb.CharacterResult) -> None:
    for warnings in (res.warnings, res.quality.warnings):
        hits = [w for w in warnings if w.startswith(f"{SEG}: ")]
        assert len(hits) == 1 and all(s in hits[0] for s in _WARNS), list(warnings)


def test_jog_strafe_warns_in_process(engine):
    _check_jog_warning(engine.animate(_request(_JOG_STRAFE)).characters[0])
    # A walk strafes well, and a jog facing along the path (a fixed yaw on it) is a plain jog: no warning.
    for seg in ({**_JOG_STRAFE, "gait": "walk"}, {**_JOG_STRAFE, "facing_yaw_rad": 0.1}):
        res = engine.animate(_request(seg)).characters[0]
        assert not [w for w in res.warnings if "FACING" in w], list(res.warnings)


def test_jog_strafe_warns_over_grpc(running_server):
    with grpc.insecure_channel(running_server.target) as channel:
        res = pb_grpc.LocomotionStub(channel).Animate(_request(_JOG_STRAFE), timeout=60)
    _check_jog_warning(res.characters[0])
