"""How many threads the network's session calls use, and session options that never spin.

The default follows the CPUs the process may really use: its affinity mask (`os.sched_getaffinity`: taskset,
a container's cpuset) and its CPU quota (cgroup v2 `cpu.max`, v1 `cpu.cfs_quota_us / cpu.cfs_period_us`,
rounded up), at least 1 and at most `MAX_DEFAULT_THREADS`; `PFNN_THREADS` overrides it.

A session runs on its caller's thread alone (one intra-op thread, spinning off, `session_options(1)`); the
`Network` spreads a batch's session calls (one per bin or pair, cubic chunks of rows) over the caller and
`threads - 1` helper threads that sleep on a queue between batches (`network.Network._spread`). Measured on this
2-core machine (docs/engine.md), onnxruntime's own 2-thread pools with spinning off lost to one thread at batch 1 in
every mode (waking a sleeping worker per node) and at a spread constant batch of 64 (about 40 one-bin calls a
frame); the process-wide pool (`onnxruntime.set_global_thread_pool_sizes`) cannot turn spinning off from Python
and collapsed under load (issue 14: constant mode, batch 1, 392-544 us against 93 quiet).
"""

from __future__ import annotations

import math
import os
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
    import ctypes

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
