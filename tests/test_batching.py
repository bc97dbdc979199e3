"""Continuous batching (issue 14): requests stepped in the scheduler's shared batches, side by side with
others joining and leaving at other frames, give byte-identical results to the same requests run alone; at
int8 (the default) their lanes share network calls, with the default threads and with one thread."""

from __future__ import annotations

import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from pfnn_locomotion.codec import Locomotion
from pfnn_locomotion.engine.engine import Engine
from pfnn_locomotion.engine.network import Network
from pfnn_locomotion.engine.scheduler import Scheduler
from pfnn_locomotion.proto import locomotion_pb2 as pb
from pfnn_locomotion.scenes import character

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import make_golden


def _crowd(seed: int, n: int, modes: tuple[str, ...]) -> pb.AnimateRequest:
    rng = np.random.default_rng(seed)
    chars = []
    for i in range(n):
        length = 150.0 + 250.0 * rng.random()
        z = np.linspace(0.0, length, 12)
        x = 80.0 * i + 40.0 * np.sin(z / 120.0 + seed)
        gait = ("walk", "jog", "crouch")[(seed + i) % 3]
        segs = [(gait, 0, length, 0.9 + 0.2 * rng.random())]
        chars.append(character(np.stack([x, z], -1), segs, id=f"r{seed}c{i}", mode=modes[i % len(modes)]))
    return pb.AnimateRequest(characters=chars)


def _directed(engine) -> pb.AnimateRequest:
    """A given start pose (the start blend), a facing plan and an end facing beside a plain character."""
    p = engine.engine.neutral_pos
    c, s = np.cos(2.0), np.sin(2.0)
    world = np.stack([p[:, 0] * c + p[:, 2] * s, p[:, 1], -p[:, 0] * s + p[:, 2] * c], -1)
    posed = character([[0, 0], [0, 300]], [("walk", 0, 300)], id="posed")
    posed.joint_positions_cm.extend(world.reshape(-1).tolist())
    posed.end_facing.yaw_rad = np.pi
    seg = {"gait": "walk", "start_cm": 0, "end_cm": 300, "facing": pb.FACING_FIXED, "facing_yaw_rad": np.pi / 2}
    strafe = character([[200, 0], [200, 300]], [seg], id="strafe", mode="cubic")
    plain = character([[-200, 0], [-200, 250]], [("jog", 0, 250)], id="plain")
    return pb.AnimateRequest(characters=[posed, strafe, plain])


def _strip(resp: pb.AnimateResponse) -> bytes:
    resp.stats.seconds = 0.0
    resp.stats.network_seconds = 0.0
    return resp.SerializeToString(deterministic=True)


@pytest.fixture(scope="module")
def requests(engine) -> list[pb.AnimateRequest]:
    return [
        *make_golden.requests().values(),  # every mode, a mesh terrain, arrival frames (a re-run), scale != 1
        _directed(engine),
        _crowd(1, 1, ("constant",)),
        _crowd(2, 3, ("constant", "cubic")),
        _crowd(5, 20, ("constant", "linear")),  # a larger job: a batch of its own
        _crowd(6, 1, ("cubic",)),
    ]


@pytest.fixture(scope="module")
def alone(engine, requests):
    return [_strip(engine.animate(r)) for r in requests]


def _batched(engine, requests) -> tuple[dict[int, bytes], Scheduler]:
    sched = Scheduler()
    out: dict[int, bytes] = {}
    errors: list[BaseException] = []

    def work(i: int) -> None:
        try:
            out[i] = _strip(engine.animate(requests[i], runner=sched.run))
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(requests))]
    for k, t in enumerate(threads):
        t.start()
        if k % 2:
            threading.Event().wait(0.05)  # some join while others already run
    for t in threads:
        t.join(300)
    assert not errors
    return out, sched


def test_batched_equals_alone(engine, requests, alone):
    out, sched = _batched(engine, requests)
    assert sched.widest >= 3  # lanes of several requests really shared a batch
    assert engine.engine.network.rows_independent == (engine.engine.network.precision == "int8")
    if engine.engine.network.rows_independent:
        assert sched.shared_steps > 0  # ...and their network calls
    for i, expected in enumerate(alone):
        assert out[i] == expected, f"request {i} differs when batched"


def test_announced_jobs_start_and_finish_together(engine, requests, alone):
    """The server's path: jobs announced to the scheduler (`Scheduler.arriving`) and sent together start on one
    frame boundary and post-process in shared blocks (the three twin walks end together), and each result
    is still byte-identical to the job alone."""
    twins = [
        pb.AnimateRequest(characters=[character([[x, 0], [x, 300]], [("walk", 0, 300)], id=f"twin{x}")])
        for x in (0, 90, 180)
    ]
    jobs = requests + twins
    expected = alone + [_strip(engine.animate(r)) for r in twins]
    sched = Scheduler()
    out: dict[int, bytes] = {}
    errors: list[BaseException] = []
    start = threading.Barrier(len(jobs))

    def work(k: int) -> None:
        try:
            start.wait()
            with sched.arriving() as runner:
                out[k] = _strip(engine.animate(jobs[k], runner=runner))
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    assert not errors
    assert sched.gathered >= 2 and sched.finished_together >= 2
    for k, want in enumerate(expected):
        assert out[k] == want, f"job {k} differs when announced and finished together"


