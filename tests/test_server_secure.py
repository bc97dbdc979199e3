"""A real server with TLS (a self-signed certificate made here with the openssl CLI), a bearer token and
tight limits: authentication, TLS, limits, the job queue, and the SIGTERM drain (last: it stops the server)."""

from __future__ import annotations

import subprocess
import threading
import time

import grpc
import pytest

from pfnn_locomotion.client import RemoteError
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.proto import locomotion_pb2_grpc as pb_grpc

try:
    from tests.server_fixtures import ServerProcess, walk_request
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import ServerProcess, walk_request

TOKEN = "s3cret-token-for-tests"
MAX_FRAMES = 4000
SLOW_WALK_CM = 4000.0  # ~2000+ frames per character: a job that lasts long enough to overlap others


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("tls")
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-keyout",
            str(d / "server.key"),
            "-out",
            str(d / "server.crt"),
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=DNS:localhost,IP:127.0.0.1",
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    (d / "token").write_text(TOKEN + "\n")
    return d


@pytest.fixture(scope="module")
def server(certs):
    with ServerProcess(
        "--tls-cert",
        str(certs / "server.crt"),
        "--tls-key",
        str(certs / "server.key"),
        "--token-file",
        str(certs / "token"),
        "--max-concurrent",
        "1",
        "--max-queue",
        "1",
        "--max-characters",
        "2",
        "--max-frames",
        str(MAX_FRAMES),
        "--max-mesh-triangles",
        "100",
        "--max-message-mb",
        "1",
        "--cached-terrains",
        "2",
        "--drain-seconds",
        "60",
        "--health-port",
        "0",
        token=TOKEN,
        tls_ca=str(certs / "server.crt"),
    ) as proc:
        yield proc


def secure_stub(server, certs):
    creds = grpc.ssl_channel_credentials(root_certificates=(certs / "server.crt").read_bytes())
    channel = grpc.secure_channel(server.target, creds, [("grpc.ssl_target_name_override", "localhost")])
    return channel, pb_grpc.LocomotionStub(channel)


def test_tls_and_token_serve_every_rpc(server):
    with server.client() as client:
        assert client.health() == "SERVING"
        assert len(client.skeleton(timeout=10).joint_names) == 31
        assert client.server_info(timeout=10).limits.max_characters == 2
        ref = client.put_terrain(pb.Terrain(flat=pb.FlatTerrain(height_cm=2.0)), timeout=10)
        reply = client.animate(walk_request(terrain=pb.Terrain(terrain_id=ref.terrain_id)), timeout=60)
        assert reply.characters[0].frame_count > 0
        streamed = client.animate(walk_request(), progress=lambda p: None, timeout=60)
        assert streamed.characters[0].frame_count > 0


CALLS = {
    "GetSkeleton": lambda stub, md: stub.GetSkeleton(pb.GetSkeletonRequest(), timeout=10, metadata=md),
    "GetServerInfo": lambda stub, md: stub.GetServerInfo(pb.GetServerInfoRequest(), timeout=10, metadata=md),
    "PutTerrain": lambda stub, md: stub.PutTerrain(iter([pb.TerrainChunk(data=b"")]), timeout=10, metadata=md),
    "Animate": lambda stub, md: stub.Animate(walk_request(), timeout=10, metadata=md),
    "AnimateStream": lambda stub, md: list(stub.AnimateStream(walk_request(), timeout=10, metadata=md)),
}


@pytest.mark.parametrize(
    "metadata",
    [(), (("authorization", "Bearer wrong"),), (("authorization", TOKEN),)],
    ids=["missing", "wrong", "not-bearer"],
)
@pytest.mark.parametrize("rpc", sorted(CALLS))
def test_missing_or_wrong_token_is_unauthenticated(server, certs, rpc, metadata):
    channel, stub = secure_stub(server, certs)
    with channel, pytest.raises(grpc.RpcError) as err:
        CALLS[rpc](stub, metadata)
    assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED


def test_health_needs_no_token(server):
    with server.client(token="") as client:
        assert client.health() == "SERVING"


def test_the_health_only_port_answers_plaintext_and_serves_nothing_else(server):
    from pfnn_locomotion.client import LocomotionClient

    with LocomotionClient(f"127.0.0.1:{server.health_port}", retries=0) as probe:
        assert probe.health() == "SERVING"
        with pytest.raises(RemoteError) as err:
            probe.skeleton(timeout=5)
    assert err.value.code == "UNIMPLEMENTED"


def test_plaintext_client_cannot_reach_the_tls_server(server):
    with server.client(tls=None, retries=0) as client, pytest.raises(RemoteError) as err:
        client.skeleton(timeout=3)
    assert err.value.code == "UNAVAILABLE"


def test_a_certificate_the_client_does_not_trust_is_refused(server):
    with server.client(tls=True, retries=0) as client, pytest.raises(RemoteError) as err:
        client.skeleton(timeout=3)
    assert err.value.code == "UNAVAILABLE"


def test_too_many_characters_is_resource_exhausted_naming_the_field(server):
    with server.client() as client, pytest.raises(RemoteError) as err:
        client.animate(walk_request(characters=3), timeout=30)
    assert err.value.code == "RESOURCE_EXHAUSTED" and err.value.details.startswith("characters")
    assert "limit of 2" in err.value.details


