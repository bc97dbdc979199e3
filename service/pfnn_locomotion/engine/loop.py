"""The frame loop: every character of a phase mode steps together, one network call per mode per frame,
until each has reached the end of its path; then arrival frames are closed by one corrected re-run.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import metrics
from . import record as frame_record
from .controller import Controller
from .errors import Cancelled, RequestError
from .jump import obstacles, segment_obstacles
from .plan import build_plan
from .prepare import Prepared
from .specs import GridTerrain, Progress
from .tables import Batch
from .units import ScaledGridTerrain

# A character that has not arrived after 1.5x its planned frames (+2 s) is stopped and reported: the
# network lags its plan by a few percent at most on every benchmark scene, so this only ends a stuck one.
TIMEOUT_SLACK = 1.5
TIMEOUT_EXTRA_FRAMES = 2 * INTERNAL_FPS
# A character counts as arrived within this distance (cm) of its path's end.
ARRIVED_CM = 3.0
PROGRESS_EVERY_FRAMES = 10

Raw = dict[str, np.ndarray]  # per character: name -> [T, ...] arrays of the frame records (network size)


@dataclasses.dataclass
class LoopResult:
    raws: list[Raw]  # per character, request order
    timed_out: np.ndarray  # [n] bool
    network_seconds: float
    loop_seconds: float


# Frame records are kept in blocks of this many characters and chunks of this many frames, so a block's
# records are freed as soon as its characters are extracted (chosen: the per-frame copy then costs one slice
# per block and record field; a 256-character crowd has 16 blocks).
RECORD_BLOCK, RECORD_CHUNK = 16, 64


class Recorder:
    """Frame records of `n` characters, compact: per character block, `[RECORD_CHUNK, block, width]` chunks of
    the two packed record arrays (`record.pack`: float64 fields, the float32 network outputs)."""

    def __init__(self, n: int):
        self.bounds = [(a, min(a + RECORD_BLOCK, n)) for a in range(0, n, RECORD_BLOCK)]
        self.chunks: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in self.bounds]
        self.current: list[tuple[np.ndarray, np.ndarray]] = []  # each block's last chunk
        self.frames = 0

    def _new_chunks(self) -> None:
        """A new chunk per block (at a chunk's first frame)."""
        for (a, b), chunks in zip(self.bounds, self.chunks):
            chunks.append(
                (np.empty((RECORD_CHUNK, b - a, frame_record.F64_WIDTH)),
                 np.empty((RECORD_CHUNK, b - a, frame_record.F32_WIDTH), np.float32))
            )  # fmt: skip
        self.current = [chunks[-1] for chunks in self.chunks]

    def slot(self) -> tuple[np.ndarray, np.ndarray] | None:
        """With one block, the next frame's place in it (`Controller.step(out=...)` writes the record there;
        `commit` keeps it): no copy. None with several blocks (`append` copies each block's rows)."""
        if len(self.bounds) != 1:
            return None
        t = self.frames % RECORD_CHUNK
        if t == 0:
            self._new_chunks()
        c64, c32 = self.current[0]
        return c64[t], c32[t]

    def commit(self) -> None:
        """The frame written into `slot()` is kept."""
        self.frames += 1

    def append(self, rec: tuple[np.ndarray, np.ndarray], offset: int = 0) -> None:
        """Store one frame: rows `offset .. offset + n` of the packed record's `[B, width]` arrays."""
        t = self.frames % RECORD_CHUNK
        if t == 0:
            self._new_chunks()
        f64, f32 = rec
        for (a, b), (c64, c32) in zip(self.bounds, self.current):
            if offset == a == 0 and b == len(f64):  # the record is this block's rows exactly
                c64[t], c32[t] = f64, f32
            else:
                c64[t], c32[t] = f64[offset + a : offset + b], f32[offset + a : offset + b]
        self.frames += 1

    def take(self, j: int, lengths: np.ndarray) -> list[Raw]:
        """Block `j`'s characters as `[T, ...]` arrays (`lengths[k]` frames of character k); frees the block."""
        chunks, self.chunks[j] = self.chunks[j], []
        self.current = []  # no more frames come once blocks are taken (and the last chunks go with them)
        a, b = self.bounds[j]
        out = []
        for k in range(b - a):
            T = int(lengths[a + k])
            nc = -(-T // RECORD_CHUNK)
            parts = [
                np.concatenate([chunks[i][p][: min(RECORD_CHUNK, T - i * RECORD_CHUNK), k] for i in range(nc)])
                for p in (0, 1)
            ]
            out.append(frame_record.unpack(*parts))
        return out


class ModeRun:
    """One phase mode's characters of a request stepping together (one `controller.Lane`): indices into the
    request, its controller (until merged into a shared one), its records and when each character is done."""

    def __init__(self, network, mode: str, idx: list[int], grp: list[Prepared], loop_terrain: GridTerrain):
        self.idx = idx  # request order of the group's characters
        self.ctrl = Controller(
            network,
            mode,
            _batch(grp, loop_terrain),
            np.array([p.root_xz for p in grp]),
            np.array([p.yaw for p in grp]),
            np.array([p.local_pos for p in grp]),
            np.array([p.local_vel for p in grp]),
            np.array([p.spec.pose_cm is not None for p in grp]),
        )
        self.lane = self.ctrl.lanes[0]
        self.records = Recorder(len(grp))
        self.plan_len = np.array([p.plan.frames for p in grp])  # [B] int, planned frames
        # [B] int, the frame at which a character is stopped (timeout)
        self.limit = (self.plan_len * TIMEOUT_SLACK).astype(int) + TIMEOUT_EXTRA_FRAMES
        self.end = np.array([p.path.length for p in grp])  # [B] path length (cm)
        # [B] bool: a turn in place after arriving may step off the end a little: done when the plan is.
        self.turns_at_end = np.array([p.directing is not None and p.directing.end is not None for p in grp])
        # the first frame at which someone's plan may have ended (its clock at its last frame) or times out
        self.first_event = int(min(self.limit.min(), (self.plan_len - 1).min()))
        self.done_at = np.full(len(grp), -1)  # [B] int, frames run, -1 while running
        self.left = len(grp)  # characters still running
        self.finished = np.zeros(len(grp), bool)  # [B] bool, arrived (not timed out)
        self.frame = 0

    @property
    def running(self) -> bool:
        return self.left > 0

    def step_alone(self) -> None:
        """Step this lane's own controller (no other lane's rows in it) and keep the frame: the record written in
        place where one block holds the lane (`Recorder.slot`), else copied."""
        slot = self.records.slot()
        if slot is not None:
            self.ctrl.step(slot)
            self.observe(self.ctrl, 0, None)
        else:  # several record blocks: the controller's own buffers, copied out by `observe`
            self.observe(self.ctrl, 0, self.ctrl.step(self.ctrl.record_buffers()))

    def observe(self, ctrl: Controller, a: int, rec: tuple[np.ndarray, np.ndarray] | None) -> None:
        """After a step of `ctrl`, whose rows `a ..` are this lane's: keep the record (None: the step wrote it
        into `records.slot()`), mark who is done."""
        if rec is None:
            self.records.commit()
        else:
            self.records.append(rec, a)
        b = a + len(self.idx)
        if self.frame + 1 < self.first_event:
            # the plan clock advances at most a frame per frame: nobody's plan has ended, nobody times out
            self.frame += 1
            return
        # Done when the plan has ended and it arrived, or it turned after arriving, or it stands (a
        # standing root cannot move any more: the clock waited for it before the stand came in).
        tau = ctrl.tau[a:b]
        standing = ctrl.gait_now[a:b, 0] >= 0.999
        arrived = (ctrl.progress[a:b] >= self.end - ARRIVED_CM) | self.turns_at_end | standing
        finished = (tau >= self.plan_len - 1) & arrived
        newly = (self.done_at < 0) & (finished | (self.frame + 1 >= self.limit))
        self.finished |= newly & finished
        self.done_at[newly] = self.frame + 1
        running = self.done_at < 0
        self.left = int(running.sum())
        self.frame += 1
        if self.left:
            # the next frame at which someone still running may have reached its plan's last frame (its clock
            # advances at most a frame per frame) or times out: no check is needed before it
            reach = self.frame + np.maximum(self.plan_len - 1 - tau, 0.0)
            self.first_event = int(np.minimum(reach, self.limit)[running].min())


def mode_runs(network, prepared: list[Prepared], loop_terrain: GridTerrain) -> list[ModeRun]:
    """The request's characters as one lane per phase mode (per network key: constant mode on its route)."""
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(prepared):
        groups.setdefault(p.network_key, []).append(i)
    return [ModeRun(network, mode, idx, [prepared[i] for i in idx], loop_terrain) for mode, idx in groups.items()]


def collect(runs: list[ModeRun], n_total: int, loop_seconds: float) -> LoopResult:
    """Per-character raw records in request order (each record block freed as it is extracted)."""
    raws: list[Raw] = [{} for _ in range(n_total)]  # every slot is filled below (the groups partition the batch)
    timed_out = np.zeros(n_total, bool)
    for r in runs:
        for j, (a, _) in enumerate(r.records.bounds):
            for k, raw in enumerate(r.records.take(j, r.done_at), a):
                raws[r.idx[k]] = raw
        for k, i in enumerate(r.idx):
            timed_out[i] = not r.finished[k]
    return LoopResult(raws, timed_out, sum(r.lane.network_seconds for r in runs), loop_seconds)


def _batch(group: list[Prepared], loop_terrain: GridTerrain) -> Batch:
    """Paths and plans of a group padded to one batch (complex ground-plane points)."""
    M = max(len(p.path.s) for p in group)
    P = max(p.plan.frames for p in group)
    B = len(group)
    pxz, pdir = np.zeros((B, M), complex), np.zeros((B, M), complex)
    pd, pg, pgain = np.zeros((B, P)), np.zeros((B, P, 6)), np.ones((B, P))
    for i, p in enumerate(group):
        n, t = len(p.path.s), p.plan.frames
        c_xz = p.path.xz @ np.array([1.0, 1j])
        c_dir = p.path.tangent @ np.array([1.0, 1j])
        pxz[i, :n], pxz[i, n:] = c_xz, c_xz[-1]
        pdir[i, :n], pdir[i, n:] = c_dir, c_dir[-1]
        pd[i, :t], pd[i, t:] = p.plan.distance_cm, p.plan.distance_cm[-1]
        pg[i, :t], pg[i, t:] = p.plan.gait, p.plan.gait[-1]
        pgain[i, :t] = p.plan.show_gain
    stops = None
    if any(p.plan.stop_idx is not None for p in group):
        stops = np.zeros((B, P), np.int64)
        for i, p in enumerate(group):
            t, last = p.plan.frames, len(p.path.s) - 1
            src = p.plan.stop_idx if p.plan.stop_idx is not None else np.full(t, last)
            stops[i, :t], stops[i, t:] = src, last
    facing = None
    if any(p.plan.facing is not None for p in group):
        ka, kb = np.zeros((B, P), np.int8), np.zeros((B, P), np.int8)
        pa, pb, fw = np.zeros((B, P), complex), np.zeros((B, P), complex), np.zeros((B, P))
        for i, p in enumerate(group):
            f, t = p.plan.facing, p.plan.frames
            if f is None:
                continue
            for dst, src in ((ka, f.kind_a), (pa, f.param_a), (kb, f.kind_b), (pb, f.param_b), (fw, f.w)):
                dst[i, :t], dst[i, t:] = src, src[-1]
        facing = (ka, pa, kb, pb, fw)
    return Batch(
        path_xz=pxz,
        path_dir=pdir,
        path_spacing=np.array([p.path.spacing for p in group]),
        path_n=np.array([len(p.path.s) for p in group]),
        plan_dist=pd,
        plan_gait=pg,
        plan_gain=pgain,
        plan_len=np.array([p.plan.frames for p in group]),
        terrain=ScaledGridTerrain(loop_terrain, np.array([p.spec.scale for p in group])),
        facing=facing,
        plan_stop=stops,
        jumps=obstacles([segment_obstacles(p.segments, p.spec.segments, p.spec.scale) for p in group]),
    )


def run(
    network,
    prepared: list[Prepared],
    loop_terrain: GridTerrain,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> LoopResult:
    """Step every mode group together until each character has finished; per-character raw records."""
    runs = mode_runs(network, prepared, loop_terrain)
    frame = 0
    estimate = max(p.plan.frames for p in prepared)
    step_t = 0.0
    n_total = len(prepared)
    live = [r for r in runs if r.running]
    perf = time.perf_counter
    while live:
        if cancel is not None and cancel():
            raise Cancelled("cancelled")
        t0 = perf()
        for r in live:
            r.step_alone()
        step_t += perf() - t0
        if len(live) == 1:
            if not live[0].running:
                live = []
        else:
            live = [r for r in live if r.running]
        frame += 1
        if progress is not None and frame % PROGRESS_EVERY_FRAMES == 0:
            done = sum(len(r.idx) - r.left for r in runs)
            progress(Progress(frame, max(estimate, frame), done, n_total))
    if progress is not None:
        progress(Progress(frame, frame, n_total, n_total))
    return collect(runs, n_total, step_t)


def refine_arrivals(
    network,
    prepared: list[Prepared],
    first: LoopResult,
    loop_terrain: GridTerrain,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    runner: Callable[..., LoopResult] | None = None,
) -> LoopResult:
    """Characters with arrival frames: measure when the root really crossed each constrained segment
    end, move the plan's targets by the miss (the network answers a plan a frame or two early or late
    around gait changes), and run those characters once more. Deterministic, one pass."""
    redo = []
    for i, p in enumerate(prepared):
        constrained = [(sg, sg.arrival_frame_60) for sg in p.segments if sg.arrival_frame_60 is not None]
        if not constrained or first.timed_out[i]:
            continue
        root = np.stack([first.raws[i]["root"].real, first.raws[i]["root"].imag], -1)
        along = metrics.distance_along_path(root, p.path.xz)
        misses: dict[int, float] = {}
        targets: dict[int, float] = {}  # segment index -> its arrival frame, as planned
        for sg, target in constrained:
            crossed = metrics.crossing_frame(along, sg.end_cm)
            misses[sg.index] = (len(along) if crossed is None else crossed) - target
            targets[sg.index] = target
        if max(abs(m) for m in misses.values()) <= 0.5:
            continue
        shifted = [
            dataclasses.replace(sg, arrival_frame_60=targets[sg.index] - misses[sg.index]) if sg.index in misses else sg
            for sg in p.segments
        ]
        try:
            settle = int(round(p.spec.settle_seconds * INTERNAL_FPS))
            plan = build_plan(p.path, shifted, settle, "", directing=p.directing)
        except RequestError:
            continue  # the corrected target is outside the gaits' range: keep the first result
        redo.append((i, dataclasses.replace(p, plan=plan, segments=shifted)))
    if not redo:
        return first
    again = (runner or run)(network, [p for _, p in redo], loop_terrain, progress, cancel)
    raws, timed_out = list(first.raws), np.array(first.timed_out)
    for (i, _), raw, t in zip(redo, again.raws, again.timed_out):
        raws[i], timed_out[i] = raw, t
    return LoopResult(
        raws, timed_out, first.network_seconds + again.network_seconds, first.loop_seconds + again.loop_seconds
    )
