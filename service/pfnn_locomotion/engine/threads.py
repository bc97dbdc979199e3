"""How many threads the network's session calls use, and session options that never spin.

The default follows the CPUs the process may really use: its affinity mask (`os.sched_getaffinity`: taskset,
a container's cpuset) and its CPU quota (cgroup v2 `cpu.max`, v1 `cpu.cfs_quota_us / cpu.cfs_period_us`,
rounded up), at least 1 and at most `MAX_DEFAULT_THREADS`; `PFNN_THREADS` overrides it.

Every session's pool has spinning off (`session.intra_op.allow_spinning = 0`): a worker waiting for work sleeps
instead of burning a core another process (Blender, Maya, a pod sharing the node) needs. Waking a sleeping worker
per node costs more than a second core gives a small call (measured on 2 cores: batch 1 slower with 2 threads in
every mode, a spread constant batch of 64 too), so the `Network` runs its per-bin and per-pair sessions on one
thread and spreads a batch's calls over the caller and `threads - 1` helper threads (`Spread`, which also
measures whether that pays); only a wide cubic batch, one large call, uses onnxruntime's pool of `threads`.
The process-wide pool (`onnxruntime.set_global_thread_pool_sizes`) cannot turn spinning off from Python and
collapsed under load (issue 14: constant mode, batch 1, 392-544 us against 93 quiet).
"""

from __future__ import annotations

import ctypes
import math
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

MAX_DEFAULT_THREADS = 2  # measured on 2-core machines only
CGROUP_ROOT = Path("/sys/fs/cgroup")


def _cgroup_paths() -> tuple[str | None, str | None]:
    """This process's cgroup v2 path and v1 `cpu` controller path from /proc/self/cgroup (None if absent)."""
    v2 = v1 = None
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None, None
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        if parts[0] == "0" and parts[1] == "":
            v2 = parts[2]
        elif "cpu" in parts[1].split(","):
            v1 = parts[2]
    return v2, v1


def quota_cpus(root: Path = CGROUP_ROOT) -> float | None:
    """CPUs allowed by the cgroup CPU quota (e.g. 1.5), or None when unlimited or unreadable. Reads the
    process's own cgroup first, then the root of the mount (inside a container that is its own cgroup)."""
    v2, v1 = _cgroup_paths()
    for rel in dict.fromkeys([v2, "/"] if v2 is not None else ["/"]):
        try:
            quota, period = (root / rel.lstrip("/") / "cpu.max").read_text().split()[:2]
        except (OSError, ValueError):
            continue
        return None if quota == "max" else int(quota) / int(period)
    for rel in dict.fromkeys([v1, "/"] if v1 is not None else ["/"]):
        base = root / "cpu" / rel.lstrip("/")
        try:
            quota_us = int((base / "cpu.cfs_quota_us").read_text())
            period_us = int((base / "cpu.cfs_period_us").read_text())
        except (OSError, ValueError):
            continue
        return None if quota_us <= 0 or period_us <= 0 else quota_us / period_us
    return None


def usable_cpus() -> int:
    """CPUs this process may use: affinity, capped by the cgroup quota (rounded up), at least 1."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    quota = quota_cpus()
    if quota is not None:
        n = min(n, math.ceil(quota))
    return max(1, n)


def default_threads() -> int:
    """`PFNN_THREADS` if set (at least 1), else `min(usable_cpus(), MAX_DEFAULT_THREADS)`."""
    env = os.environ.get("PFNN_THREADS")
    if env:
        return max(1, int(env))
    return min(usable_cpus(), MAX_DEFAULT_THREADS)


def session_options(threads: int):
    """onnxruntime SessionOptions: `threads` intra-op threads of the session's own pool, no spinning,
    sequential execution (the graphs are chains), all graph optimisations."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = max(1, int(threads))
    so.inter_op_num_threads = 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.add_session_config_entry("session.inter_op.allow_spinning", "0")
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.log_severity_level = 3
    return so


