"""The default thread count follows the CPUs the process may use (affinity, cgroup v1/v2 quota), at least 1;
PFNN_THREADS overrides it; sessions never spin; a network of two threads spreads a batch's calls over them with
one thread's bits. Never timing."""

from __future__ import annotations

import functools
import os
import threading
import time

import numpy as np
import pytest

from pfnn_locomotion.engine import network, threads


def _cgroup(tmp_path, monkeypatch, files: dict[str, str], proc: str = "0::/\n"):
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    real_read = threads.Path.read_text

    def read_text(self, *a, **k):
        return proc if str(self) == "/proc/self/cgroup" else real_read(self, *a, **k)

    monkeypatch.setattr(threads.Path, "read_text", read_text)
    return tmp_path


def test_cgroup_v2_quota_in_the_process_cgroup(tmp_path, monkeypatch):
    root = _cgroup(tmp_path, monkeypatch, {"pod/a/cpu.max": "150000 100000\n"}, "0::/pod/a\n")
    assert threads.quota_cpus(root) == 1.5


def test_cgroup_v2_unlimited_and_missing(tmp_path, monkeypatch):
    assert threads.quota_cpus(_cgroup(tmp_path, monkeypatch, {"cpu.max": "max 100000\n"})) is None
    assert threads.quota_cpus(tmp_path / "nothing") is None


def test_cgroup_v1_quota(tmp_path, monkeypatch):
    files = {"cpu/cpu.cfs_quota_us": "50000\n", "cpu/cpu.cfs_period_us": "100000\n"}
    root = _cgroup(tmp_path, monkeypatch, files, "4:memory:/x\n1:cpu,cpuacct:/\n")
    assert threads.quota_cpus(root) == 0.5
    files = {"cpu/cpu.cfs_quota_us": "-1\n", "cpu/cpu.cfs_period_us": "100000\n"}
    assert threads.quota_cpus(_cgroup(tmp_path, monkeypatch, files, "1:cpu:/\n")) is None


@pytest.mark.parametrize(("affinity", "quota", "expected"), [(4, None, 4), (4, 1.5, 2), (4, 0.2, 1), (1, 8.0, 1)])
def test_usable_cpus_is_affinity_capped_by_quota(monkeypatch, affinity, quota, expected):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(affinity)))
    monkeypatch.setattr(threads, "quota_cpus", lambda root=None: quota)
    assert threads.usable_cpus() == expected


def test_default_threads(monkeypatch):
    monkeypatch.delenv("PFNN_THREADS", raising=False)
    monkeypatch.setattr(threads, "usable_cpus", lambda: 16)
    assert threads.default_threads() == threads.MAX_DEFAULT_THREADS
    monkeypatch.setattr(threads, "usable_cpus", lambda: 1)
    assert threads.default_threads() == 1
    monkeypatch.setenv("PFNN_THREADS", "3")
    assert threads.default_threads() == 3
    monkeypatch.setenv("PFNN_THREADS", "0")
    assert threads.default_threads() == 1


def test_sessions_do_not_spin():
    so = threads.session_options(2)
    assert so.intra_op_num_threads == 2 and so.inter_op_num_threads == 1
    assert so.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    assert so.get_session_config_entry("session.inter_op.allow_spinning") == "0"
    assert threads.session_options(0).intra_op_num_threads == 1


def test_network_takes_the_thread_count(weights_dir):
    net = network.Network(weights_dir, modes=("cubic",), threads=1, precision="fp32")
    assert net.threads == 1


@pytest.fixture(scope="module")
def nets(weights_dir):
    return network.Network(weights_dir, threads=1, precision="int8"), network.Network(weights_dir, threads=2)


def _batch(net, rows, seed=0):
    rng = np.random.default_rng(seed)
    w = net.weights
    x = (w.Xmean + 0.5 * w.Xstd * rng.standard_normal((rows, len(w.Xmean)))).astype(np.float32)
    return x, rng.uniform(0, 2 * np.pi, rows)


