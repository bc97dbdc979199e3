"""The finish's large working arrays, kept between finish blocks instead of made afresh for each.

A fresh array's pages are faulted in (and zeroed by the kernel) on first write, about 1 us per 4 KB here: the
rotation fitting's local rotations and the foot IK's two leg FKs wrote about 2 KB of fresh pages per
character-frame, every block (measured with `getrusage`'s minor faults: 2.1 KB per character-frame at 64
characters, all of them in the finish). These are taken from a pool and given back when the block is done:
one set is kept for the process (a second thread finishing at the same time gets fresh arrays, as before), at
most `MAX_FRAMES` frames each. Only memory is shared: every value is written before it is read.
"""

from __future__ import annotations

import threading

import numpy as np

MAX_FRAMES = 8192  # larger blocks get fresh arrays (a finish block of 8 characters x 600 frames is 4,800)
_POOL: dict[str, np.ndarray] = {}
_LOCK = threading.Lock()


def take(name: str, n: int, shape: tuple[int, ...], frames_axis: int = 0) -> np.ndarray:
    """An uninitialised float64 array with `n` frames on axis `frames_axis` and the other axes `shape`: the first
    `n` frames of the pool's `name` array when it is free and long enough, else of a new one."""
    with _LOCK:
        buf = _POOL.get(name)
        if buf is not None and buf.shape[frames_axis] >= n:
            del _POOL[name]
        else:  # too short (it stays for later, shorter blocks) or taken: a new one
            buf = np.empty(shape[:frames_axis] + (max(n, 1),) + shape[frames_axis:])
    return buf[(slice(None),) * frames_axis + (slice(0, n),)]


def give(name: str, arr: np.ndarray, frames_axis: int = 0) -> None:
    """Give back an array from `take` once nothing reads it: its memory is kept for the next `take` of `name` when
    it is at most MAX_FRAMES long and the pool holds nothing larger."""
    base = arr.base
    if not isinstance(base, np.ndarray) or base.base is not None or base.shape[frames_axis] > MAX_FRAMES:
        return
    with _LOCK:
        held = _POOL.get(name)
        if held is None or held.size < base.size:
            _POOL[name] = base