def test_shared_calls_with_one_thread(weights_dir, engine, requests):
    """The same with one onnxruntime thread (the crowd Job's setting): int8 lanes share calls, bytes equal."""
    one = Locomotion(Engine(network=Network(weights_dir, threads=1, precision="int8")))
    # the directed request and the crowds (1 to 20 characters), and small linear ones sharing a batch
    subset = requests[-5:] + [_crowd(7, 2, ("linear",)), _crowd(8, 3, ("linear", "cubic"))]
    alone = [_strip(one.animate(r)) for r in subset]
    out, sched = _batched(one, subset)
    assert sched.shared_steps > 0
    for i, expected in enumerate(alone):
        assert out[i] == expected, f"request {i} differs when batched (one thread)"


def test_cancel_leaves_others_identical(engine, requests, alone):
    sched = Scheduler()
    stop = threading.Event()
    result: dict[str, object] = {}

    def cancelled() -> None:
        try:
            engine.animate(requests[-2], runner=sched.run, cancel=stop.is_set)
        except BaseException as exc:  # noqa: BLE001
            result["exc"] = exc

    t = threading.Thread(target=cancelled)
    t.start()
    threading.Event().wait(0.1)
    other = threading.Thread(
        target=lambda: result.setdefault("other", _strip(engine.animate(requests[1], runner=sched.run)))
    )
    other.start()
    threading.Event().wait(0.1)
    stop.set()
    t.join(60)
    other.join(120)
    assert type(result["exc"]).__name__ == "Cancelled"
    assert result["other"] == alone[1]


def test_a_cancelled_lone_job_stops_stepping(engine):
    """A lone batch steps without the lock (`Scheduler._alone`); a cancel still drops it at the next frame."""
    sched = Scheduler()
    stop = threading.Event()
    long_walk = character([[0, 0], [0, 12_000]], [("walk", 0, 12_000)], id="long")  # ~7,000 frames: over a second
    err: list[BaseException] = []

    def work() -> None:
        try:
            engine.animate(pb.AnimateRequest(characters=[long_walk]), runner=sched.run, cancel=stop.is_set)
        except BaseException as exc:  # noqa: BLE001
            err.append(exc)

    t = threading.Thread(target=work)
    t.start()
    for _ in range(200):  # until its batch steps
        if sched.stepping:
            break
        threading.Event().wait(0.02)
    assert sched.stepping, "the job never reached the scheduler"
    stop.set()
    t.join(30)
    assert type(err[0]).__name__ == "Cancelled"
    for _ in range(25):
        if not sched.stepping:
            break
        threading.Event().wait(0.01)
    assert not sched.stepping, "the cancelled lone job's batch still steps"


def test_merge_helpers_equal_numpy():
    """`lanes._padded_rows` and `lanes._turned` (a merge's jump tables and history rings) give `np.pad` and
    `np.roll`'s arrays: widths 0 to 3 and mixed dtypes, every shift of a ring."""
    from pfnn_locomotion.engine import lanes

    rng = np.random.default_rng(5)
    arrs = [rng.standard_normal((2, 3)), np.zeros((3, 0)), rng.integers(0, 9, (1, 1))]
    want = np.concatenate([np.pad(a, ((0, 0), (0, 4 - a.shape[1]))) for a in arrs])
    got = lanes._padded_rows(arrs, 4)
    assert got.dtype == want.dtype and np.array_equal(got, want)
    ring = rng.standard_normal((3, 2, 64))
    for shift in (-65, -64, -1, 0, 1, 63, 64, 130):
        np.testing.assert_array_equal(lanes._turned(ring, shift, -1), np.roll(ring, shift, axis=-1))
        np.testing.assert_array_equal(lanes._turned(ring, shift % 2, 1), np.roll(ring, shift % 2, axis=1))


def test_the_door_lingers_after_the_latest_announcement_not_after_the_last_coming():
    """Small jobs wait at the door `LINGER_SECONDS` after the latest announcement: jobs announced together that
    come later (each after its own validation and planning) are admitted as soon as all have come."""
    import time
    from types import SimpleNamespace

    from pfnn_locomotion.engine.together import LINGER_SECONDS

    sched = Scheduler()
    with sched.arriving() as first, sched.arriving() as second:
        time.sleep(LINGER_SECONDS + 0.01)  # their validation and planning took longer than the linger
        with sched._cond:
            for runner in (first, second):
                runner.arrival.here = True
            assert sched._intake([SimpleNamespace(small=True), SimpleNamespace(small=True)], time.monotonic()) == []
            assert sched._held() == 0.0  # admitted now: the old rule held them LINGER_SECONDS after this coming
        with sched.arriving(), sched._cond:  # a third caller announces: the door waits for it (at most GATHER_SECONDS)
            assert sched._held() > 0.0
        with sched._cond:  # ... and, once it has gone, still LINGER_SECONDS after its announcement
            assert 0.0 < sched._held() <= LINGER_SECONDS
            sched._waiting = []
