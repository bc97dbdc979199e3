"""The engine entry: `Engine.animate(spec) -> AnimateResult`, plain arrays in and out.

prepare (paths eased, plans, terrain sampler; `prepare.py`) -> batched frame loop, one network call per
phase mode per frame (`loop.py`) -> avoidance checked on the animated roots, characters that drifted into
someone re-planned and re-run (`avoid_animated.py`) -> arrival frames closed by one corrected re-run ->
post-processing for all characters at once (`finish.py`). The codec turns requests into specs and results into messages;
the server, the CLI and the in-process API all go through it.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import numpy as np

from ..client.contract import INTERNAL_FPS
from . import avoid, avoid_animated, gaits, layout, loop, threads
from . import skeleton as sk_mod
from .errors import RequestError, check_cancel
from .finish import finish_all
from .network import MODES, shared_network
from .prepare import loop_terrain_for, prepare_character
from .report import quality_report
from .routes import CONSTANT_CONTROL, route_for
from .specs import AnimateResult, AnimateSpec, CharacterMotion, Limits, Progress

# Post-processing runs over this many characters at a time, each block's frame records freed once its motions
# are made: working memory is one block's, not the request's (results are the same whatever the block: every
# step is per frame or per character). Measured, 256 x 600 frames: peak 2.2 KB per character-frame with 8, 2.6
# with 16 (one block's working memory is about 6 KB per character-frame of the block).
FINISH_BLOCK = 8
# A request's finish blocks run on this many threads at most (`finish_workers`): two blocks in flight cost one
# more block's working memory. Measured, 64 characters x 400 frames: 10.5 us per character-frame on one thread,
# 8.2 on two (the kernels and large numpy operations release the GIL, the Python between them does not).
MAX_FINISH_WORKERS = 2
Runner = Callable[..., loop.LoopResult]  # loop.run's signature: (network, prepared, terrain, progress, cancel)


class Engine:
    """Loads the network once; animates jobs of many characters in one batch per phase mode."""

    def __init__(self, weights=None, modes=MODES, limits: Limits | None = None, network=None):
        self.network = network or shared_network(weights, modes)
        self.limits = limits or Limits()
        self.skeleton = sk_mod.default_skeleton()
        y = self.network.weights.Ymean.astype(np.float64)
        self.neutral_pos = y[layout.Y_JOINT_POS].reshape(
            layout.N_JOINTS, 3
        )  # the mean pose, root-local, as the first frame's input

    @property
    def weights_sha256(self) -> str:
        return self.network.weights_sha256

    def hip_height_cm(self) -> float:
        """Rest hip height above the lowest foot joint (network size)."""
        _, rest_pos = self.skeleton.rest_global()
        return float(rest_pos[0, 1] - min(rest_pos[sk_mod.HEEL_L, 1], rest_pos[sk_mod.TOE_L, 1]))

    def gait_speeds(self) -> dict[str, tuple[float, float, float]]:
        """Gait name -> (natural, slowest, fastest) speed the planner may use, cm per 60 fps frame."""
        lo, hi = gaits.SPEED_SCALE_RANGE
        return {
            n: (gaits.NATURAL_SPEED[n], gaits.NATURAL_SPEED[n] * lo, gaits.NATURAL_SPEED[n] * hi) for n in gaits.NAMES
        }

    def prepare(
        self,
        spec: AnimateSpec,
        cancel: Callable[[], bool] | None = None,
        progress: Callable[[Progress], None] | None = None,
    ):
        """Every character's eased path, start state and plan (after avoidance), the frame loop's terrain
        sampler, what avoidance did (`avoid.Report`) and the characters before it. `progress` gets `Progress`
        with `planned` of `planning_total` as avoidance plans (no frames yet; nothing when no characters can meet)."""
        check = check_cancel(cancel)
        loop_terrain = loop_terrain_for(spec.terrain, spec.characters, check)
        drawn = [prepare_character(s, spec.terrain, self.limits, self.neutral_pos) for s in spec.characters]
        route = self.constant_route(spec)
        for p in drawn:  # avoidance's and the re-runs' characters are copies: they keep it
            p.route = route
        n = len(drawn)
        estimate = max((p.plan.frames for p in drawn), default=0)
        planning = None if progress is None else (lambda d, t: progress(Progress(0, estimate, 0, n, d, t)))
        prepared, report = avoid.apply(drawn, spec.avoidance, check, planning)
        total = sum(p.plan.frames for p in prepared)
        if total > self.limits.max_character_frames:
            raise RequestError(
                "characters",
                f"needs about {total} character-frames, the limit is "
                f"{self.limits.max_character_frames} per request; split the request",
            )
        return prepared, loop_terrain, report, drawn

    def constant_route(self, spec: AnimateSpec) -> str:
        """Constant mode's route for the request (`routes.route_for` over all its constant-mode characters);
        "auto" takes the bins when this network has no cubic model to run the control points on."""
        route = route_for(spec.constant_route, sum(c.mode == "constant" for c in spec.characters))
        if route == "control_points" and CONSTANT_CONTROL not in getattr(self.network, "keys", ()):
            if spec.constant_route != "auto":
                raise RequestError(
                    "constant_route",
                    "CONSTANT_ROUTE_CONTROL_POINTS runs the cubic model, which this server did not load; "
                    "use CONSTANT_ROUTE_AUTO or CONSTANT_ROUTE_BINS",
                )
            route = "bins"
        return route

    def animate(
        self,
        spec: AnimateSpec,
        progress: Callable[[Progress], None] | None = None,
        cancel: Callable[[], bool] | None = None,
        runner: Runner | None = None,
    ) -> AnimateResult:
        """Animate every character of `spec`; `progress` gets `Progress` every few frames, `cancel()`
        returning True stops the work (raises `Cancelled`). `runner` steps the frame loop (default
        `loop.run`, in this thread; a `scheduler.Scheduler.run` shares its batch with other jobs)."""
        t0 = time.perf_counter()
        prepared, loop_terrain, avoidance, drawn = self.prepare(spec, cancel, progress)
        if progress is not None and avoidance.planned:  # every frame's progress says planning is done
            progress = _with_planning(progress, avoidance.planned)
        run = runner or loop.run
        first = run(self.network, prepared, loop_terrain, progress, cancel)
        rerun = avoid_animated.rerunner(run, self.network, loop_terrain, progress, cancel, first)
        prepared, first = avoid_animated.refine(
            prepared, drawn, first, spec.avoidance, avoidance, rerun, check_cancel(cancel)
        )
        avoided = None
        if avoidance.planned:
            avoided = [None if p is d else (d, p) for d, p in zip(drawn, prepared)]
        del drawn
        done = loop.refine_arrivals(self.network, prepared, first, loop_terrain, progress, cancel, runner=run)
        del first
        frames = int(sum(len(r["yaw"]) for r in done.raws))
        finish = getattr(run, "finish", None)  # a scheduler.JobRunner finishes jobs ending together in one block
        ran = avoidance if spec.avoidance is not None and spec.avoidance.enabled else None  # its delays to report
        motions = self.finish(prepared, done, spec, ran) if finish is None else finish(self, prepared, done, spec, ran)
        return AnimateResult(
            characters=motions,
            character_frames=frames,
            seconds=time.perf_counter() - t0,
            network_seconds=done.network_seconds,
            weights_sha256=self.weights_sha256,
            loop_seconds=done.loop_seconds,
            avoidance=avoidance,
            avoided=avoided,
        )

    def finish(
        self,
        prepared: list,
        done: loop.LoopResult,
        spec: AnimateSpec,
        avoidance: avoid.Report | None = None,
        workers: int | None = None,
    ) -> list[CharacterMotion]:
        """Post-processing in blocks of `FINISH_BLOCK` characters (fewer where that gives every thread a block:
        `finish_blocks`), on up to `workers` threads (default `finish_workers()`; each block's result is the same
        on any thread and in any block); `done.raws` entries are emptied as used. `avoidance`: what it did (each
        report's `yield_delay_seconds` when it ran)."""
        ran = avoidance is not None and spec.avoidance is not None and spec.avoidance.enabled  # (a shard's too)
        if workers is None:
            workers = finish_workers()
        size = finish_blocks(len(prepared), workers)
        starts = range(0, len(prepared), size)

        def block(j: int) -> list[CharacterMotion]:
            a = starts[j]
            b = min(a + size, len(prepared))
            raws = done.raws[a:b]
            done.raws[a:b] = [{} for _ in raws]
            motions = finish_all(self.skeleton, prepared[a:b], raws, spec.terrain, done.timed_out[a:b])
            del raws
            for k, (character, motion, p) in enumerate(zip(spec.characters[a:b], motions, prepared[a:b]), a):
                motion.warnings.extend(p.warnings)  # avoidance's, before the report copies them
                motion.quality = quality_report(character, motion, spec.terrain)
                if ran and avoidance is not None:
                    delay = avoidance.delay_frames.get(k, 0.0) / INTERNAL_FPS
                    motion.quality.yield_delay_seconds = round(delay, 3)
            return motions

        blocks = threads.each(len(starts), block, workers)  # (`each` uses at most one thread a block)
        return [m for motions in blocks for m in motions]


def finish_blocks(n: int, workers: int) -> int:
    """Characters per finish block for `n` characters on `workers` threads: FINISH_BLOCK, or fewer so that each
    thread has one (8 single-character jobs finishing together: two blocks of 4 on two threads, not one of 8)."""
    return max(1, min(FINISH_BLOCK, -(-n // max(1, workers))))


@functools.lru_cache(maxsize=1)
def finish_workers() -> int:
    """Threads a request's finish may use: the CPUs this process may use (`threads.usable_cpus`: affinity, cgroup
    quota), at most `MAX_FINISH_WORKERS`. Not `PFNN_THREADS`, which sizes the network's own pool: with one
    network thread the second CPU post-processes (the scheduler passes one while it steps other jobs). Read once
    per process, as the network's thread count is."""
    return min(threads.usable_cpus(), MAX_FINISH_WORKERS)


def _with_planning(progress: Callable[[Progress], None], total: int) -> Callable[[Progress], None]:
    """`progress` with every frame's `Progress` saying planning is done (`planned == planning_total`)."""
    return lambda p: progress(dataclasses.replace(p, planned=total, planning_total=total))
