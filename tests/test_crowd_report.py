"""The DCC crowd's shared core (client/crowd_report.py): one request from per-character requests, the
avoidance report against a brute-force reference, and a server error with the character named."""

from __future__ import annotations

import random

import numpy as np
import pytest

from pfnn_locomotion.client import crowd_report, request_build
from pfnn_locomotion.client.remote import RemoteError
from pfnn_locomotion.proto import locomotion_pb2 as pb


def one(name, path, terrain=None):
    req = request_build.build_animate_request(pb, path, character_id=name, output_fps=24)
    if terrain is not None:
        req.terrain.CopyFrom(terrain)
    return req


def test_combine_keeps_order_priorities_radii_and_the_first_terrain():
    flat = pb.Terrain(terrain_id="sha256:ab")
    reqs = [one("A", [0, 0, 100, 0], flat), one("B", [0, 0, 0, 100]), one("C", [50, 50, 0, 0])]
    out = crowd_report.combine_requests(
        pb, reqs, avoidance=True, corridor_cm=40.0, priorities=[0, 2, 1], radii=[0, 45, 0]
    )
    assert [c.id for c in out.characters] == ["A", "B", "C"]
    assert [c.avoid_priority for c in out.characters] == [0, 2, 1]
    assert [c.avoid_radius_cm for c in out.characters] == [0.0, 45.0, 0.0]
    assert out.avoidance.enabled and out.avoidance.avoid_corridor_cm == 40.0
    assert out.terrain == flat and out.characters[1].path_xz_cm == reqs[1].characters[0].path_xz_cm
    off = crowd_report.combine_requests(pb, reqs[:2], avoidance=False)
    assert off.avoidance.HasField("enabled") and not off.avoidance.enabled
    with pytest.raises(ValueError, match="two characters are called 'A'"):
        crowd_report.combine_requests(pb, [reqs[0], one("A", [0, 0, 1, 1])])


def _response(tracks, fps=24):
    resp = pb.AnimateResponse()
    for k, t in enumerate(tracks):
        r = resp.characters.add(id=f"c{k}", fps=fps, frame_count=len(t))
        for x, z in t:
            r.root_position_cm.extend((x, 0.0, z))
    return resp


def test_the_report_matches_a_brute_force_reference_on_random_tracks():
    rng = random.Random(5)
    tracks = []
    for _ in range(24):
        x, z = rng.uniform(-600, 600), rng.uniform(-600, 600)
        dx, dz = rng.uniform(-4, 4), rng.uniform(-4, 4)
        tracks.append([(x + dx * f, z + dz * f) for f in range(rng.randint(100, 300))])
    request = pb.AnimateRequest(characters=[pb.CharacterRequest(id=f"c{k}", scale=1.0) for k in range(len(tracks))])
    request.characters[3].avoid_radius_cm = 80.0
    response = _response(tracks)
    report = crowd_report.avoidance_report(request, response)
    tracks = [np.asarray(r.root_position_cm, np.float64).reshape(-1, 3)[:, [0, 2]] for r in response.characters]
    frames = max(len(t) for t in tracks)
    xz = np.stack([np.vstack([t, np.repeat(t[-1:], frames - len(t), 0)]) for t in tracks])
    radius = np.array([80.0 if k == 3 else 30.0 for k in range(len(tracks))])
    pairs, best = {}, np.inf
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            d = np.linalg.norm(xz[i] - xz[j], axis=-1)
            best = min(best, float(d.min()))
            if (d < radius[i] + radius[j]).any():
                pairs[(f"c{i}", f"c{j}")] = int((d < radius[i] + radius[j]).sum())
    assert pairs, "the random tracks must meet somewhere (else this tests nothing)"
    assert {(a, b): f for a, b, f in report.collisions} == pairs
    assert report.min_separation_cm == pytest.approx(best, abs=1e-6)
    assert report.verdict.startswith(f"Check: 24 characters, avoidance on: {len(pairs)} pair(s) closer")
    for c in report.characters:
        k = int(c.id[1:])
        others = [np.linalg.norm(xz[k] - xz[j], axis=-1).min() for j in range(len(tracks)) if j != k]
        assert c.closest_cm == pytest.approx(min(others), abs=1e-6)


