"""Fake `maya.utils`: `executeDeferred` queues the callable for Maya's main thread (`SCENE.run_deferred` runs
the queue in tests); callable from any thread, as Maya's."""

from __future__ import annotations

import threading

from maya_fake.scene import SCENE

_LOCK = threading.Lock()


def executeDeferred(fn, *args, **kwargs):  # noqa: N802 (Maya's name)
    if isinstance(fn, str):
        raise TypeError("fake executeDeferred: pass a callable (the client never sends MEL/Python text)")
    with _LOCK:
        SCENE.record("utils", "executeDeferred", (getattr(fn, "__name__", "?"),), {})
        SCENE.deferred.append((fn, args, kwargs))
