"""Live updates, pure Python: with the window's "Live" ticked, a change of the path curve, a facing target, the
terrain or a gait row re-animates the character in the background. `changed()` (from the scriptJobs `ui`
installs) restarts a 150 ms debounce timer; when it fires, `flush` runs on Maya's main thread (through `defer`,
Maya's `maya.utils.executeDeferred`): it cancels the request in flight, reads the scene into a request and
starts a worker thread for the server call; the worker hands the result back through `defer` to `apply`,
which keys it on the main thread in one undo chunk. A request equal to the last one applied is not sent, and
a result overtaken by a later edit is dropped. A PFNN timing bookmark the artist moved (its scriptJob from
`live_marks.watch`) sets its row's arrival in `flush`; when that update fails, the rows (`set_rows`) and the
bookmarks go back. Nothing here blocks Maya's UI: only reading the scene and keying run on its thread. Tests
call `changed`, `flush` and the deferred `apply` directly.
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections.abc import Callable

from pfnn_locomotion.client.skeleton import SkeletonDef

from . import live_marks, scene_read, workflow
from .errors import UserError
from .settings import Settings

DEBOUNCE_S = 0.15


class Job:
    """One server call on a worker thread; `cancel()` stops it at the server's next event."""

    def __init__(self, settings: Settings, prepared: workflow.Prepared, key: str):
        self.settings, self.prepared, self.key = settings, prepared, key
        self.response = None
        self.error: UserError | None = None
        self.cancelled = threading.Event()
        self.thread: threading.Thread | None = None

    def run(self) -> None:
        try:
            with workflow.client_for(self.settings) as client:
                self.response = workflow.call_server(
                    client, self.prepared, cancel=self.cancelled.is_set, server=self.settings.server
                )
        except UserError as err:
            self.error = err
        except Exception as err:  # noqa: BLE001 -- a worker never raises into Maya: the window shows it
            self.error = UserError(f"live update failed: {err}")


class Live:
    """The live updater of one window: `read_settings()` gives its current fields, `defer(fn, *args)` runs
    `fn` on Maya's main thread, `set_rows(rows)` shows retimed gait rows in the window."""

    def __init__(
        self,
        read_settings: Callable[[], Settings],
        defer: Callable,
        delay_s: float = DEBOUNCE_S,
        set_rows: Callable[[list], None] | None = None,
    ):
        self.read_settings, self.defer, self.delay_s, self.set_rows = read_settings, defer, delay_s, set_rows
        self.retimed: tuple[list, list] | None = None  # (rows before, bookmarks moved) of an update in flight
        self.timer: threading.Timer | None = None
        self.job: Job | None = None
        self.applied_key = ""
        self.message = ""
        self.outcome: workflow.Outcome | None = None
        self.on_done: Callable[[Live], None] | None = None  # the window's status line

    def changed(self, *_args) -> None:
        """A watched input changed: (re)start the debounce; `flush` follows `delay_s` after the last change."""
        if self.timer is not None:
            self.timer.cancel()
        self.timer = threading.Timer(self.delay_s, self.defer, args=(self.flush,))
        self.timer.daemon = True
        self.timer.start()

    def flush(self) -> bool:
        """(Main thread) cancel the call in flight and start one for the scene as it is now. False when the
        scene cannot make a request (the reason in `message`) or it equals the last one applied."""
        self.timer = None
        if self.job is not None:
            self.job.cancelled.set()
            self.job = None
        settings = self.read_settings()
        rows, moved = live_marks.retimed_rows(settings.gait_rows)
        if moved:  # a timing bookmark was dragged: its row arrives there (the window shows it)
            self.retimed = self.retimed or (list(settings.gait_rows), moved)
            settings = dataclasses.replace(settings, gait_rows=rows)
            if self.set_rows is not None:
                self.set_rows(rows)
        try:
            units = scene_read.read_units()
            start = units.playback_start if settings.start_frame is None else float(settings.start_frame)
            info = workflow.SERVER_INFO.get(settings.server)
            prepared = workflow.build_request(settings, SkeletonDef.bundled(), info, units, start)
        except UserError as err:
            self.message = f"live: nothing changed: {err}"
            self._put_back()
            return False
        probe = type(prepared.request)()
        probe.CopyFrom(prepared.request)
        del probe.characters[0].joint_positions_cm[:]  # the keyed pose moves with every apply: not an edit
        key = hashlib.sha256(probe.SerializeToString(deterministic=True)).hexdigest()
        if key == self.applied_key:
            return False
        job = self.job = Job(settings, prepared, key)

        def work():
            job.run()
            self.defer(self.apply, job)

        job.thread = threading.Thread(target=work, name="pfnn-live", daemon=True)
        job.thread.start()
        return True

    def apply(self, job: Job) -> bool:
        """(Main thread) key a finished job's result in one undo chunk, unless a later edit overtook it."""
        if job is not self.job or job.cancelled.is_set():
            return False
        self.job = None
        if job.error is not None or job.response is None:
            self.message = f"live: nothing changed: {job.error}"
            done = False
        else:
            try:
                self.outcome = workflow.apply_result(job.settings, job.prepared, job.response)
                self.applied_key, self.message, done = job.key, f"live: keyed {self.outcome.frames} frames", True
            except UserError as err:
                self.message, done = f"live: nothing changed: {err}", False
        if done:
            self.retimed = None
        else:
            self._put_back()
        if self.on_done is not None:
            self.on_done(self)
        return done

    def _put_back(self) -> None:
        """A retimed update failed: the bookmarks and the rows as they were."""
        if self.retimed is None:
            return
        rows, moved = self.retimed
        self.retimed = None
        live_marks.put_back(moved)
        if self.set_rows is not None:
            self.set_rows(rows)

    def stop(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None
        if self.job is not None:
            self.job.cancelled.set()
            self.job = None