def test_a_batch_spread_over_two_threads_equals_one_thread(nets):
    """Two threads share a batch's session calls (bins, pairs; a wide cubic batch runs on two onnxruntime
    threads); every row's bits are those of one thread, at the sizes that split and those that do not."""
    one, two = nets
    assert two.threads == 2 and two._spread._pool is not None and one._spread._pool is None
    for rows in (2, 3, 5, 16, 17, 64):
        x, phase = _batch(one, rows, rows)
        for mode in network.MODES:
            np.testing.assert_array_equal(one.evaluate(x, phase, mode), two.evaluate(x, phase, mode), err_msg=mode)


def test_a_busy_helper_never_holds_a_batch_back(nets):
    """While the only helper is busy with someone else's work, a batch runs whole on its caller's thread and
    returns (the helper's late start takes nothing); the same bits."""
    one, two = nets
    x, phase = _batch(one, 64)
    release = threading.Event()
    busy = two._spread._pool.submit(release.wait, 30)
    try:
        for mode in network.MODES:
            np.testing.assert_array_equal(one.evaluate(x, phase, mode), two.evaluate(x, phase, mode), err_msg=mode)
        assert not busy.done()
    finally:
        release.set()
    busy.result(30)


def test_concurrent_callers_share_the_helpers(nets):
    """Four threads evaluating at once on one two-thread network each get their own rows' bits."""
    one, two = nets
    inputs = [_batch(one, 40, s) for s in range(4)]
    want = [one.evaluate(x, p, "constant") for x, p in inputs]
    got: dict[int, np.ndarray] = {}

    def work(k):
        for _ in range(5):
            got[k] = two.evaluate(*inputs[k], "constant")

    workers = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in workers:
        t.start()
    for t in workers:
        t.join(120)
    for k in range(4):
        np.testing.assert_array_equal(got[k], want[k])


def test_a_failing_task_reaches_the_caller(nets):
    """A task failing on either thread is raised to the caller, and nothing is written after it returns."""
    one, two = nets
    written: list[int] = []

    def task(i):
        if i == 3:
            raise RuntimeError("task 3")
        return functools.partial(written.append, i)

    for _ in range(20):
        with pytest.raises(RuntimeError, match="task 3"):
            two._spread._shared(8, task)
        after = list(written)
        assert 3 not in after and len(set(after)) == len(after)
        assert two._spread._pool.submit(list, written).result(30) == after  # the helper is idle: nothing came later
        written.clear()
    x, phase = _batch(one, 8)
    np.testing.assert_array_equal(one.evaluate(x, phase, "linear"), two.evaluate(x, phase, "linear"))


def test_a_stalled_helper_is_not_waited_for():
    """A helper stalled mid-task (as when the machine deschedules it): the caller computes that task itself and
    returns; every result is written once, and the helper's late one is dropped."""
    spread = threads.Spread(2)
    caller = threading.get_ident()
    computed: list[tuple[int, bool]] = []
    written: list[int] = []

    def task(i):
        on_helper = threading.get_ident() != caller
        time.sleep(0.5 if on_helper else 0.05)  # the helper stalled ten times as long as the caller's task
        computed.append((i, on_helper))
        return functools.partial(written.append, i)

    for n in (2, 5):
        computed.clear(), written.clear()
        spread._shared(n, task)
        returned = list(written)
        assert sorted(returned) == list(range(n))
        stale = spread._pool.submit(lambda: None)
        stale.result(30)  # the helper has finished its stalled task by now
        assert written == returned  # its late result was not written
        assert any(on_helper for _, on_helper in computed)  # it did take a task, computed twice


