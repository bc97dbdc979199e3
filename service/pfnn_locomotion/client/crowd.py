"""Crowd jobs across several servers (issue 18): shard a request so characters that can meet stay together,
send the shards concurrently, retry a failed shard on another target, and merge one response.

    crowd = CrowdClient(parse_targets("a:50051,b:50051"))          # or "dns:///headless.ns.svc:50051"
    response = crowd.animate(request, progress=show)                # characters in the request's order

Sharding (`plan_shards`) uses the engine's own plans and interaction graph (`engine.avoid.crowd_parts`):
the connected parts of the space-time graph are packed, largest first, into the lightest shard (cost =
planned character-frames), each shard at most `max_characters`; a shard lists its characters in request
order and carries the request's terrain, its avoidance options with `enabled` made explicit and the whole
request's constant-mode route (`engine.routes`: a shard of fewer characters would take another). A part is
never split, so every character is planned, yielded and stepped exactly as in the whole request: with one
onnxruntime thread per server (`PFNN_THREADS=1`) the merged characters are byte-identical to one server's.
The Kubernetes crowd Job (`deploy/k8s/crowd-job.yaml`, `pfnn-locomotion crowd run/merge`) uses the same
shards. This module needs numpy and the engine (it plans), unlike the rest of `client/`: the DCC clients
do not vendor it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import queue
import threading
import time
from collections.abc import Callable

from ..proto import locomotion_pb2 as pb
from .contract import CONSTANT_ROUTES
from .remote import LocomotionClient, RemoteError

# Status codes after which a shard is sent again to another target (the server went away, was draining,
# busy, or the call timed out); any other error (a bad request) is final.
RETRY_CODES = frozenset({"UNAVAILABLE", "DEADLINE_EXCEEDED", "RESOURCE_EXHAUSTED", "CANCELLED", "INTERNAL", "UNKNOWN"})
DEFAULT_MAX_CHARACTERS = 256  # the server's default characters per request (engine.specs.Limits)


@dataclasses.dataclass(frozen=True)
class Shard:
    """One part of a crowd: `indices` into the request's characters (ascending), its request, its cost."""

    index: int
    indices: tuple[int, ...]
    request: pb.AnimateRequest
    character_frames: int


def parse_targets(server: str) -> list[str]:
    """`"a:50051,b:50051"` -> two targets; one `dns:///name:port` (resolving to many) stays one target that
    `CrowdClient` balances with gRPC's round_robin policy."""
    return [t.strip() for t in server.split(",") if t.strip()]


def request_digest(request: pb.AnimateRequest) -> str:
    return hashlib.sha256(request.SerializeToString(deterministic=True)).hexdigest()