def limit_blas_threads(n: int = 1) -> int | None:
    """numpy's OpenBLAS to `n` threads, unless `OPENBLAS_NUM_THREADS` is set; returns its count before (None:
    no OpenBLAS found, or the variable set). Its idle workers busy-wait, and the engine's matrices are small:
    measured in a server process on this 2-core machine, a lone 600-frame walk took 0.25-0.39 s of CPU with
    one thread against 0.40-0.47 s with two (faster too), and 8 concurrent walks 0.7-0.86 s against 1.1-1.4 s;
    results are bit-identical (the golden hashes). Finds the library among those mapped (Linux)."""
    import numpy  # noqa: F401  (loads its OpenBLAS)

    if os.environ.get("OPENBLAS_NUM_THREADS"):
        return None
    try:
        maps = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return None
    paths = sorted({line.split()[-1] for line in maps if "openblas" in line.rsplit("/", 1)[-1].lower()})
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_{}_num_threads64_", "openblas_{}_num_threads64_", "openblas_{}_num_threads"):
            get_fn, set_fn = getattr(lib, name.format("get"), None), getattr(lib, name.format("set"), None)
            if get_fn is not None and set_fn is not None:
                before = int(get_fn())
                set_fn(max(1, int(n)))
                return before
    return None


_HELPERS: dict[int, ThreadPoolExecutor] = {}  # `each`'s pool by its size (one size in use: the finish's)
_HELPERS_LOCK = threading.Lock()
M_ARENA_MAX = -8  # glibc's mallopt parameter


