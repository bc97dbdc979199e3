"""Continuous batching: one thread steps the frame loops of every running job in shared batches.

`Scheduler.run` has `loop.run`'s signature, so `Engine.animate(..., runner=scheduler.run)` puts a job's
characters into the shared batches instead of stepping them in the caller's thread. A job's lanes (one per
phase mode, `loop.ModeRun`) join a batch at the next frame boundary and leave it when all their characters
are done; the caller's thread waits, forwards progress, checks its own `cancel()` (the scheduler drops a
cancelled job's lanes at the next boundary) and then post-processes its own results while the scheduler
goes on stepping the others (the network calls and the post-processing overlap on two cores).

Identical results: every controller operation is per row or per lane (`lanes.py`), and the network calls
are shared by lanes only where a row's bits never depend on the rest of the call (int8: lanes needing the same
model share one session call; float32: one call per lane), so a job's numbers are byte-identical to the same
job run alone (`loop.run`).

Fairness: jobs of at most `SMALL_JOB_CHARACTERS` characters share one batch per mode (their Python work per
frame is paid once for all of them); a larger job gets a batch of its own. The scheduler always steps the
batch with the least virtual time, which grows by each step's seconds over the number of jobs in the
batch (small jobs weighted `SMALL_WEIGHT` times): a small request arriving during a large one gets most of
the stepping time instead of waiting for the large one to end, and the large one still advances.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Callable

from . import loop
from .controller import Controller
from .errors import Cancelled
from .prepare import Prepared
from .specs import GridTerrain, Progress
from .together import (
    FINISH_AHEAD_FRAMES,
    FINISH_CHARACTERS,
    FINISH_GATHER_SECONDS,
    GATHER_SECONDS,
    LINGER_SECONDS,
    Arrival,
    FinishGroup,
    JobRunner,
    finish_together,
    terrain_key,
)

# Jobs up to this many characters share a batch (per mode); chosen: a batch of 8 single characters is what
# the concurrency benchmark sends, and above a few dozen characters a job's own batch is already wide.
SMALL_JOB_CHARACTERS = 16
# A small jobs' batch counts each of its jobs this many times in the time shares: a small request arriving during
# a large one gets 4/5 of the stepping time (its latency is what an artist waits on; the large one slows by
# a fifth at most). Measured with equal shares (weight 1): the small request took 4.5x its lone time beside a
# 128-character one, the large one's post-processing competing for the cores as well.
SMALL_WEIGHT = 4.0
POLL_SECONDS = 0.02  # the caller checks cancel() and forwards progress this often


@dataclasses.dataclass(eq=False)
class _Job:
    runs: list[loop.ModeRun]
    n_total: int
    estimate: int  # planned frames of the longest character
    done: threading.Event = dataclasses.field(default_factory=threading.Event)
    cancelled: bool = False
    error: BaseException | None = None
    step_seconds: float = 0.0
    progress: Progress | None = None

    @property
    def small(self) -> bool:
        return self.n_total <= SMALL_JOB_CHARACTERS


@dataclasses.dataclass(eq=False)
class _Batch:
    """Lanes of one mode stepping together: `members[k]` owns the rows of `ctrl.lanes[k]`."""

    ctrl: Controller
    members: list[tuple[_Job, loop.ModeRun]]
    vtime: float
    small: bool

    def offsets(self) -> list[int]:
        return [a for a, _ in self.ctrl.bounds]

    def jobs(self) -> int:
        return len({id(j) for j, _ in self.members})


class Scheduler:
    """The shared frame loop. Thread-safe; its thread starts with the first job and idles when none runs."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._incoming: list[_Job] = []
        self._batches: list[_Batch] = []
        self._thread: threading.Thread | None = None
        self._arrivals: set[Arrival] = set()  # announced jobs (`arriving`) not ended yet
        self._finishing: dict[tuple, FinishGroup] = {}  # open finish groups by (engine, terrain)
        self._waiting: list[_Job] = []  # small jobs held at the door until those arriving with them came (_held)
        self._waiting_since = 0.0
        self._last_announced = 0.0  # time.monotonic() of the latest announcement (or unannounced job's coming)
        self._cancelled = False  # some job was cancelled since the loop last dropped cancelled lanes
        self.widest = 0  # most lanes a batch has held (for tests and metrics)
        self.shared_steps = 0  # steps whose network calls served several lanes at once (for tests and metrics)
        self.gathered = 0  # most small jobs admitted at one frame boundary (for tests and metrics)
        self.finished_together = 0  # most jobs post-processed in one block (for tests and metrics)

    @property
    def stepping(self) -> int:
        """Batches stepping now (for tests and metrics)."""
        return len(self._batches)

    def run(
        self,
        network,
        prepared: list[Prepared],
        loop_terrain: GridTerrain,
        progress: Callable[[Progress], None] | None = None,
        cancel: Callable[[], bool] | None = None,
        arrival: Arrival | None = None,
    ) -> loop.LoopResult:
        """`loop.run`, stepped in the shared batches; blocks until the job's characters are all done.
        `arrival`: the job's announcement (`arriving`), withdrawn now that the job is here."""
        job = _Job(loop.mode_runs(network, prepared, loop_terrain), len(prepared), max(p.plan.frames for p in prepared))
        with self._cond:
            if arrival is not None:
                arrival.here, arrival.job = True, job
            else:
                self._last_announced = time.monotonic()
            self._incoming.append(job)
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="pfnn-scheduler", daemon=True)
                self._thread.start()
            self._cond.notify_all()
        sent = None
        while not job.done.wait(POLL_SECONDS):
            if cancel is not None and cancel():
                with self._cond:
                    job.cancelled = self._cancelled = True
                raise Cancelled("cancelled")
            if progress is not None and job.progress is not None and job.progress is not sent:
                sent = job.progress
                progress(sent)
        if job.error is not None:
            raise job.error
        frames = max(r.frame for r in job.runs)
        if progress is not None:
            progress(Progress(frames, frames, job.n_total, job.n_total))
        return loop.collect(job.runs, job.n_total, job.step_seconds)

    @contextlib.contextmanager
    def arriving(self):
        """Announce a job for the block's duration (a whole `Engine.animate`): yields its `JobRunner`. Small jobs
        that reach `run` wait for announced ones still being prepared (`_held`), and a job's post-processing
        waits for others ending about now (`finish`)."""
        token = Arrival(time.monotonic())
        with self._cond:
            self._arrivals.add(token)
            self._last_announced = max(self._last_announced, token.since)
        try:
            yield JobRunner(self, token)
        finally:
            with self._cond:
                self._arrivals.discard(token)
                self._cond.notify_all()

    def _held(self) -> float:
        """Seconds the small jobs that came hold their admission for (0: admit them now). Jobs announced
        (`arriving`) but not here yet hold it, up to `GATHER_SECONDS` after the first came; once two or more
        came, so does `LINGER_SECONDS` after the latest announcement (the next caller may not have announced its
        job yet; counted from the announcements, not from the jobs' coming, which follows each announcement by
        its validation, planning and controller: 8 concurrent walkers in-process announced over 1-6 ms and were
        here by 13-20 ms, so they stepped from 27-36 ms instead of 40-47). Called holding `_cond`."""
        if not self._waiting:
            return 0.0
        now = time.monotonic()
        coming = (a.since + GATHER_SECONDS for a in self._arrivals if not a.here)
        held = min(self._waiting_since + GATHER_SECONDS, max(coming, default=0.0))
        if len(self._waiting) > 1:
            held = max(held, min(self._last_announced + LINGER_SECONDS, self._waiting_since + GATHER_SECONDS))
        return max(0.0, held - now)

    def finish(
        self, arrival: Arrival, engine, prepared: list[Prepared], done: loop.LoopResult, spec, avoidance=None
    ) -> list:
        """`engine.finish(prepared, done, spec, avoidance)`, run once for this job and the small jobs on the same
        terrain that come within `FINISH_GATHER_SECONDS` while announced ones are ending (`_ending_soon`). A job
        avoidance ran for finishes alone: its report's yield delays are by its own character indices."""
        n = len(prepared)
        key = (id(engine), terrain_key(spec.terrain))
        with self._cond:
            arrival.finishing = True
            group = self._finishing.get(key)
            if n > FINISH_CHARACTERS or avoidance is not None:
                group = None
            elif group is not None and group.characters + n <= FINISH_CHARACTERS:
                k = len(group.members)
                group.members.append((arrival, prepared, done, spec))
                group.characters += n
                self._cond.notify_all()
            else:
                k, group = 0, FinishGroup(key, [(arrival, prepared, done, spec)], n)
                self._finishing[key] = group
        if group is None:
            return engine.finish(prepared, done, spec, avoidance, workers=self._finish_workers())
        if k:  # the first one's thread finishes the group
            group.ready.wait()
            return engine.finish(prepared, done, spec) if group.motions is None else group.motions[k]
        deadline = time.monotonic() + FINISH_GATHER_SECONDS
        with self._cond:
            while group.characters < FINISH_CHARACTERS and self._ending_soon():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    break
                self._cond.wait(min(left, 0.005))
            self.finished_together = max(self.finished_together, len(group.members))
            if self._finishing.get(key) is group:
                del self._finishing[key]
        try:
            group.motions = finish_together(engine, group.members, self._finish_workers())
        except Exception:  # noqa: BLE001  (then each job finishes alone: its own error, never another's)
            group.motions = None
        finally:
            group.ready.set()
        return engine.finish(prepared, done, spec) if group.motions is None else group.motions[0]

    def _finish_workers(self) -> int | None:
        """A job's finish runs on one thread while other jobs step (the scheduler's thread needs the second core),
        else on the engine's default (`engine.finish_workers`)."""
        with self._cond:
            busy = bool(self._batches or self._incoming or self._waiting)
        return 1 if busy else None

    def _ending_soon(self) -> bool:
        """Some announced small job, not post-processing yet, has ended its frame loop or will within
        `FINISH_AHEAD_FRAMES` planned frames. Called holding `_cond`."""
        for a in self._arrivals:
            job = a.job
            if a.finishing or job is None or not job.small or job.cancelled:
                continue
            if job.done.is_set() or max(r.frame for r in job.runs) >= job.estimate - FINISH_AHEAD_FRAMES:
                return True
        return False

    # --- the scheduler's thread ---------------------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._cond:
                while not self._incoming and not self._batches and not self._waiting:
                    self._cond.wait()
                incoming, self._incoming = self._incoming, []
                admit = self._intake(incoming, time.monotonic())
                if not self._held():  # small jobs that came together join at one frame boundary (same phases)
                    self.gathered = max(self.gathered, len(self._waiting))
                    admit += self._waiting
                    self._waiting = []
                elif not self._batches and not admit:
                    self._cond.wait(self._held())
                    continue
                drop, self._cancelled = self._cancelled, False
            self._admit([job for job in admit if not job.cancelled])
            if drop:
                self._drop_cancelled()
            if not self._batches:
                continue
            batch = min(self._batches, key=lambda b: b.vtime)
            try:
                self._step(batch)
                while self._alone(batch):  # no lock per frame while nothing else can happen (a tenth of a lone step)
                    self._step(batch)
            except BaseException as exc:  # noqa: BLE001  (handed to every job of the batch, which re-raise it)
                for job, _ in batch.members:
                    job.error = exc
                    job.done.set()
                self._batches.remove(batch)

    def _intake(self, incoming: list, now: float) -> list:
        """The small jobs of `incoming` (come at `now`) wait at the door (`_held`); the others, returned, are admitted
        at once. Called holding `_cond`."""
        for job in incoming:
            if job.small:
                self._waiting_since = self._waiting_since if self._waiting else now
                self._waiting.append(job)
        return [job for job in incoming if not job.small]

    def _alone(self, batch: _Batch) -> bool:
        """`batch` is the only one, and no job came, waits at the door or was cancelled: it steps again at once.
        Read without the lock (each read is atomic; one that is a frame late only delays a join by a frame)."""
        batches = self._batches
        return (
            len(batches) == 1
            and batches[0] is batch
            and not self._incoming
            and not self._waiting
            and not self._cancelled
        )

    def _admit(self, jobs: list[_Job]) -> None:
        """The jobs' lanes join a batch of their mode (the shared small one) or a new one of their own; a shared
        batch merges all its newcomers at once (one `Controller.merge`, the same arrays as one per job: eight
        walkers joining together took 2.9-4.6 ms as seven merges, 1.4-2.7 as one)."""
        if not jobs:
            return
        start = min((b.vtime for b in self._batches), default=0.0)
        joining: dict[int, tuple[_Batch, list]] = {}
        for job in jobs:
            for run in job.runs:
                shared = None
                if job.small:
                    shared = next((b for b in self._batches if b.small and b.ctrl.mode == run.ctrl.mode), None)
                if shared is None:
                    self._batches.append(_Batch(run.ctrl, [(job, run)], start, job.small))
                else:
                    joining.setdefault(id(shared), (shared, []))[1].append((job, run))
        for shared, new in joining.values():
            shared.ctrl = Controller.merge([shared.ctrl] + [run.ctrl for _, run in new])
            shared.members += new
            self.widest = max(self.widest, len(shared.members))
            for _, r in shared.members:
                r.ctrl = shared.ctrl  # the lone controllers' state now lives in the shared one

    def _step(self, batch: _Batch) -> None:
        t0 = time.perf_counter()
        if len(batch.ctrl.lanes) > 1 and getattr(batch.ctrl.net, "rows_independent", False):
            self.shared_steps += 1
        if len(batch.members) == 1:  # a lone lane steps as in `loop.run` (its controller is the batch's)
            batch.members[0][1].step_alone()
        else:
            rec = batch.ctrl.step(batch.ctrl.record_buffers())  # reused: each lane's observe copies its rows
            for (_job, run), a in zip(batch.members, batch.offsets()):
                run.observe(batch.ctrl, a, rec)
            del rec
        elapsed = time.perf_counter() - t0
        batch.vtime += elapsed / (batch.jobs() * (SMALL_WEIGHT if batch.small else 1.0))
        ended = False
        for job, run in batch.members:
            job.step_seconds += elapsed  # a job has one lane per mode, a batch is of one mode
            ended = ended or not run.running
            if run.frame % loop.PROGRESS_EVERY_FRAMES == 0 or not run.running:  # as often as loop.run tells it
                frames = max(r.frame for r in job.runs)
                done = sum(len(r.idx) - r.left for r in job.runs)
                job.progress = Progress(frames, max(job.estimate, frames), done, job.n_total)
        if ended:
            self._regroup(batch, lambda job, run: run.running)

    def _drop_cancelled(self) -> None:
        for batch in list(self._batches):
            if any(job.cancelled for job, _ in batch.members):
                self._regroup(batch, lambda job, run: not job.cancelled)

    def _regroup(self, batch: _Batch, keep: Callable[[_Job, loop.ModeRun], bool]) -> None:
        """Lanes for which `keep` is False leave the batch; a job whose lanes have all ended is done."""
        parts = batch.ctrl.split()
        kept = [(m, c) for m, c in zip(batch.members, parts) if keep(*m)]
        for job, run in batch.members:
            if not keep(job, run) and not job.cancelled and not any(r.running for r in job.runs):
                job.done.set()
        if not kept:
            self._batches.remove(batch)
            return
        batch.members = [m for m, _ in kept]
        batch.ctrl = Controller.merge([c for _, c in kept])
        for _, run in batch.members:
            run.ctrl = batch.ctrl