def test_delay_against_the_plan_warnings_and_the_good_verdict():
    a = [(-300.0 + 5 * f, 0.0) for f in range(120)]
    b = [(0.0, -300.0)] * 30 + [(0.0, -300.0 + 5 * f) for f in range(96)]  # waited 30 frames (plan: 96)
    request = pb.AnimateRequest(characters=[pb.CharacterRequest(id="c0"), pb.CharacterRequest(id="c1")])
    response = _response([a, b])
    response.characters[1].warnings.append("avoidance: segments[0].arrival_frame 90 cannot be met; dropped")
    response.characters[0].warnings.append("path: something else")
    plan = pb.PlanResponse(
        characters=[
            pb.CharacterPlan(id="c0", fps=24, frame_count=121, frame_tolerance=2),
            pb.CharacterPlan(id="c1", fps=24, frame_count=96, frame_tolerance=2),
        ]
    )
    report = crowd_report.avoidance_report(request, response, plan)
    c0, c1 = report.characters
    assert not c0.yielded and c0.delay_s == 0.0 and c0.warnings == []
    assert c1.yielded and c1.delay_s == pytest.approx(30 / 24) and len(c1.warnings) == 1
    lines = crowd_report.report_lines(report)
    assert lines[1].startswith("c0: kept its pace; closest") and lines[2].startswith(
        "c1: gave way, arrives 1.2 s later"
    )
    assert lines[-1] == "warning (c1): avoidance: segments[0].arrival_frame 90 cannot be met; dropped"
    assert report.verdict.startswith("Check: 2 characters, avoidance on: 1 avoidance warning(s)")
    response.characters[1].ClearField("warnings")
    good = crowd_report.avoidance_report(request, response, plan).verdict
    assert good.startswith("Good: 2 characters, avoidance on, no collisions, closest ") and good.endswith("1 gave way")


def test_a_server_error_names_the_character_and_the_field():
    err = RemoteError(
        "INVALID_ARGUMENT",
        "characters[1].segments[0].arrival_frame: cannot be met between 40 and 80",
        field="characters[1].segments[0].arrival_frame",
    )
    text = crowd_report.explain_crowd_error(err, "127.0.0.1:50051", "the settings", ["Ann", "Bob"])
    assert text == (
        "Character 'Bob': the server rejected gait segment 1: arrival_frame: cannot be met between 40 and 80. "
        "The scene is unchanged"
    )
    other = RemoteError("UNAVAILABLE", "down")
    assert "No PFNN server answers at 127.0.0.1:50051" in crowd_report.explain_crowd_error(
        other, "127.0.0.1:50051", "x", []
    )


def test_delay_from_the_results_quality_reports_without_a_plan():
    """A server that says each character's yield delay in its quality report needs no `PlanAnimate`: the
    report takes it from there (and prefers it to a plan's arrival)."""
    a = [(-300.0 + 5 * f, 0.0) for f in range(120)]
    b = [(0.0, -300.0)] * 30 + [(0.0, -300.0 + 5 * f) for f in range(96)]
    request = pb.AnimateRequest(characters=[pb.CharacterRequest(id="c0"), pb.CharacterRequest(id="c1")])
    response = _response([a, b])
    response.characters[0].quality.yield_delay_seconds = 0.0
    response.characters[1].quality.yield_delay_seconds = 1.5
    c0, c1 = crowd_report.avoidance_report(request, response).characters
    assert not c0.yielded and c0.delay_s == 0.0
    assert c1.yielded and c1.delay_s == pytest.approx(1.5)
    plan = pb.PlanResponse(characters=[pb.CharacterPlan(id="c1", fps=24, frame_count=10, frame_tolerance=2)])
    assert crowd_report.avoidance_report(request, response, plan).characters[1].delay_s == pytest.approx(1.5)
