"""Integration tests of the gRPC service against a real `pfnn-locomotion serve` process on loopback
(default options: no TLS, no token), with the real engine on the real weights."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import grpc
import pytest

from pfnn_locomotion.client import LocomotionClient, RemoteError
from pfnn_locomotion.proto import locomotion_pb2 as pb

try:
    from tests.server_fixtures import ROOT, running_server, serve_command, server_env, walk_request
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import ROOT, running_server, serve_command, server_env, walk_request  # noqa: F401

# A walk long enough to take seconds on the server (thousands of frames), for cancel and deadline tests.
LONG_WALK_CM = 12_000.0


@pytest.fixture(scope="module")
def client(running_server):
    with running_server.client() as c:
        yield c


@pytest.fixture(scope="module")
def engine():
    from pfnn_locomotion.codec import Locomotion

    return Locomotion()


def wait_for(predicate, timeout: float, what: str):
    give_up = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > give_up:
            raise AssertionError(f"not within {timeout} s: {what}")
        time.sleep(0.02)


def test_health_is_serving_for_the_server_and_the_locomotion_service(client):
    assert client.health("") == "SERVING"
    assert client.health("pfnn.locomotion.v1.Locomotion") == "SERVING"


def test_reflection_lists_the_locomotion_and_health_services(running_server):
    from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

    with grpc.insecure_channel(running_server.target) as channel:
        stub = reflection_pb2_grpc.ServerReflectionStub(channel)
        replies = list(
            stub.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=10)
        )
    names = {s.name for s in replies[0].list_services_response.service}
    assert {"pfnn.locomotion.v1.Locomotion", "grpc.health.v1.Health"} <= names


def test_get_skeleton_is_the_networks_31_joint_skeleton(client):
    from pfnn_locomotion.engine.skeleton import default_skeleton

    sk = default_skeleton()
    reply = client.skeleton(timeout=10)
    assert list(reply.joint_names) == list(sk.names)
    assert list(reply.parents) == [int(p) for p in sk.parents]
    assert len(reply.rest_translation_cm) == 31 * 3 and len(reply.rest_rotation) == 31 * 4
    assert max(abs(a - b) for a, b in zip(reply.rest_translation_cm, sk.rest_translation_cm.ravel())) < 1e-4


def test_server_info_reports_version_weights_modes_gaits_and_limits(client, engine):
    from pfnn_locomotion import __version__

    info = client.server_info(timeout=10)
    assert info.version == __version__
    assert info.weights_sha256 == engine.weights_sha256 and len(info.weights_sha256) == 64
    assert set(info.modes) == {pb.PHASE_MODE_CONSTANT, pb.PHASE_MODE_LINEAR, pb.PHASE_MODE_CUBIC}
    assert {g.gait for g in info.gaits} >= {pb.GAIT_WALK, pb.GAIT_JOG, pb.GAIT_CROUCH}
    assert all(g.natural_speed_cm_per_frame > 0 for g in info.gaits if g.gait != pb.GAIT_STAND)
    assert info.limits.max_characters > 0 and info.limits.max_concurrent_jobs > 0
    assert info.internal_fps == 60 and 24 in info.output_fps


def test_animate_over_the_wire_equals_the_in_process_engine_byte_for_byte(client, engine):
    request = walk_request(200.0, characters=2, mode=pb.PHASE_MODE_CUBIC)
    request.characters[1].options.output_fps = 30
    remote = client.animate(request, timeout=120)
    local = engine.animate(request)
    assert [c.id for c in remote.characters] == ["c0", "c1"]
    assert remote.characters[0].frame_count > 60
    for r, loc in zip(remote.characters, local.characters):
        assert r.SerializeToString(deterministic=True) == loc.SerializeToString(deterministic=True)
    assert remote.stats.character_frames == local.stats.character_frames > 0
    assert remote.stats.weights_sha256 == engine.weights_sha256


def test_stream_reports_progress_and_reassembles_to_the_unary_result(client):
    request = walk_request(600.0, characters=2)
    seen = []
    streamed = client.animate(request, progress=seen.append, timeout=120)
    unary = client.animate(request, timeout=120)
    for s, u in zip(streamed.characters, unary.characters):
        assert s.SerializeToString(deterministic=True) == u.SerializeToString(deterministic=True)
    assert streamed.stats.character_frames == unary.stats.character_frames
    assert seen, "no progress event"
    done = [p.frames_done for p in seen]
    assert done == sorted(done) and seen[-1].characters_total == 2


def test_stream_sends_frames_in_bounded_chunks_per_character(client):
    request = walk_request(600.0)
    events = list(client.animate_events(request, timeout=120))
    chunks = [e.chunk for e in events if e.HasField("chunk")]
    assert len(chunks) >= 2 and all(c.character_index == 0 for c in chunks)
    assert [c.first_frame for c in chunks] == sorted(c.first_frame for c in chunks)
    assert events[-1].HasField("done")


def heightfield(rows=8, cols=8, slope=0.05):
    return pb.Terrain(
        heightfield=pb.Heightfield(
            origin_x_cm=-400.0,
            origin_z_cm=-400.0,
            cell_size_cm=120.0,
            rows=rows,
            cols=cols,
            heights_cm=[slope * (-400.0 + 120.0 * r) for r in range(rows) for _ in range(cols)],
        )
    )


def test_put_terrain_is_content_addressed_and_used_by_reference(client):
    terrain = heightfield()
    ref = client.put_terrain(terrain, timeout=30)
    assert ref.terrain_id.startswith("sha256:") and len(ref.terrain_id) == 7 + 64
    assert ref.triangles == 2 * 7 * 7
    again = client.put_terrain(terrain, timeout=30)
    assert again.terrain_id == ref.terrain_id and again.already_cached
    by_ref = client.animate(walk_request(200.0, terrain=pb.Terrain(terrain_id=ref.terrain_id)), timeout=120)
    inline = client.animate(walk_request(200.0, terrain=terrain), timeout=120)
    assert by_ref.characters[0].SerializeToString(deterministic=True) == inline.characters[0].SerializeToString(
        deterministic=True
    )
    # the slope lifts the character: the root's height follows the ground
    assert by_ref.characters[0].root_position_cm[-2] > 5.0


def test_unknown_terrain_id_is_not_found_naming_the_field(client):
    with pytest.raises(RemoteError) as err:
        client.animate(walk_request(terrain=pb.Terrain(terrain_id="sha256:" + "0" * 64)), timeout=30)
    assert err.value.code == "NOT_FOUND" and "terrain.terrain_id" in err.value.details


def test_client_uploads_an_evicted_terrain_again(running_server, client):
    first = pb.Terrain(flat=pb.FlatTerrain(height_cm=3.0))
    ref = client.put_terrain(first, timeout=30)
    capacity = client.server_info(timeout=10).limits.max_cached_terrains
    with running_server.client() as other:  # another artist fills the cache
        for i in range(capacity):
            other.put_terrain(pb.Terrain(flat=pb.FlatTerrain(height_cm=100.0 + i)), timeout=30)
    with running_server.client(retries=0) as fresh, pytest.raises(RemoteError) as err:
        fresh.animate(walk_request(terrain=pb.Terrain(terrain_id=ref.terrain_id)), timeout=30)
    assert err.value.code == "NOT_FOUND"
    reply = client.animate(walk_request(terrain=pb.Terrain(terrain_id=ref.terrain_id)), timeout=120)
    assert abs(reply.characters[0].root_position_cm[1] - 3.0) < 0.5


def test_no_characters_is_invalid_argument(client):
    with pytest.raises(RemoteError) as err:
        client.animate(pb.AnimateRequest(), timeout=30)
    assert err.value.code == "INVALID_ARGUMENT" and err.value.details.startswith("characters")


def test_cancelling_a_stream_stops_its_generation(running_server, client):
    cancelled_before = running_server.metric("pfnn_cancelled_total")
    call = client.animate_events(walk_request(LONG_WALK_CM, characters=4), timeout=300)
    first = next(iter(call))
    assert first.HasField("progress") and first.progress.frames_total > 3000
    cancelled_at = time.monotonic()
    call.cancel()
    wait_for(
        lambda: running_server.metric("pfnn_cancelled_total") == cancelled_before + 1,
        5,
        "pfnn_cancelled_total counts the cancelled stream",
    )
    wait_for(lambda: running_server.metric("pfnn_jobs_running") == 0, 5, "the job slot is free again")
    assert time.monotonic() - cancelled_at < 3.0
    lines = [e for e in running_server.log_events("call") if e["method"] == "AnimateStream"]
    assert lines[-1]["code"] in ("CANCELLED", "DEADLINE_EXCEEDED")


def test_cancelling_a_unary_call_stops_its_generation(running_server, client):
    """What live updates do with the call in flight when the artist edits again: the unary call polled
    with `cancel` stops, the server's job too."""
    cancelled_before = running_server.metric("pfnn_cancelled_total")
    started = time.monotonic()
    with pytest.raises(RemoteError) as err:
        client.animate(
            walk_request(LONG_WALK_CM, characters=4), timeout=300, cancel=lambda: time.monotonic() > started + 0.5
        )
    assert err.value.code == "CANCELLED" and time.monotonic() - started < 3.0
    wait_for(
        lambda: running_server.metric("pfnn_cancelled_total") == cancelled_before + 1,
        5,
        "pfnn_cancelled_total counts the cancelled unary call",
    )
    wait_for(lambda: running_server.metric("pfnn_jobs_running") == 0, 5, "the job slot is free again")
    assert [e for e in running_server.log_events("call") if e["method"] == "Animate"][-1]["code"] == "CANCELLED"


