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
from .controller import Batch, Controller
from .errors import Cancelled, RequestError
from .jump import obstacles, segment_obstacles
from .plan import build_plan
from .prepare import Prepared
from .specs import GridTerrain, Progress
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
class _ModeRun:
    """One phase mode's characters stepping together: indices into the request, the controller, its records."""

    idx: list[int]  # request order of the group's characters
    ctrl: Controller
    records: list[dict[str, np.ndarray]]  # one per frame: name -> [B, ...] (network size)
    plan_len: np.ndarray  # [B] int, planned frames
    limit: np.ndarray  # [B] int, the frame at which a character is stopped (timeout)
    end: np.ndarray  # [B] path length (cm)
    turns_at_end: np.ndarray  # [B] bool, turns in place after arriving (done when the plan is)
    done_at: np.ndarray  # [B] int, frames run, -1 while running
    finished: np.ndarray  # [B] bool, arrived (not timed out)


@dataclasses.dataclass
class LoopResult:
    raws: list[Raw]  # per character, request order
    timed_out: np.ndarray  # [n] bool
    network_seconds: float
    loop_seconds: float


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
    groups: dict[str, list[int]] = {}
    for i, p in enumerate(prepared):
        groups.setdefault(p.spec.mode, []).append(i)
    runs: list[_ModeRun] = []
    for mode, idx in groups.items():
        grp = [prepared[i] for i in idx]
        ctrl = Controller(
            network,
            mode,
            _batch(grp, loop_terrain),
            np.array([p.root_xz for p in grp]),
            np.array([p.yaw for p in grp]),
            np.array([p.local_pos for p in grp]),
            np.array([p.local_vel for p in grp]),
            np.array([p.spec.pose_cm is not None for p in grp]),
        )
        plan_len = np.array([p.plan.frames for p in grp])
        limit = (plan_len * TIMEOUT_SLACK).astype(int) + TIMEOUT_EXTRA_FRAMES
        runs.append(
            _ModeRun(
                idx=idx,
                ctrl=ctrl,
                records=[],
                plan_len=plan_len,
                limit=limit,
                end=np.array([p.path.length for p in grp]),
                # A turn in place after arriving may step off the end a little: done when the plan is.
                turns_at_end=np.array([p.directing is not None and p.directing.end is not None for p in grp]),
                done_at=np.full(len(grp), -1),
                finished=np.zeros(len(grp), bool),
            )
        )
    frame = 0
    estimate = max(p.plan.frames for p in prepared)
    step_t = 0.0
    n_total = len(prepared)
    while any((r.done_at < 0).any() for r in runs):
        if cancel is not None and cancel():
            raise Cancelled("cancelled")
        t0 = time.perf_counter()
        for r in runs:
            if (r.done_at >= 0).all():
                continue
            ctrl = r.ctrl
            r.records.append(ctrl.step())
            # Done when the plan has ended and it arrived, or it turned after arriving, or it stands (a
            # standing root cannot move any more: the clock waited for it before the stand came in).
            standing = ctrl.gait_now[:, 0] >= 0.999
            arrived = (ctrl.progress >= r.end - ARRIVED_CM) | r.turns_at_end | standing
            finished = (ctrl.tau >= r.plan_len - 1) & arrived
            newly = (r.done_at < 0) & (finished | (frame + 1 >= r.limit))
            r.finished |= newly & finished
            r.done_at[newly] = frame + 1
        step_t += time.perf_counter() - t0
        frame += 1
        if progress is not None and frame % PROGRESS_EVERY_FRAMES == 0:
            done = sum(int((r.done_at >= 0).sum()) for r in runs)
            progress(Progress(frame, max(estimate, frame), done, n_total))
    if progress is not None:
        progress(Progress(frame, frame, n_total, n_total))
    raws: list[Raw] = [{} for _ in range(n_total)]  # every slot is filled below (the groups partition the batch)
    timed_out = np.zeros(n_total, bool)
    for r in runs:
        stacked = {key: np.stack([rec[key] for rec in r.records]) for key in r.records[0]}
        for k, i in enumerate(r.idx):
            raws[i] = {key: val[: r.done_at[k], k] for key, val in stacked.items()}
            timed_out[i] = not r.finished[k]
    return LoopResult(raws, timed_out, sum(r.ctrl.network_seconds for r in runs), step_t)


def refine_arrivals(
    network,
    prepared: list[Prepared],
    first: LoopResult,
    loop_terrain: GridTerrain,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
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
    again = run(network, [p for _, p in redo], loop_terrain, progress, cancel)
    raws, timed_out = list(first.raws), np.array(first.timed_out)
    for (i, _), raw, t in zip(redo, again.raws, again.timed_out):
        raws[i], timed_out[i] = raw, t
    return LoopResult(
        raws, timed_out, first.network_seconds + again.network_seconds, first.loop_seconds + again.loop_seconds
    )
