"""The finish's large working arrays, kept between finish blocks instead of made afresh for each.

A fresh array's pages are faulted in (and zeroed by the kernel) on first write, about 1 us per 4 KB here: the
rotation fitting's local rotations and the foot IK's two leg FKs wrote about 2 KB of fresh pages per
character-frame, every block (measured with `getrusage`'s minor faults: 2.1 KB per character-frame at 64
characters, all of them in the finish). These are taken from a pool and given back when the block is done:
`KEPT` sets are kept for the process (one per thread finishing at the same time, `engine.finish_workers`; a
further thread gets fresh arrays), at most `MAX_FRAMES` frames each. Only memory is shared: every value is
written before it is read.
"""

from __future__ import annotations

import threading

import numpy as np

MAX_FRAMES = 8192  # larger blocks get fresh arrays (a finish block of 8 characters x 600 frames is 4,800)
KEPT = 2  # arrays kept per name: the finish's blocks run on at most two threads at once (engine.finish_workers)
_POOL: dict[str, list[np.ndarray]] = {}
_LOCK = threading.Lock()


def take(name: str, n: int, shape: tuple[int, ...], frames_axis: int = 0) -> np.ndarray:
    """An uninitialised float64 array with `n` frames on axis `frames_axis` and the other axes `shape`: the first
    `n` frames of the pool's `name` array when it is free and long enough, else of a new one."""
    with _LOCK:
        kept = _POOL.get(name, [])
        at = next((i for i, b in enumerate(kept) if b.shape[frames_axis] >= n), None)
        if at is not None:
            buf = kept.pop(at)
        else:  # too short (they stay for later, shorter blocks) or all taken: a new one
            buf = np.empty(shape[:frames_axis] + (max(n, 1),) + shape[frames_axis:])
    return buf[(slice(None),) * frames_axis + (slice(0, n),)]


def give(name: str, arr: np.ndarray, frames_axis: int = 0) -> None:
    """Give back an array from `take` once nothing reads it: its memory is kept for the next `take` of `name` when
    it is at most MAX_FRAMES long and the pool holds fewer than `KEPT` (else in place of a smaller one)."""
    base = arr.base
    if not isinstance(base, np.ndarray) or base.base is not None or base.shape[frames_axis] > MAX_FRAMES:
        return
    with _LOCK:
        kept = _POOL.setdefault(name, [])
        if any(b is base for b in kept):
            return
        if len(kept) < KEPT:
            kept.append(base)
        else:
            small = min(range(len(kept)), key=lambda i: kept[i].size)
            if kept[small].size < base.size:
                kept[small] = base
