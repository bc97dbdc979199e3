"""The content-addressed terrain cache behind PutTerrain: an LRU of uploaded `Terrain` messages (and,
when given, their built samplers), bounded in entries and in bytes.

The id is `sha256:<hex>` of the terrain's deterministic serialization, so the same ground uploaded twice
(by any client) is stored once. An evicted id answers NOT_FOUND and the client uploads again.

Each entry counts its real memory: the message's serialized size (upb keeps packed repeated numbers at
their wire size, 4 B a float) plus the sampler's arrays (`sampler_nbytes`: ~160 B a mesh triangle with
its grid and k-d tree, 8 B a heightfield sample). Past the byte budget the least recently used entries go;
a single terrain larger than the whole budget is refused with RESOURCE_EXHAUSTED.
"""

from __future__ import annotations

import collections
import dataclasses
import threading

from ..client.contract import terrain_id
from ..engine.errors import RequestError
from ..engine.geometry.terrain import sampler_nbytes
from ..proto import locomotion_pb2 as pb
from .limits import ServiceError

# 1 GiB: a 1M-triangle mesh takes ~155 MiB built plus ~15 MiB of message (bench_terrain.py), so the budget
# holds a few meshes at the default 2M-triangle limit, or hundreds of small ones.
DEFAULT_TERRAIN_CACHE_BYTES = 1 << 30


def terrain_id_of(terrain: pb.Terrain) -> str:
    """The content address of a terrain message (the contract's `terrain_id`)."""
    return terrain_id(terrain.SerializeToString(deterministic=True))


@dataclasses.dataclass
class _Entry:
    terrain: pb.Terrain
    triangles: int
    sampler: object | None
    nbytes: int


class TerrainCache:
    """At most `capacity` terrains and `max_bytes` bytes (messages plus samplers), least recently used
    evicted first."""

    def __init__(self, capacity: int = 16, max_bytes: int | None = DEFAULT_TERRAIN_CACHE_BYTES):
        self.capacity = capacity
        self.max_bytes = DEFAULT_TERRAIN_CACHE_BYTES if max_bytes is None else int(max_bytes)
        self._items: collections.OrderedDict[str, _Entry] = collections.OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._items)

    @property
    def nbytes(self) -> int:
        """Bytes the cached entries hold now."""
        return self._bytes

    def put(self, terrain: pb.Terrain, triangles: int, sampler=None) -> tuple[str, bool]:
        """Store `terrain` (and its built `sampler`, whose arrays are counted too); returns (terrain_id,
        already_cached). Evicts the least recently used past the entry or byte budget. ServiceError
        RESOURCE_EXHAUSTED when this terrain alone is over the byte budget (nothing is evicted then)."""
        terrain_id = terrain_id_of(terrain)
        nbytes = terrain.ByteSize() + sampler_nbytes(sampler)
        if nbytes > self.max_bytes:
            raise ServiceError(
                "RESOURCE_EXHAUSTED",
                f"terrain: {nbytes / 2**20:.1f} MiB in memory (message and built sampler) is over "
                f"this server's whole terrain cache of {self.max_bytes / 2**20:.1f} MiB "
                f"(--terrain-cache-mb); decimate the ground mesh or send a coarser heightfield",
            )
        with self._lock:
            entry = self._items.get(terrain_id)
            if entry is not None:
                self._items.move_to_end(terrain_id)
                if entry.sampler is None and sampler is not None:
                    self._bytes += nbytes - entry.nbytes
                    entry.sampler, entry.nbytes = sampler, nbytes
                    self._evict()
                return terrain_id, True
            self._items[terrain_id] = _Entry(terrain, triangles, sampler, nbytes)
            self._bytes += nbytes
            self._evict()
        return terrain_id, False

    def _evict(self) -> None:
        """Drop least recently used entries until within both budgets (the newest always fits alone)."""
        while len(self._items) > self.capacity or (self._bytes > self.max_bytes and len(self._items) > 1):
            _, entry = self._items.popitem(last=False)
            self._bytes -= entry.nbytes

    def _entry(self, terrain_id: str) -> _Entry:
        with self._lock:
            entry = self._items.get(terrain_id)
            if entry is not None:
                self._items.move_to_end(terrain_id)
                return entry
        raise RequestError(
            "terrain.terrain_id",
            f"{terrain_id!r} is not in this server's terrain cache (evicted, or uploaded to "
            f"another replica); upload it again with PutTerrain",
            code="NOT_FOUND",
        )

    def get(self, terrain_id: str) -> pb.Terrain:
        """The cached terrain; RequestError NOT_FOUND (field `terrain.terrain_id`) when absent."""
        return self._entry(terrain_id).terrain

    def get_sampler(self, terrain_id: str):
        """The sampler stored with the terrain (None when it was put without one); NOT_FOUND when absent."""
        return self._entry(terrain_id).sampler