def test_a_unary_call_with_cancel_never_asked_equals_the_plain_one(client):
    request = walk_request(300.0)
    assert client.animate(request, cancel=lambda: False).characters == client.animate(request).characters


def test_deadline_stops_the_generation(running_server, client):
    cancelled_before = running_server.metric("pfnn_cancelled_total")
    started = time.monotonic()
    with pytest.raises(RemoteError) as err:
        client.animate(walk_request(LONG_WALK_CM, characters=4), timeout=0.5)
    assert err.value.code == "DEADLINE_EXCEEDED"
    wait_for(lambda: running_server.metric("pfnn_jobs_running") == 0, 5, "the job stops after its deadline")
    assert time.monotonic() - started < 4.0
    assert running_server.metric("pfnn_cancelled_total") == cancelled_before + 1


def test_metrics_count_requests_errors_latency_and_character_frames(running_server, client):
    before = running_server.metric("pfnn_character_frames_total")
    ok = client.animate(walk_request(), timeout=60)
    with pytest.raises(RemoteError):
        client.animate(pb.AnimateRequest(), timeout=30)
    assert running_server.metric("pfnn_character_frames_total") - before == ok.stats.character_frames
    assert running_server.metric("pfnn_requests_total", method="Animate") >= 2
    assert running_server.metric("pfnn_errors_total", method="Animate", code="INVALID_ARGUMENT") >= 1
    assert running_server.metric("pfnn_request_seconds_count", method="Animate") >= 2
    assert "pfnn_queue_depth" in running_server.metrics()


