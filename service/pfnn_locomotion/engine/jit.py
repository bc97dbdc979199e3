"""How the engine compiles its kernels (numba): `njit` for `kernels.py`, `finish_kernels.py`, `ik_kernels.py`,
`avoid_kernels.py`, `path_kernels.py`, `plan_kernels.py` and the scalar quaternion helpers they share
(`quat_scalar.py`).

numba caches each compiled function by its own file's timestamp alone: a kernel compiled with a helper from
another file keeps that helper's old code after an edit. So the cache directory is keyed by the sources of every
kernel file together (`<engine cache>/numba/<hash>`): an edit to any of them compiles them all afresh, once. The
engine's cache is `weights.cache_dir()` (`PFNN_CACHE`; in the image the /cache volume, the install being
read-only). A `NUMBA_CACHE_DIR` set by the user wins (then keeping it fresh is theirs).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from . import weights as _weights

KERNEL_SOURCES = (
    "kernels.py", "finish_kernels.py", "ik_kernels.py", "quat_scalar.py", "avoid_kernels.py", "path_kernels.py",
    "plan_kernels.py", "jit.py",
)  # fmt: skip


def sources_key() -> str:
    """A short hash of the kernel files' sources: the cache directory's name."""
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in KERNEL_SOURCES:
        h.update(name.encode())
        h.update((here / name).read_bytes())
    return h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):  # read by numba when it is first imported
    os.environ["NUMBA_CACHE_DIR"] = str(_weights.cache_dir() / "numba" / sources_key())

from numba import njit  # noqa: E402  (after the cache directory is set)

__all__ = ["njit", "sources_key"]