@pytest.mark.parametrize("helper_slow", [False, True])
def test_the_faster_way_is_taken_between_the_pairs(helper_slow):
    """Tasks that sleep (as a session call releases the GIL) run twice as fast shared, and the batches between
    the comparing pairs are shared; when a helper's task takes ten times the caller's (a core taken by another
    process), sharing loses and those batches run on the caller alone."""
    spread = threads.Spread(2)
    caller = threading.get_ident()
    used_helper: list[bool] = []

    def task(i):
        on_helper, batch = threading.get_ident() != caller, len(used_helper) - 1  # a late helper's batch is its own
        if on_helper:
            used_helper[batch] = True
        time.sleep(0.1 if on_helper and helper_slow else 0.01)  # 10 ms: scheduling jitter small beside it
        return lambda: None

    ways = []
    for b in range(1, 4 * threads.Spread.EXPLORE + 1):
        used_helper.append(False)
        spread.run(6, task)
        if b % threads.Spread.EXPLORE not in (1, 2):
            ways.append(used_helper[-1])
    later = ways[threads.Spread.EXPLORE :]  # after the first pairs
    assert (not any(later)) if helper_slow else (sum(later) >= 0.8 * len(later))


def test_each_keeps_order_uses_two_threads_and_raises_a_tasks_error():
    seen: set[str] = set()

    def task(i: int) -> int:
        seen.add(threading.current_thread().name)
        time.sleep(0.02)  # long enough that the helper takes some tasks
        return i * i

    assert threads.each(6, task, 2) == [i * i for i in range(6)]
    assert len(seen) == 2 and any(name.startswith("pfnn-finish") for name in seen)
    assert threads.each(3, task, 1) == [0, 1, 4]

    def failing(i: int) -> int:
        if i == 4:
            raise ValueError("task 4")
        time.sleep(0.01)
        return i

    with pytest.raises(ValueError, match="task 4"):
        threads.each(8, failing, 2)


def test_finish_blocks_on_two_threads_equal_one_thread(engine, monkeypatch):
    """17 characters are three finish blocks: on two threads, the same bytes as on one, every block's
    characters in request order."""
    from pfnn_locomotion.engine import engine as engine_mod
    from pfnn_locomotion.proto import locomotion_pb2 as pb
    from pfnn_locomotion.scenes import character

    assert 2 * engine_mod.FINISH_BLOCK < 17
    chars = [
        character([[150.0 * i, 0.0], [150.0 * i, 120.0 + 7.0 * i]], [("walk", 0, 120.0 + 7.0 * i)], id=f"c{i}")
        for i in range(17)
    ]
    req = pb.AnimateRequest(characters=chars)
    names: set[str] = set()
    finish_all = engine_mod.finish_all

    def recording(*args, **kwargs):
        names.add(threading.current_thread().name)
        return finish_all(*args, **kwargs)

    monkeypatch.setattr(engine_mod, "finish_all", recording)
    out = {}
    for workers in (1, 2):
        monkeypatch.setattr(engine_mod, "finish_workers", lambda w=workers: w)
        names.clear()
        resp = engine.animate(req)
        out[workers] = [c.SerializeToString(deterministic=True) for c in resp.characters]
        assert [c.id for c in resp.characters] == [f"c{i}" for i in range(17)]
        assert 1 <= len(names) <= workers  # (a helper descheduled on a loaded machine may take no block)
    assert out[1] == out[2]


def test_malloc_arenas_are_limited_unless_the_user_set_them(monkeypatch):
    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    assert threads.limit_malloc_arenas() is False  # the user's
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    glibc = os.confstr("CS_GNU_LIBC_VERSION") if hasattr(os, "confstr") else None
    assert threads.limit_malloc_arenas() is bool(glibc)


@pytest.mark.parametrize(
    ("n", "workers", "size"),
    [(1, 2, 1), (2, 2, 1), (8, 2, 4), (9, 2, 5), (16, 2, 8), (64, 2, 8), (8, 1, 8), (3, 1, 3), (100, 1, 8)],
)
def test_finish_blocks_give_each_thread_a_block(n, workers, size):
    """`engine.finish_blocks`: FINISH_BLOCK characters a block, fewer where a thread would otherwise have none (8
    single-character jobs finishing together run as two blocks of 4 on two threads)."""
    from pfnn_locomotion.engine import engine

    assert engine.FINISH_BLOCK == 8
    assert engine.finish_blocks(n, workers) == size
