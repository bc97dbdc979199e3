"""AnimateStream's machinery: generation in a worker thread that never waits on the network, and a write
watchdog that cancels a stream whose client stopped reading.

grpc python sends each yielded message and blocks the servicer's thread until the transport takes it;
a client that never reads leaves that thread blocked forever once HTTP/2 flow control fills (a few MB).
So the job (its slot and its memory reservation) runs in its own thread and hands events over a queue:
it finishes, and frees its slot, whatever the reader does. The consumer marks the time each write
starts; `WriteWatchdog` cancels a call (`context.cancel()`, which unblocks the write) whose write has
waited longer than `--stream-write-timeout-s`.
"""

from __future__ import annotations

import contextlib
import itertools
import queue
import threading
import time
from collections.abc import Callable, Iterator

from ..proto import locomotion_pb2 as pb
from .metrics import log_event


class WriteWatchdog:
    """Cancels calls whose current write has been pending more than `timeout_s` seconds."""

    def __init__(self, timeout_s: float, on_timeout: Callable[[object], None] | None = None):
        self.timeout_s = float(timeout_s)
        self._on_timeout = on_timeout
        self._pending: dict[int, tuple[float, object]] = {}
        self._ids = itertools.count()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def _start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="write-watchdog", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        period = min(1.0, max(self.timeout_s / 4, 0.05))
        while True:
            time.sleep(period)
            now = time.monotonic()
            with self._lock:
                late = [(k, ctx) for k, (t, ctx) in self._pending.items() if now - t > self.timeout_s]
                for k, _ in late:
                    del self._pending[k]
            for _, context in late:
                log_event("stream_write_timeout", peer=context.peer(), timeout_s=self.timeout_s)  # type: ignore[attr-defined]
                if self._on_timeout:
                    self._on_timeout(context)
                context.cancel()  # type: ignore[attr-defined]

    @contextlib.contextmanager
    def writing(self, context):
        """Around one `yield` of a response stream: the call is cancelled if it lasts past the timeout."""
        with self._lock:
            key = next(self._ids)
            self._pending[key] = (time.monotonic(), context)
            self._start()
        try:
            yield
        finally:
            with self._lock:
                self._pending.pop(key, None)


def generate_in_worker(run: Callable[[Callable[[pb.Progress], None]], object]) -> Iterator[tuple]:
    """Run `run(progress)` in a daemon thread; yield ("progress", pb.Progress) while it works (stale ones
    dropped: only the newest waiting is yielded), then ("done", its result). Its exception is re-raised here."""
    events: queue.Queue = queue.Queue()

    def work() -> None:
        try:
            events.put(("done", run(lambda p: events.put(("progress", p)))))
        except BaseException as exc:  # noqa: BLE001  (handed to the consumer, which re-raises it)
            events.put(("error", exc))

    threading.Thread(target=work, name="pfnn-stream-job", daemon=True).start()
    while True:
        item = events.get()
        while item[0] == "progress" and not events.empty():
            item = events.get()  # newer news is waiting: skip this progress
        if item[0] == "error":
            raise item[1]
        yield item
        if item[0] == "done":
            return
