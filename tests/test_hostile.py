"""Issue 13's attacks against a real, token-protected server process on loopback (the attacks themselves are
`benchmarks/bench_hostile.py`'s): one test per finding, each asserting the status, the time to answer, the
server's RSS (from /proc) before and after, and that it is still SERVING and answers a normal call."""

from __future__ import annotations

import subprocess

import grpc
import pytest
from benchmarks import bench_hostile as hostile

from tests.server_fixtures import ROOT, serve_command, server_env, walk_request


@pytest.fixture(scope="module")
def server():
    proc, _ = hostile.start_server(cgroup=False)  # the budget is set as a 2 GiB container's default
    yield proc
    proc.stop()


def survived(row: hostile.Row) -> None:
    assert row.survived, f"{row.attack}: the server did not survive"


def details_of(server, request) -> str:
    _, stub, md = hostile.stub(server)
    with pytest.raises(grpc.RpcError) as err:
        stub.Animate(request, timeout=60, metadata=md)
    return f"{err.value.code().name}: {err.value.details()}"


def test_finding2_unauthenticated_bodies_are_refused_before_they_are_buffered(server):
    row = hostile.unauthenticated_bodies(server)  # 6 x 250 MiB at once
    assert row.code == "UNAUTHENTICATED", row
    # Before: each body was received whole (1.6 GB peak for six) and six OOM-killed a 2 GiB server.
    assert row.peak_rss_mb - row.rss_before_mb < 100, row
    assert row.rss_after_mb - row.rss_before_mb < 100, row
    survived(row)


def test_finding2_an_authenticated_body_past_the_receive_limit_is_refused_from_its_length_prefix(server):
    row = hostile.oversized_request(server)  # 250 MiB, over --max-request-mb (8)
    assert row.code == "RESOURCE_EXHAUSTED" and row.seconds < 5, row
    assert row.peak_rss_mb - row.rss_before_mb < 100, row
    survived(row)


def test_finding9_auth_failures_are_logged_with_the_client_address(server):
    _, stub, _ = hostile.stub(server, token="wrong")
    with pytest.raises(grpc.RpcError) as err:
        stub.GetSkeleton(hostile.pb.GetSkeletonRequest(), timeout=10, metadata=[("authorization", "Bearer wrong")])
    assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED
    refused = [e for e in server.log_events("call") if e.get("code") == "UNAUTHENTICATED"]
    assert refused and all(e.get("peer", "").startswith("ipv4:127.0.0.1:") for e in refused), refused[-3:]
    assert any(e.get("token") == "wrong" for e in refused)


def test_finding9_metrics_off_loopback_needs_insecure():
    proc = subprocess.run(
        [*serve_command(), "--port", "0", "--metrics-port", "0", "--metrics-host", "0.0.0.0"],
        env=server_env(),
        cwd=str(ROOT),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "--insecure" in proc.stderr and "listening" not in proc.stderr


def test_finding1_a_42kb_mesh_of_huge_triangles_is_answered_quickly(server):
    row = hostile.huge_triangles(server)
    assert row.code == "OK" and row.seconds < 5, row  # before: 8.8 s and 2.1 GB to index it
    assert row.peak_rss_mb - row.rss_before_mb < 200, row
    survived(row)


def test_finding3_a_mesh_of_duplicate_vertices_is_bounded(server):
    row = hostile.duplicate_vertices(server)  # 12 MB: 1M copies of one vertex
    assert row.code == "OK" and row.seconds < 10, row
    assert row.peak_rss_mb - row.rss_before_mb < 400, row
    survived(row)


def test_finding6_a_terrain_larger_than_the_whole_cache_is_refused(server):
    row = hostile.cache_bytes(server)
    assert row.code == "RESOURCE_EXHAUSTED" and "terrain cache" in row.note, row
    survived(row)


def test_finding4_a_request_over_the_memory_budget_is_refused_at_once(server):
    row = hostile.over_budget(server)  # 96 characters x ~2,781 frames: > 2 GiB, OOM-killed before
    assert row.code == "RESOURCE_EXHAUSTED" and row.seconds < 2, row
    assert row.peak_rss_mb - row.rss_before_mb < 50, row
    survived(row)
    message = details_of(server, walk_request(4800.0, characters=96))
    assert "memory budget" in message and "fewer characters" in message, message


def test_finding4_a_unary_response_over_the_message_limit_is_refused_before_the_work(server):
    row = hostile.response_over_limit(server)  # ~18 MB of frames, limit 16 MiB; before: refused after 16 s
    assert row.code == "RESOURCE_EXHAUSTED" and row.seconds < 1, row
    survived(row)
    message = details_of(server, walk_request(4000.0, characters=8))
    assert "AnimateStream" in message, message
    with server.client(retries=0) as client:  # the stream has no whole-message limit
        reply = client.animate(walk_request(4000.0, characters=8), progress=lambda p: None, timeout=120)
    assert len(reply.characters) == 8


def test_finding5_streams_nobody_reads_do_not_hold_the_job_slots(server):
    before = server.metric("pfnn_stream_write_timeouts_total")
    row = hostile.never_read_streams(server)  # as many never-read streams as slots, then a normal call
    assert row.code == "OK" and row.seconds < 20, row  # before: the normal call hit its 20 s deadline
    assert server.metric("pfnn_stream_write_timeouts_total") - before == 2, row.note
    assert server.log_events("stream_write_timeout")
    survived(row)


def test_finding3_sigterm_ends_the_process_within_drain_seconds_plus_2(server):
    row = hostile.sigterm_during_mesh(cgroup=False)  # its own server; --drain-seconds 2
    assert row.survived and row.seconds <= 4.0, row  # before: 40.6 s, and over 150 s for a big mesh
    assert row.code == "UNAVAILABLE rc=0", row  # the work past the grace is cancelled and answered UNAVAILABLE