def limit_malloc_arenas(n: int = 1) -> bool:
    """glibc's malloc to at most `n` arenas for threads that allocate from now on, unless `MALLOC_ARENA_MAX` is set
    (then it is the user's); False where that is not glibc. A thread gets an arena of its own by default, and
    memory freed into it serves that thread alone: the finish's helper kept its blocks' freed working memory
    beside the caller's (measured, 256 characters x 600 frames, peak over the loaded engine: 1.94 KB per
    character-frame on one thread, 2.35-2.58 on two with an arena each, 1.98-2.07 with one arena)."""
    if os.environ.get("MALLOC_ARENA_MAX"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    mallopt = getattr(libc, "mallopt", None)
    return mallopt is not None and bool(mallopt(M_ARENA_MAX, max(1, int(n))))


def each(n: int, task: Callable[[int], object], workers: int) -> list:
    """`[task(0), ..., task(n - 1)]` computed on the caller's thread and up to `workers - 1` helper threads (a
    process-wide pool, sleeping between calls), each taking the next task not yet taken. For a few large
    independent tasks that release the GIL for much of their time (the finish's blocks: compiled kernels and
    large numpy operations). After a task fails no other begins; its exception is raised once every task begun
    has ended. The pool's first use limits malloc's arenas (`limit_malloc_arenas`)."""
    workers = max(1, min(int(workers), n))
    if workers == 1:
        return [task(i) for i in range(n)]
    with _HELPERS_LOCK:
        pool = _HELPERS.get(workers - 1)
        if pool is None:
            if not _HELPERS:
                limit_malloc_arenas()  # before the helpers first allocate
            pool = _HELPERS[workers - 1] = ThreadPoolExecutor(workers - 1, thread_name_prefix="pfnn-finish")
    todo = iter(range(n))  # a range iterator's next is atomic under the GIL
    out: list = [None] * n
    failed: list[bool] = []  # once a task fails, no thread begins another

    def work() -> None:
        for i in todo:
            if failed:
                return
            try:
                out[i] = task(i)
            except BaseException:
                failed.append(True)
                raise

    helpers = [pool.submit(work) for _ in range(workers - 1)]
    try:
        work()
    finally:
        for h in helpers:
            h.exception()  # waits for it; its error, if any, is raised below
    for h in helpers:
        h.result()
    return out


class Spread:
    """Runs a batch's tasks on the caller's thread and `threads - 1` helper threads (a pool sleeping on its queue
    between batches), where that is measured to pay, never waiting long on a helper the machine has descheduled.

    `run(n, task, least, key)`: `task(i)` computes task `i` (reading its inputs, a session call) and returns the
    write of its result (a no-argument callable). Tasks must give the same result on any thread (a session call
    on its caller's thread alone) and may be computed twice.

    - Shared: each thread takes the next task not yet taken. A result is written once, by whichever thread
      finishes its task first, and never after `run` returns. When the caller has run out of tasks and a helper's
      is still unwritten, it waits about one and a half of its own tasks' time for it, then computes it itself:
      a helper woken onto a core another process holds, or preempted mid-task, costs a task, not a time slice.
    - Whether to share: per `key` and size class (`n`'s power of two), every `EXPLORE` batches two run back to
      back, one each way (in turn which first), and the moving mean of their difference in seconds per task picks
      the way of the batches between. A pair compares under the same load, so a machine whose load moves (another
      process taking the second core, where two threads share one core and lose to one) is followed within a few
      pairs, and one slow batch does not decide. Which way never changes a result's bits."""

    WAIT_TASKS = 1.5  # how many of the caller's own task times it waits for a helper's before computing it itself
    EXPLORE = 8  # every this many batches of a size class, a pair compares the two ways
    ALPHA = 0.25  # weight of a pair's difference in its moving mean

    def __init__(self, threads: int):
        self.threads = max(1, int(threads))
        self._pool = (
            ThreadPoolExecutor(self.threads - 1, thread_name_prefix="pfnn-network") if self.threads > 1 else None
        )
        # (key, size class) -> [batches, the pair's first batch's s/task, moving mean of shared minus serial s/task]
        self._ways: dict[tuple, list] = {}

    def run(self, n: int, task: Callable[[int], Callable[[], object]], least: int = 2, key: object = None) -> None:
        """The `n` tasks; shared with the helpers only from `least` of them, and then as measured (above)."""
        if self._pool is None or n < max(2, least):
            for i in range(n):
                task(i)()
            return
        ways = self._ways.setdefault((key, n.bit_length()), [0, None, None])
        ways[0] += 1
        turn, flip = ways[0] % self.EXPLORE, (ways[0] // self.EXPLORE) % 2 == 1
        if turn in (1, 2):  # the pair: serial then shared, or shared then serial
            shared = (turn == 2) != flip
        else:
            shared = ways[2] is None or ways[2] < 0.0
        t0 = time.perf_counter()
        if shared:
            self._shared(n, task)
        else:
            for i in range(n):
                task(i)()
        dt = (time.perf_counter() - t0) / n
        if turn == 1:
            ways[1] = dt
        elif turn == 2 and ways[1] is not None:
            diff = dt - ways[1] if shared else ways[1] - dt
            ways[2] = diff if ways[2] is None else ways[2] + self.ALPHA * (diff - ways[2])

    def _shared(self, n: int, task: Callable[[int], Callable[[], object]]) -> None:
        pool = self._pool
        assert pool is not None
        todo = iter(range(n))  # a range iterator's next is atomic under the GIL
        lock = threading.Lock()
        written = [False] * n
        state = {"left": n, "open": True}
        all_written = threading.Event()

        def finish(i: int, write: Callable[[], object]) -> None:
            with lock:
                if state["open"] and not written[i]:
                    write()
                    written[i] = True
                    state["left"] -= 1
                    if not state["left"]:
                        all_written.set()

        def work() -> int:
            done = 0
            for i in todo:
                finish(i, task(i))
                done += 1
            return done

        helpers = [pool.submit(work) for _ in range(min(self.threads, n) - 1)]
        try:
            t0 = time.perf_counter()
            mine = work()
            if not all_written.wait(self.WAIT_TASKS * (time.perf_counter() - t0) / max(1, mine)):
                for i in range(n):
                    if not written[i]:
                        finish(i, task(i))
        finally:
            with lock:
                state["open"] = False
            for h in helpers:
                h.cancel()