def test_too_many_frames_is_refused_naming_the_character(server):
    with server.client() as client, pytest.raises(RemoteError) as err:
        client.animate(walk_request(length_cm=200_000.0), timeout=30)
    assert err.value.code in ("RESOURCE_EXHAUSTED", "INVALID_ARGUMENT")
    assert err.value.details.startswith("characters[0]") and str(MAX_FRAMES) in err.value.details


def _mesh(triangles):
    vertices, indices = [], []
    for t in range(triangles):
        vertices += [float(t), 0.0, 0.0, t + 1.0, 0.0, 0.0, float(t), 0.0, 1.0]
        indices += [3 * t, 3 * t + 1, 3 * t + 2]
    return pb.Terrain(mesh=pb.TriangleMesh(vertices_cm=vertices, indices=indices))


@pytest.mark.parametrize("rpc", ["Animate", "PutTerrain"])
def test_too_many_mesh_triangles_is_resource_exhausted(server, rpc):
    with server.client() as client, pytest.raises(RemoteError) as err:
        if rpc == "Animate":
            client.animate(walk_request(terrain=_mesh(101)), timeout=30)
        else:
            client.put_terrain(_mesh(101), timeout=30)
    assert err.value.code == "RESOURCE_EXHAUSTED" and err.value.details.startswith("terrain.mesh")
    assert "101 triangles" in err.value.details


def test_a_message_over_the_size_limit_is_resource_exhausted(server):
    request = walk_request()
    request.characters[0].id = "x" * (1 << 20)
    with server.client() as client, pytest.raises(RemoteError) as err:
        client.animate(request, timeout=30)
    assert err.value.code == "RESOURCE_EXHAUSTED"


def test_past_the_queue_calls_are_refused_with_a_retry_hint(server, certs):
    """One job runs and one waits (--max-concurrent 1 --max-queue 1): the third call is refused at once."""
    channel, stub = secure_stub(server, certs)
    md = (("authorization", f"Bearer {TOKEN}"),)
    rejected_before = server.metric("pfnn_rejected_total")
    with channel:
        running = stub.AnimateStream(walk_request(SLOW_WALK_CM, characters=2), timeout=120, metadata=md)
        next(iter(running))  # it holds the slot
        queued = stub.AnimateStream(walk_request(SLOW_WALK_CM), timeout=120, metadata=md)
        deadline = time.monotonic() + 10
        while server.metric("pfnn_queue_depth") < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert server.metric("pfnn_queue_depth") == 1
        started = time.monotonic()
        with pytest.raises(grpc.RpcError) as err:
            stub.Animate(walk_request(), timeout=30, metadata=md)
        assert time.monotonic() - started < 1.0
        running.cancel()
        queued.cancel()
    assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
    assert "retry in" in err.value.details()
    hint = dict(err.value.trailing_metadata())["retry-after-ms"]
    assert int(hint) >= 100
    assert server.metric("pfnn_rejected_total") == rejected_before + 1


def test_the_client_waits_out_a_busy_server_using_the_retry_hint(server):
    """Both the slot and the queue are taken; the client's call is refused, waits the hinted time, retries."""
    rejected_before = server.metric("pfnn_rejected_total")
    with server.client() as busy, server.client() as patient:
        blockers = [
            threading.Thread(target=lambda: busy.animate(walk_request(1500.0), progress=lambda p: None, timeout=120))
            for _ in range(2)
        ]
        for b in blockers:
            b.start()
        deadline = time.monotonic() + 10
        while server.metric("pfnn_queue_depth") < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        reply = patient.animate(walk_request(), timeout=120)
        for b in blockers:
            b.join(120)
    assert reply.characters[0].frame_count > 0
    assert server.metric("pfnn_rejected_total") > rejected_before


def test_sigterm_drains_the_call_in_flight_then_exits_0(server):
    """Runs last in this module: the server stops."""
    outcome = {}

    def in_flight():
        with server.client(retries=0) as client:
            try:
                outcome["reply"] = client.animate(
                    walk_request(SLOW_WALK_CM, characters=2), progress=lambda p: None, timeout=120
                )  # streamed: the reply is over --max-message-mb
            except RemoteError as exc:
                outcome["error"] = exc

    worker = threading.Thread(target=in_flight)
    worker.start()
    deadline = time.monotonic() + 20
    while server.metric("pfnn_jobs_running") < 1:
        assert time.monotonic() < deadline, "the job never started"
        time.sleep(0.02)
    server.proc.send_signal(15)
    deadline = time.monotonic() + 10
    while not server.log_events("draining"):
        assert time.monotonic() < deadline, "no draining log line"
        time.sleep(0.02)
    time.sleep(0.3)  # the log line comes just before the server stops accepting calls
    with server.client(retries=0) as late, pytest.raises(RemoteError) as err:
        late.skeleton(timeout=5)
    assert err.value.code == "UNAVAILABLE"
    worker.join(120)
    assert "error" not in outcome, outcome.get("error")
    assert outcome["reply"].characters[1].frame_count > 1000
    assert server.proc.wait(60) == 0
