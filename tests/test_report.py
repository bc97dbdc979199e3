"""Issue 16's service side: the quality report per character (equal to benchmarks/quality.py's numbers), the
plan estimate (PlanAnimate: frame counts within the stated tolerance, arrival ranges), the demo mesh
(GetDemoMesh), in-process and over gRPC, and the CLI's report."""

from __future__ import annotations

import sys
from pathlib import Path

import grpc
import pytest
from google.protobuf import json_format

from pfnn_locomotion.client import RemoteError
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from quality_metrics import evaluate  # noqa: E402
from tests.server_fixtures import running_server  # noqa: E402,F401  (the session fixture)

SCENES = ROOT / "benchmarks" / "scenes"


def scene(name: str) -> pb.AnimateRequest:
    return json_format.Parse((SCENES / f"{name}.json").read_text(), pb.AnimateRequest())


@pytest.mark.parametrize("name", ["straight_walk", "arrival", "slope_10"])
def test_the_report_numbers_equal_the_quality_tables(engine, name):
    request = scene(name)
    response = engine.animate(request)
    row = evaluate(name, request, response, True)
    q = response.characters[0].quality
    assert q.verdict
    assert q.path_deviation_mean_cm == pytest.approx(row["path_dev_mean_cm"], abs=1e-3)
    assert q.path_deviation_max_cm == pytest.approx(row["path_dev_max_cm"], abs=1e-3)
    assert q.skate_heel_cm == pytest.approx(row["foot_skate_cm"], abs=1e-4)
    assert q.skate_toe_cm == pytest.approx(row["foot_skate_toe_cm"], abs=1e-4)
    assert q.penetration_max_cm == pytest.approx(row["penetration_cm"], abs=1e-4)
    if row["arrival_error_frames"] is None:
        assert not q.arrivals
    else:
        assert max(a.error_frames for a in q.arrivals) == pytest.approx(row["arrival_error_frames"], abs=1e-3)


def test_facing_is_reported_only_where_a_segment_asks_for_one(engine):
    plain = engine.animate(pb.AnimateRequest(characters=[character([[0, 0], [0, 400]])]))
    assert not plain.characters[0].quality.HasField("facing_error_mean_deg")
    strafe = character(
        [[0, 0], [0, 500]], [{"gait": "walk", "start_cm": 0, "end_cm": 500, "facing": 2, "facing_yaw_rad": 1.5707963}]
    )
    q = engine.animate(pb.AnimateRequest(characters=[strafe])).characters[0].quality
    assert q.HasField("facing_error_mean_deg") and q.facing_error_mean_deg < 15.0


@pytest.mark.parametrize("name", ["straight_walk", "arrival", "jump", "gait_sequence"])
def test_the_plan_estimate_matches_the_result_within_its_stated_tolerance(engine, name):
    request = scene(name)
    plan = engine.plan(request).characters[0]
    result = engine.animate(request).characters[0]
    assert abs(result.frame_count - plan.frame_count) <= plan.frame_tolerance
    if name == "straight_walk":
        assert plan.frame_tolerance <= 2
    for seg, want in zip(plan.segments, request.characters[0].segments):
        if want.arrival_frame:
            assert seg.earliest_end_frame <= want.arrival_frame <= seg.latest_end_frame
            assert seg.end_frame == pytest.approx(want.arrival_frame, abs=1.0)


def test_an_impossible_arrival_in_the_plan_names_the_field_and_the_reachable_range(engine):
    request = scene("arrival")
    plan = engine.plan(request).characters[0]
    request.characters[0].segments[0].arrival_frame = int(plan.segments[0].earliest_end_frame) - 100
    from pfnn_locomotion.engine.errors import RequestError

    with pytest.raises(RequestError) as err:
        engine.plan(request)
    assert err.value.field == "characters[0].segments[0].arrival_frame"
    assert f"between frames {plan.segments[0].earliest_end_frame:.0f} and" in str(err.value)


def test_plan_and_demo_mesh_over_grpc_and_the_report_in_the_stream(running_server):
    with running_server.client() as client:
        request = scene("straight_walk")
        plan = client.plan(request)
        assert plan.characters[0].frame_count > 100 and plan.characters[0].fps == 60
        mesh = client.demo_mesh()
        v = len(mesh.vertices_cm) // 3
        assert v > 1000 and len(mesh.joint_indices) == 4 * v and len(mesh.joint_weights) == 4 * v
        assert max(mesh.triangles) < v and max(mesh.joint_indices) < 31
        sums = [sum(mesh.joint_weights[4 * i : 4 * i + 4]) for i in range(0, v, 97)]
        assert all(abs(s - 1.0) < 1e-4 for s in sums)
        streamed = client.animate(request, progress=lambda p: None).characters[0]
        unary = client.animate(request).characters[0]
        assert streamed.quality == unary.quality and unary.quality.verdict
        bad = scene("arrival")
        bad.characters[0].segments[0].arrival_frame = 5
        with pytest.raises(RemoteError) as err:
            client.plan(bad)
        assert err.value.code == grpc.StatusCode.INVALID_ARGUMENT.name
        assert err.value.field == "characters[0].segments[0].arrival_frame"


def test_the_cli_prints_each_characters_report(tmp_path, weights_dir):
    from tests.test_cli import cli

    req = tmp_path / "walk.json"
    req.write_text(json_format.MessageToJson(pb.AnimateRequest(characters=[character([[0, 0], [0, 300]])])))
    r = cli("animate", str(req), "--out", str(tmp_path / "walk.bvh"))
    assert r.returncode == 0, r.stderr
    assert "Good: on the path" in r.stdout or "Check: " in r.stdout
    assert "path deviation" in r.stdout and "foot skate heel" in r.stdout


def test_the_reports_penetration_is_metrics_penetration_exactly():
    """report._penetration (foot joints only, one terrain query) gives metrics.penetration's number bit for bit."""
    import numpy as np

    from pfnn_locomotion.engine import metrics, report
    from pfnn_locomotion.engine.geometry.terrain import HeightfieldTerrain

    rng = np.random.default_rng(3)
    terrain = HeightfieldTerrain(-500.0, -500.0, 25.0, rng.normal(0, 6, (41, 41)))
    for scale in (1.0, 0.8, 1.37):
        joints = rng.normal(0, 150, (300, 11, 3))
        joints[..., 1] = rng.uniform(-10, 20, (300, 11))

        def heights(xz, scale=scale):
            return terrain.heights(xz * scale) / scale

        want = metrics.penetration(joints / scale, heights)["max_cm"] * scale
        assert report._penetration(joints, terrain, scale) == want
