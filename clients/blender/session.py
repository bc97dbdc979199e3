"""Talking to the server from a DCC without blocking it: cached connections (skeleton, server info and
uploaded terrains per server) and an animate job that runs the streaming call on a worker thread or,
for scripts and headless tests, synchronously on the caller's -- the same code either way.
No bpy here: the operator polls a job and applies its result on Blender's main thread."""

from __future__ import annotations

import hashlib
import threading
import time

from ._deps import SkeletonDef, contract, errors, pb2, remote

SETTINGS_HINT = "Preferences > Add-ons > PFNN Locomotion"


def explain(err: BaseException, target: str) -> str:
    """A message for the artist: what went wrong and what to do (the contract's wording, the field the
    server named as data)."""
    return errors.explain_error(err, target, SETTINGS_HINT)


class Connection:
    """One server: a `LocomotionClient` plus what is worth asking only once (skeleton, server info,
    terrain ids by content hash). The client is made on first use, so that a refusal to send the token
    in clear (`InsecureTokenError`) is raised by the call that needed it and reported, not by the panel."""

    def __init__(
        self, target: str, token: str | None = None, tls=None, retries: int = 2, allow_insecure_token: bool = False
    ):
        self.target = target
        self._client_args = dict(
            token=token or None,
            tls=tls or None,
            retries=retries,
            backoff_s=0.2,
            allow_insecure_token=allow_insecure_token,
        )
        self._client: remote.LocomotionClient | None = None
        self._skeleton = None
        self._info = None
        self._terrain_ids: dict[str, str] = {}
        self.uploads = 0

    @property
    def client(self):
        """The LocomotionClient; InsecureTokenError when the settings would send the token in clear."""
        if self._client is None:
            self._client = remote.LocomotionClient(self.target, **self._client_args)
        return self._client

    def skeleton(self, timeout: float = 10.0) -> SkeletonDef:
        if self._skeleton is None:
            self._skeleton = SkeletonDef.from_message(self.client.skeleton(timeout=timeout))
        return self._skeleton

    def server_info(self, timeout: float = 10.0):
        if self._info is None:
            self._info = self.client.server_info(timeout=timeout)
        return self._info

    def cached_info(self):
        """The server's `ServerInfo` if it was asked already (a run or 'Check Server'), else None: what
        the panel and the request use before any call, falling back to the contract's values."""
        return self._info

    def terrain_reference(self, terrain):
        """`terrain` uploaded once per content hash; returns a Terrain that references it."""
        key = contract.terrain_id(terrain.SerializeToString(deterministic=True))
        if key not in self._terrain_ids:
            self._terrain_ids[key] = self.client.put_terrain(terrain).terrain_id
            self.uploads += 1
        return pb2.Terrain(terrain_id=self._terrain_ids[key])

    def plan(self, request, timeout: float = 10.0):
        """The server's plan of `request` (PlanAnimate: frame counts, segment frames, arrival ranges)."""
        return self.client.plan(request, timeout=timeout)

    def demo_mesh(self, timeout: float = 20.0):
        """The server's demo character mesh (`DemoMesh`); RemoteError NOT_FOUND when it has none."""
        return self.client.demo_mesh(timeout=timeout)

    def close(self):
        if self._client is not None:
            self._client.close()


def request_key(request) -> str:
    """A short content hash of a request (what the panel's cached estimate is for)."""
    return hashlib.sha256(request.SerializeToString(deterministic=True)).hexdigest()[:16]


_connections: dict[tuple, Connection] = {}


def connection(target: str, token: str | None = None, tls=None, allow_insecure_token: bool = False) -> Connection:
    """The cached connection for these settings (a new one when any of them changed)."""
    key = (target, token or None, tls or None, bool(allow_insecure_token))
    if key not in _connections:
        _connections[key] = Connection(target, token, tls, allow_insecure_token=bool(allow_insecure_token))
    return _connections[key]


def close_all():
    for c in _connections.values():
        c.close()
    _connections.clear()


class AnimateJob:
    """One animate call: uploads the terrain (once per content), streams the request with progress, and
    keeps the result or the error. `run()` blocks; `start()` runs it on a daemon thread; `cancel()` stops
    the call at the next event from the server. `live`: a live update, which leaves out the PlanAnimate
    asked first for the panel's estimate and the progress stream (one cancellable unary call), the quickest
    way from an edit to keys."""

    def __init__(self, conn: Connection, request, terrain=None, live: bool = False, ask_plan: bool = True):
        self.conn = conn
        self.live = live
        self.ask_plan = ask_plan and not live  # a crowd's delays come in its results' quality reports
        self.request = request
        self.terrain = terrain
        self.frames_done = 0
        self.frames_total = 0
        self.fraction = 0.0  # of the whole job, as the stream last said (planning avoidance, then frames)
        self.status = "starting"  # what the stream last said, for the panel and the status bar
        self.response = None
        self.plan = None  # the server's PlanAnimate answer, asked before animating (the panel's estimate)
        self.skeleton = None
        self.error: BaseException | None = None
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def cancel(self):
        self._cancel.set()

    def _progress(self, p):
        self.frames_done, self.frames_total = p.frames_done, p.frames_total
        self.fraction, self.status = contract.progress_line(p)

    def run(self):
        try:
            self.skeleton = self.conn.skeleton()
            self.conn.server_info()  # cached: the panel's frame estimate uses its gait speeds from now on
            if self.terrain is not None:
                self.request.terrain.CopyFrom(self.conn.terrain_reference(self.terrain))
            if self._cancel.is_set():
                raise remote.RemoteError("CANCELLED", "cancelled by the artist")
            if self.ask_plan:
                self.plan = self.conn.plan(self.request)
            progress = None if self.live else self._progress
            self.response = self.conn.client.animate(self.request, progress=progress, cancel=self._cancel.is_set)
        except Exception as err:  # noqa: BLE001 -- every failure becomes a report, never a traceback
            self.error = err
        finally:
            self._done.set()
        return self

    def start(self):
        self._thread = threading.Thread(target=self.run, name="pfnn-animate", daemon=True)
        self._thread.start()
        return self

    def wait(self, timeout=None) -> bool:
        return self._done.wait(timeout)

    def message(self) -> str:
        return explain(self.error, self.conn.target) if self.error is not None else ""


def modal_step(job: AnimateJob, event_type: str, event_value: str) -> str:
    """What a modal operator polling `job` does with one UI event: "pass" it on, "wait" (keep running:
    redraw the progress), or "finish" (the job is done: apply or report). Esc cancels the job; the
    operator then waits for the call to stop, so the scene is only touched once, by "finish"."""
    if event_type == "ESC":
        if event_value == "PRESS":
            job.cancel()
        return "wait"
    if event_type != "TIMER":
        return "pass"
    return "finish" if job.done else "wait"


class Debouncer:
    """Live updates' timing: `changed()` on every edit; `due()` is True once, `delay_s` after the last one."""

    def __init__(self, delay_s: float = 0.15, clock=time.monotonic):
        self.delay_s = delay_s
        self.clock = clock
        self.last_change: float | None = None

    def changed(self) -> None:
        self.last_change = self.clock()

    @property
    def pending(self) -> bool:
        return self.last_change is not None

    def due(self) -> bool:
        if self.last_change is None or self.clock() - self.last_change < self.delay_s:
            return False
        self.last_change = None
        return True
