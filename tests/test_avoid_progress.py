"""Avoidance planning shows progress (issue 18): a dense crowd plans for a minute before its first frame, so
the job's progress callback, the stream and the CLI say how many characters are planned, before any frame."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pfnn_locomotion.client import contract
from pfnn_locomotion.client.crowd import _Progress
from pfnn_locomotion.proto import locomotion_pb2 as pb
from test_crowd_avoid import plaza_edge

try:
    from tests.server_fixtures import running_server
except ImportError:  # tests/ itself is on sys.path
    from server_fixtures import running_server  # noqa: F401


def check_planning_first(seen: list) -> None:
    """Planning steps (planned of planning_total, no frames) come first, never go back, reach the total, and
    every frame's progress after them says planning is done."""
    planning = [p for p in seen if p.planning_total and not p.frames_done]
    frames = [p for p in seen if p.frames_done]
    assert planning and frames
    first_frame = seen.index(frames[0])
    assert all(seen.index(p) < first_frame for p in planning)
    total = planning[0].planning_total
    assert total == 5  # the five starts of the edge are one part
    steps = [p.planned for p in planning]
    assert steps[0] == 0 and steps[-1] == total and steps == sorted(steps)
    assert any(0 < s < total for s in steps)  # steps, not one jump from nothing to done
    assert all(p.planned == p.planning_total == total for p in frames)


def test_a_callback_sees_planning_steps_before_frames(engine):
    seen: list[pb.Progress] = []
    engine.animate_result(plaza_edge(), progress=seen.append)
    check_planning_first(seen)


def test_the_stream_carries_planning_progress(running_server):
    seen: list[pb.Progress] = []
    with running_server.client() as client:
        client.animate(plaza_edge(), progress=seen.append)
    # stale progress is skipped when newer news is waiting, so some steps may not be sent; the order holds
    assert seen[0].planning_total == 5 and seen[0].frames_done == 0 and seen[0].planned < 5
    assert any(p.frames_done for p in seen)
    assert all(p.planned == p.planning_total == 5 for p in seen if p.frames_done)
    # what the DCCs draw from the same stream: planning first, then frames, the fraction never past 1
    lines = [contract.progress_line(p) for p in seen]
    assert lines[0][1].startswith("planning avoidance ") and lines[0][1].endswith("/5 characters")
    assert lines[-1] == (1.0, f"frame {seen[-1].frames_done}/{seen[-1].frames_total}")
    assert all(0.0 <= f <= 1.0 for f, _ in lines)


def test_without_meetings_there_is_no_planning_progress(engine):
    request = plaza_edge()
    request.avoidance.enabled = False
    seen: list[pb.Progress] = []
    engine.animate_result(request, progress=seen.append)
    assert seen and all(p.planning_total == 0 and p.planned == 0 for p in seen)


def test_the_dcc_progress_line_reads_planning_then_frames():
    assert contract.progress_line(pb.Progress(frames_total=600, planned=2, planning_total=8)) == (
        0.25,
        "planning avoidance 2/8 characters",
    )
    assert contract.progress_line(pb.Progress(frames_done=150, frames_total=600, planned=8, planning_total=8)) == (
        0.25,
        "frame 150/600",
    )
    assert contract.progress_line(pb.Progress()) == (0.0, "frame 0/?")


def test_the_cli_bar_shows_planning(capsys):
    from pfnn_locomotion.cli import _progress_bar

    show = _progress_bar("animating")
    for k in range(6):
        show(pb.Progress(frames_total=600, characters_total=5, planned=k, planning_total=5))
    show(pb.Progress(frames_done=600, frames_total=600, characters_done=5, characters_total=5, planned=5))
    err = capsys.readouterr().err
    assert "planning avoidance" in err and "3/5 characters" in err and "5/5 characters" in err
    assert "600/600 frames" in err


def test_crowd_progress_sums_planning_over_shards():
    class S:
        def __init__(self, index):
            self.index, self.indices, self.character_frames = index, [0, 1], 1200

    got: list[pb.Progress] = []
    tracker = _Progress([S(0), S(1)], got.append)
    tracker.update(S(0), pb.Progress(planned=1, planning_total=2, frames_total=600, characters_total=2))
    tracker.update(S(1), pb.Progress(planned=0, planning_total=2, frames_total=600, characters_total=2))
    assert (got[-1].planned, got[-1].planning_total) == (1, 4)
    tracker.update(S(0), None)  # done: counted whole
    assert (got[-1].planned, got[-1].planning_total) == (2, 4)