def plan_shards(request: pb.AnimateRequest, shards: int, max_characters: int = DEFAULT_MAX_CHARACTERS) -> list[Shard]:
    """Split `request` into at least `shards` shards (more when a shard would exceed `max_characters`),
    never splitting a part of characters that can meet. Deterministic: the same request gives the same
    shards everywhere (client, Job pods, merge). Empty shards are dropped."""
    from ..codec.request import decode_avoidance, decode_constant_route, validate_request
    from ..engine import avoid
    from ..engine.errors import RequestError
    from ..engine.routes import route_for
    from ..engine.specs import Limits

    n = len(request.characters)
    limits = Limits(max_characters=max(n, 1), max_character_frames=1 << 62)
    specs = validate_request(request, limits)
    avoidance = decode_avoidance(request)
    route = route_for(decode_constant_route(request), sum(s.mode == "constant" for s in specs))
    parts, frames = avoid.crowd_parts(specs, avoidance, limits)
    big = max(len(p) for p in parts)
    if big > max_characters:
        raise RequestError(
            "characters",
            f"{big} characters can meet each other (one part of the interaction graph), more than "
            f"{max_characters} per request: raise the servers' --max-characters or spread the paths",
        )
    count = max(shards, -(-n // max_characters), 1)
    bins: list[list[int]] = [[] for _ in range(count)]
    cost = [0] * count
    for part in sorted(parts, key=lambda p: (-sum(frames[i] for i in p), p[0])):
        fits = [b for b in range(count) if len(bins[b]) + len(part) <= max_characters]
        b = min(fits, key=lambda k: (cost[k], k))
        bins[b] += part
        cost[b] += sum(frames[i] for i in part)
    out: list[Shard] = []
    for members, c in zip(bins, cost):
        if not members:
            continue
        idx = tuple(sorted(members))
        sub = pb.AnimateRequest(characters=[request.characters[i] for i in idx])
        if request.HasField("terrain"):
            sub.terrain.CopyFrom(request.terrain)
        sub.avoidance.CopyFrom(request.avoidance)
        sub.avoidance.enabled = avoidance.enabled  # the whole request's default, not the shard's size
        # the enum's int value (protoc's .pyi types the field as the enum class; protobuf takes its ints)
        sub.constant_route = CONSTANT_ROUTES[route]  # type: ignore[assignment]
        out.append(Shard(len(out), idx, sub, c))
    return out


def merge(request: pb.AnimateRequest, shards: list[Shard], responses: list[pb.AnimateResponse]) -> pb.AnimateResponse:
    """One response in the request's character order from each shard's response; stats summed (seconds:
    the longest shard's)."""
    results: list[pb.CharacterResult | None] = [None] * len(request.characters)
    stats = pb.AnimateStats()
    for shard, resp in zip(shards, responses):
        if len(resp.characters) != len(shard.indices):
            raise RemoteError(
                "INTERNAL", f"shard {shard.index}: {len(resp.characters)} results, sent {len(shard.indices)}"
            )
        for i, res in zip(shard.indices, resp.characters):
            results[i] = res
        stats.character_frames += resp.stats.character_frames
        stats.network_seconds += resp.stats.network_seconds
        stats.seconds = max(stats.seconds, resp.stats.seconds)
        stats.weights_sha256 = stats.weights_sha256 or resp.stats.weights_sha256
    missing = [i for i, r in enumerate(results) if r is None]
    if missing:
        raise RemoteError("INTERNAL", f"no result for characters {missing[:5]}")
    return pb.AnimateResponse(characters=[r for r in results if r is not None], stats=stats)


class _Progress:
    """Progress summed over shards (each shard's latest `pb.Progress`), passed on as one `pb.Progress`."""

    def __init__(self, shards: list[Shard], callback: Callable[[pb.Progress], None] | None):
        self.latest = {
            s.index: pb.Progress(
                frames_total=s.character_frames // max(len(s.indices), 1), characters_total=len(s.indices)
            )
            for s in shards
        }
        self.callback = callback
        self.lock = threading.Lock()

    def update(self, shard: Shard, p: pb.Progress | None) -> None:
        with self.lock:
            if p is None:  # done: count it whole
                q = self.latest[shard.index]
                p = pb.Progress(
                    frames_done=q.frames_total,
                    frames_total=q.frames_total,
                    characters_done=q.characters_total,
                    characters_total=q.characters_total,
                    planned=q.planning_total,
                    planning_total=q.planning_total,
                )
            self.latest[shard.index] = p
            if self.callback is not None:
                vals = self.latest.values()
                self.callback(
                    pb.Progress(
                        frames_done=sum(v.frames_done for v in vals),
                        frames_total=sum(v.frames_total for v in vals),
                        characters_done=sum(v.characters_done for v in vals),
                        characters_total=sum(v.characters_total for v in vals),
                        planned=sum(v.planned for v in vals),
                        planning_total=sum(v.planning_total for v in vals),
                    )
                )


class CrowdClient:
    """Several targets (or one DNS name balanced round-robin); `per_target` shards in flight on each.

    `client_kw` goes to each `LocomotionClient` (token, tls, timeout, ...); its own retries are kept low
    (`retries=1`), since a failed shard is sent again to another target instead."""

    def __init__(self, targets: list[str], per_target: int = 1, **client_kw):
        if not targets:
            raise ValueError("no targets")
        client_kw.setdefault("retries", 1)
        self.targets = list(targets)
        dns = len(targets) == 1 and targets[0].startswith("dns:")
        self.per_target = per_target if not dns else max(per_target, 4)
        self.clients = [LocomotionClient(t, lb_policy="round_robin" if dns else None, **client_kw) for t in targets]
        self.log: list[tuple[int, str, str]] = []  # (shard, target, "ok" | error code), in completion order

    def close(self) -> None:
        for c in self.clients:
            c.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def animate(
        self,
        request: pb.AnimateRequest,
        progress: Callable[[pb.Progress], None] | None = None,
        shards: list[Shard] | None = None,
        max_characters: int = DEFAULT_MAX_CHARACTERS,
        timeout: float | None = None,
    ) -> pb.AnimateResponse:
        """Animate `request` over every target; one response in the request's character order."""
        t0 = time.perf_counter()
        workers = len(self.clients) * self.per_target
        shards = shards if shards is not None else plan_shards(request, workers, max_characters)
        todo: queue.Queue = queue.Queue()
        for s in sorted(shards, key=lambda s: -s.character_frames):  # the longest first
            todo.put((s, frozenset()))
        done: dict[int, pb.AnimateResponse] = {}
        failed: list[BaseException] = []
        tracker = _Progress(shards, progress)
        lock = threading.Lock()
        dead: set[int] = set()

        def work(w: int) -> None:
            ci = w % len(self.clients)
            client = self.clients[ci]
            while not failed and len(done) < len(shards):
                try:
                    shard, tried = todo.get(timeout=0.1)
                except queue.Empty:
                    continue
                if ci in tried and len(tried | dead) < len(self.clients):
                    todo.put((shard, tried))  # another target should take it
                    time.sleep(0.05)
                    continue

                def on_progress(p: pb.Progress, s: Shard = shard) -> None:
                    tracker.update(s, p)

                try:
                    resp = client.animate(shard.request, progress=on_progress, timeout=timeout)
                except RemoteError as err:
                    with lock:
                        self.log.append((shard.index, self.targets[ci], err.code))
                    if err.code not in RETRY_CODES or len(tried) >= len(self.clients) + 1:
                        failed.append(err)
                        return
                    with lock:
                        dead.add(ci)
                    todo.put((shard, tried | {ci}))
                    if err.code == "UNAVAILABLE":
                        return  # this target is gone: its worker stops, the others take its shards
                    continue
                tracker.update(shard, None)
                with lock:
                    done[shard.index] = resp
                    self.log.append((shard.index, self.targets[ci], "ok"))

        threads = [threading.Thread(target=work, args=(w,), daemon=True) for w in range(workers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if failed:
            raise failed[0]
        if len(done) < len(shards):
            raise RemoteError("UNAVAILABLE", f"{len(shards) - len(done)} shards could not be animated on any target")
        out = merge(request, shards, [done[s.index] for s in shards])
        out.stats.seconds = time.perf_counter() - t0
        return out