def test_every_call_writes_one_structured_log_line(running_server, client):
    before = len(running_server.log_events("call"))
    client.skeleton(timeout=10)
    with pytest.raises(RemoteError):
        client.animate(pb.AnimateRequest(), timeout=30)
    wait_for(lambda: len(running_server.log_events("call")) == before + 2, 5, "two log lines")
    skeleton_line, error_line = running_server.log_events("call")[-2:]
    assert skeleton_line["method"] == "GetSkeleton" and skeleton_line["code"] == "OK" and skeleton_line["ms"] >= 0
    assert error_line["code"] == "INVALID_ARGUMENT" and error_line["details"].startswith("characters")


def test_concurrent_clients_all_get_their_own_result(running_server):
    requests = [walk_request(100.0 + 20 * i) for i in range(6)]
    results = [None] * len(requests)

    def work(i):
        with running_server.client() as c:
            results[i] = c.animate(requests[i], timeout=120)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(requests))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    lengths = [r.characters[0].path_distance_cm[-1] for r in results]
    assert lengths == sorted(lengths) and abs(lengths[-1] - 200.0) < 5.0


def test_client_retries_while_the_server_is_unavailable():
    client = LocomotionClient("127.0.0.1:1", retries=2, backoff_s=0.05)
    started = time.monotonic()
    with pytest.raises(RemoteError) as err:
        client.skeleton(timeout=1)
    assert err.value.code == "UNAVAILABLE"
    assert time.monotonic() - started >= 0.05 + 0.1  # two backoffs


def test_client_package_does_not_import_numpy():
    code = (
        "import sys, pfnn_locomotion.client as c; c.LocomotionClient; c.RemoteError;"
        "sys.exit('numpy' in sys.modules or 'onnxruntime' in sys.modules)"
    )
    assert subprocess.run([sys.executable, "-c", code], env=server_env(), timeout=60).returncode == 0


@pytest.mark.parametrize(
    "args,needs",
    [
        (["--host", "0.0.0.0"], "TLS"),
        (["--tls-cert", "cert.pem"], "--tls-key"),
        (["--max-concurrent", "0"], "--max-concurrent"),
    ],
)
def test_serve_refuses_unsafe_or_broken_options_before_listening(args, needs):
    proc = subprocess.run(
        [*serve_command(), "--port", "0", *args],
        env=server_env(),
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert needs in proc.stderr and "listening" not in proc.stderr


def test_the_warm_up_fits_the_servers_limits(weights_dir):
    """The full warm-up (five characters, every kernel) fits `FULL_FRAMES`; a server allowing less warms up with
    one short walker, which fits the smallest limits the tests start servers with (120 frames, 2 characters)."""
    from pfnn_locomotion.codec import Locomotion
    from pfnn_locomotion.engine.specs import Limits
    from pfnn_locomotion.server.warmup import FULL_FRAMES, FULL_MODES, warmup_request

    full = Locomotion(weights=weights_dir, limits=Limits(max_frames=FULL_FRAMES)).animate(warmup_request(Limits()))
    assert len(full.characters) == len(FULL_MODES)
    assert all(c.frame_count <= FULL_FRAMES for c in full.characters)
    small_limits = Limits(max_frames=120, max_characters=2)
    small = warmup_request(small_limits)
    assert len(small.characters) == 1
    assert Locomotion(weights=weights_dir, limits=small_limits).animate(small).characters[0].frame_count <= 120
