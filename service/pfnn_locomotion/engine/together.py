"""Jobs announced to the continuous-batching scheduler (`scheduler.Scheduler.arriving`): gathered at the door
and post-processed together.

Gathering: small jobs arriving together (concurrent artists) start on one frame boundary, so their phases
match and each network call serves all of them, instead of one call per phase bin (staggered starts put
each job in its own bin). Finishing together: a job's post-processing waits briefly for announced small
jobs ending about now on the same terrain and runs once for all of them (`Engine.finish` is per character
whatever the block). A job alone never waits for either.
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any

import numpy as np

from . import loop
from .geometry.terrain import FlatTerrain
from .prepare import Prepared

# A batch of small jobs that has not stepped yet waits this long at most for jobs announced as arriving
# (`Scheduler.arriving`: validated, being decoded and prepared): jobs arriving together then start on the
# same frame with the same phases and share each network call, instead of one call per phase bin
# (measured: 8 concurrent single-character walks made 2.4 session calls a frame when each joined at its own
# frame, 1.0 when started together).
GATHER_SECONDS = 0.05
LINGER_SECONDS = 0.02


# Finishing together: a job's post-processing (`Engine.finish`, about 30 ms for one 600-frame character, 100 ms
# for eight in one block) waits up to this long for other announced small jobs on the same terrain that end
# within `FINISH_AHEAD_FRAMES` planned frames, and then runs once for all of them (in the first one's thread;
# results are the same whatever the block, `engine.FINISH_BLOCK`). At most `FINISH_CHARACTERS` together.
FINISH_GATHER_SECONDS = 0.08
FINISH_AHEAD_FRAMES = 30
FINISH_CHARACTERS = 8


@dataclasses.dataclass(eq=False)
class Arrival:
    """A job announced to the scheduler (`Scheduler.arriving`) from its admission to its end."""

    since: float  # time.monotonic() when announced
    here: bool = False  # its frame loop reached `Scheduler.run`
    job: Any = None  # its latest frame loop in the scheduler
    finishing: bool = False  # it reached its post-processing


@dataclasses.dataclass(eq=False)
class FinishGroup:
    """Jobs post-processed together: `members[k] = (arrival, prepared, done, spec)`; `motions[k]` their results."""

    key: tuple
    members: list = dataclasses.field(default_factory=list)
    characters: int = 0
    motions: list | None = None
    ready: threading.Event = dataclasses.field(default_factory=threading.Event)


class JobRunner:
    """A job's runner from `Scheduler.arriving`: `Scheduler.run` with the job's announcement, and
    `finish(engine, prepared, done, spec, avoidance)`, `engine.finish` together with other jobs ending about now."""

    def __init__(self, scheduler, arrival: Arrival):
        self.scheduler, self.arrival = scheduler, arrival

    def __call__(self, *args, **kwargs) -> loop.LoopResult:
        return self.scheduler.run(*args, arrival=self.arrival, **kwargs)

    def finish(self, engine, prepared: list[Prepared], done: loop.LoopResult, spec, avoidance=None) -> list:
        return self.scheduler.finish(self.arrival, engine, prepared, done, spec, avoidance)


def terrain_key(terrain) -> tuple:
    """Jobs finish together only over the same terrain: flat ground by its height, others by identity."""
    if isinstance(terrain, FlatTerrain):
        return ("flat", terrain.height_cm)
    return ("same", id(terrain))


def finish_together(engine, members: list, workers: int | None = None) -> list[list]:
    """One `engine.finish` over the members' characters side by side (on `workers` threads, default the engine's);
    each member's motions."""
    prepared = [p for _, ps, _, _ in members for p in ps]
    raws = [r for _, _, d, _ in members for r in d.raws]
    timed_out = np.concatenate([d.timed_out for _, _, d, _ in members])
    spec = dataclasses.replace(members[0][3], characters=tuple(c for _, _, _, sp in members for c in sp.characters))
    motions = engine.finish(prepared, loop.LoopResult(raws, timed_out, 0.0, 0.0), spec, workers=workers)
    out, a = [], 0
    for _, ps, d, _ in members:
        out.append(motions[a : a + len(ps)])
        d.raws[:] = [{} for _ in d.raws]
        a += len(ps)
    return out
