"""The one edge between messages and the engine, both ways: `request` (request -> validated specs,
terrain -> sampler) and `response` (results -> `CharacterResult`s and stream events).

`Locomotion` is the in-process Python API over it (the same messages as the service, no server); the
server and the CLI use it too, so every way in validates and encodes the same way.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator

from ..engine import weights as weights_mod
from ..engine.engine import Engine
from ..engine.errors import check_cancel
from ..engine.estimate import estimate_character
from ..engine.geometry.terrain import FlatTerrain
from ..engine.prepare import prepare_character
from ..engine.specs import AnimateResult, CharacterSpec, Limits, Terrain
from ..io.demo_mesh import load_mesh
from ..proto import locomotion_pb2 as pb
from . import response
from .request import decode_request, validate_request

__all__ = ["Locomotion", "decode_request", "validate_request"]


class Locomotion:
    """Animate `pb.AnimateRequest`s in this process: `Locomotion().animate(request) -> pb.AnimateResponse`.

    `engine` is shared when given (it holds the loaded network); else one is loaded from `weights`."""

    def __init__(self, engine: Engine | None = None, weights=None, limits: Limits | None = None):
        self.engine = engine or Engine(weights=weights, limits=limits)
        self.weights = weights  # where the release's other files (the demo mesh) are looked up

    @property
    def limits(self) -> Limits:
        return self.engine.limits

    @property
    def weights_sha256(self) -> str:
        return self.engine.weights_sha256

    def validate(self, request: pb.AnimateRequest) -> list[CharacterSpec]:
        """The request's characters as specs; raises RequestError naming the first bad field."""
        return validate_request(request, self.engine.limits)

    def animate(self, request: pb.AnimateRequest, *args, **kwargs) -> pb.AnimateResponse:
        """The whole response; takes `animate_result`'s arguments (progress, cancel, terrain_resolver,
        characters, runner)."""
        return response.animate_response(self.animate_result(request, *args, **kwargs))

    def animate_result(
        self,
        request: pb.AnimateRequest,
        progress: Callable[[pb.Progress], None] | None = None,
        cancel: Callable[[], bool] | None = None,
        terrain_resolver: Callable[[str], Terrain] | None = None,
        characters: list[CharacterSpec] | None = None,
        runner=None,
    ) -> AnimateResult:
        """`animate` before encoding: the engine's result (a stream encodes one character at a time).
        `progress` gets `pb.Progress` messages, `cancel()` True stops the work; `characters`: the request's
        specs when the caller validated it already; `runner`: who steps the frame loop (`Engine.animate`;
        the server passes its `scheduler.Scheduler.run`)."""
        spec = decode_request(request, self.engine.limits, terrain_resolver, characters, check_cancel(cancel))
        on_progress = None if progress is None else (lambda p: progress(response.progress_message(p)))
        return self.engine.animate(spec, on_progress, cancel, runner=runner)

    def animate_events(
        self,
        request: pb.AnimateRequest,
        cancel: Callable[[], bool] | None = None,
        terrain_resolver: Callable[[str], Terrain] | None = None,
        chunk_frames: int = response.STREAM_CHUNK_FRAMES,
        characters: list[CharacterSpec] | None = None,
    ) -> Iterator[pb.AnimateEvent]:
        """Progress events while stepping, then each character's frames in chunks, then the stats.

        The loop runs in a worker thread so progress streams while it computes; `cancel()` stops it."""
        events: queue.Queue = queue.Queue()
        out: dict = {}

        def work() -> None:
            try:
                out["response"] = self.animate(
                    request,
                    progress=events.put,
                    cancel=cancel,
                    terrain_resolver=terrain_resolver,
                    characters=characters,
                )
            except BaseException as exc:  # noqa: BLE001 - handed to the consumer thread, which re-raises it
                out["error"] = exc
            finally:
                events.put(None)

        worker = threading.Thread(target=work, name="pfnn-animate", daemon=True)
        worker.start()
        while True:
            item = events.get()
            if item is None:
                break
            yield pb.AnimateEvent(progress=item)
        worker.join()
        if "error" in out:
            raise out["error"]
        resp = out["response"]
        yield from response.result_events(resp.characters, resp.stats, chunk_frames)

    def plan(
        self,
        request: pb.AnimateRequest,
        terrain_resolver: Callable[[str], Terrain] | None = None,
        characters: list[CharacterSpec] | None = None,
    ) -> pb.PlanResponse:
        """Each character's plan without the network: frame count, segment frames, arrival ranges."""
        spec = decode_request(request, self.engine.limits, terrain_resolver, characters)
        limits, neutral = self.engine.limits, self.engine.neutral_pos
        prepared = [prepare_character(c, spec.terrain, limits, neutral) for c in spec.characters]
        flat = isinstance(spec.terrain, FlatTerrain)
        return response.plan_response([estimate_character(p, flat, spec.terrain) for p in prepared])

    def demo_mesh(self) -> pb.DemoMesh:
        """The release's demo character mesh; WeightsError when the release files are not there."""
        path = weights_mod.resolve_data_file("network/character_vertices.bin", self.weights)
        return response.demo_mesh_message(load_mesh(path.parent))

    def skeleton(self) -> pb.Skeleton:
        return response.skeleton_message(self.engine.skeleton, self.engine.hip_height_cm())

    def gaits(self) -> list[pb.GaitInfo]:
        return response.gait_infos(self.engine.gait_speeds())
