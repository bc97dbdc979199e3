"""Constant mode's two routes through the network (`engine/routes.py`): the control points at a bin's phase are
the cubic model there, to the bit; a request's route is chosen by its own constant-mode characters (never by what
shares its batch), explicit when asked, and carried by a crowd's shards so they keep the whole request's bytes."""

from __future__ import annotations

import numpy as np
import pytest

from pfnn_locomotion.client.crowd import plan_shards
from pfnn_locomotion.codec.request import decode_request
from pfnn_locomotion.engine import layout, network, routes
from pfnn_locomotion.engine import weights as weights_mod
from pfnn_locomotion.engine.errors import RequestError
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character


def crowd(n: int, modes=("constant",), length_cm: float = 120.0) -> pb.AnimateRequest:
    """`n` characters on parallel straight walks 2 m apart (they never meet: avoidance leaves them alone),
    modes in turn from `modes`."""
    chars = [
        character([[200.0 * i, 0.0], [200.0 * i, length_cm]], id=f"c{i}", mode=modes[i % len(modes)]) for i in range(n)
    ]
    return pb.AnimateRequest(characters=chars)


@pytest.fixture(scope="module")
def rows(pfnn_weights):
    rng = np.random.default_rng(5)
    w = pfnn_weights
    x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((24, layout.X_DIM))).astype(np.float32)
    return x, rng.uniform(-7.0, 7.0, len(x))


def test_the_control_points_route_is_the_cubic_model_at_each_rows_bin(weights_dir, rows):
    x, phase = rows
    net = network.shared_network(weights_dir)
    at_bins = network.phase_bin(phase, weights_mod.N_BINS) * (2 * np.pi / weights_mod.N_BINS)
    for n in (1, 5, 24):  # the one-thread session and the wide one
        got = net.evaluate(x[:n], phase[:n], routes.CONSTANT_CONTROL)
        np.testing.assert_array_equal(got, net.evaluate(x[:n], at_bins[:n], "cubic"))
    # and it is constant mode: within the int8 rounding of the bins' own models
    ref = network.shared_network(weights_dir, precision="fp32").evaluate(x, phase, "constant")
    cp = np.abs(net.evaluate(x, phase, routes.CONSTANT_CONTROL) - ref)[:, layout.Y_JOINT_POS]
    bins = np.abs(net.evaluate(x, phase, "constant") - ref)[:, layout.Y_JOINT_POS]
    assert cp.mean() < 3 * bins.mean() and cp.max() < 5.0


def test_route_for_counts_the_whole_requests_constant_characters():
    n = routes.CONTROL_POINTS_CHARACTERS
    assert routes.route_for("auto", n - 1) == "bins"
    assert routes.route_for("auto", n) == "control_points"
    assert routes.route_for("bins", 500) == "bins"
    assert routes.route_for("control_points", 1) == "control_points"
    assert routes.network_key("constant", "control_points") == routes.CONSTANT_CONTROL
    assert routes.network_key("linear", "control_points") == "linear"  # the route is constant mode's alone


def test_a_request_takes_its_route_from_its_own_characters(engine):
    e = engine.engine
    n = routes.CONTROL_POINTS_CHARACTERS

    def route(req):
        return e.constant_route(decode_request(req, e.limits))

    assert route(crowd(n)) == "control_points"
    assert route(crowd(n - 1)) == "bins"
    assert route(crowd(2 * (n - 1), modes=("constant", "cubic"))) == "bins"  # only constant-mode ones count
    pinned = crowd(1)
    pinned.constant_route = pb.CONSTANT_ROUTE_CONTROL_POINTS
    assert route(pinned) == "control_points"
    pinned = crowd(n)
    pinned.constant_route = pb.CONSTANT_ROUTE_BINS
    assert route(pinned) == "bins"


def test_an_unknown_route_is_refused_by_name(engine):
    req = crowd(1)
    req.constant_route = 7  # type: ignore[assignment]  # an enum value this server does not know
    with pytest.raises(RequestError) as err:
        engine.animate(req)
    assert err.value.field == "constant_route" and "CONSTANT_ROUTE_AUTO" in str(err.value)


def test_a_crowds_shards_keep_the_whole_requests_route_and_bytes(engine):
    whole = crowd(routes.CONTROL_POINTS_CHARACTERS + 1)
    shards = plan_shards(whole, 3)
    assert len(shards) == 3 and all(len(s.indices) < routes.CONTROL_POINTS_CHARACTERS for s in shards)
    assert {s.request.constant_route for s in shards} == {pb.CONSTANT_ROUTE_CONTROL_POINTS}
    assert {s.request.constant_route for s in plan_shards(crowd(3), 3)} == {pb.CONSTANT_ROUTE_BINS}
    full = engine.animate(whole).characters
    shard = shards[0]
    got = engine.animate(shard.request).characters
    assert [c.SerializeToString(deterministic=True) for c in got] == [
        full[i].SerializeToString(deterministic=True) for i in shard.indices
    ]
    # without the route, the shard alone would take the bins: other bits (the route really ran)
    bins = pb.AnimateRequest()
    bins.CopyFrom(shard.request)
    bins.constant_route = pb.CONSTANT_ROUTE_BINS
    assert engine.animate(bins).characters[0].joint_positions_cm != got[0].joint_positions_cm
