"""The content-addressed terrain cache behind PutTerrain: a bounded LRU of uploaded `Terrain` messages.

The id is `sha256:<hex>` of the terrain's deterministic serialization, so the same ground uploaded twice
(by any client) is stored once. An evicted id answers NOT_FOUND and the client uploads again.
"""

from __future__ import annotations

import collections
import hashlib
import threading

from ..engine.errors import RequestError
from ..proto import locomotion_pb2 as pb


def terrain_id_of(terrain: pb.Terrain) -> str:
    return "sha256:" + hashlib.sha256(terrain.SerializeToString(deterministic=True)).hexdigest()


class TerrainCache:
    def __init__(self, capacity: int):
        self.capacity = capacity
        self._items: collections.OrderedDict[str, tuple[pb.Terrain, int]] = collections.OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._items)

    def put(self, terrain: pb.Terrain, triangles: int) -> tuple[str, bool]:
        """Store `terrain`; returns (terrain_id, already_cached). Evicts the least recently used past capacity."""
        terrain_id = terrain_id_of(terrain)
        with self._lock:
            if terrain_id in self._items:
                self._items.move_to_end(terrain_id)
                return terrain_id, True
            self._items[terrain_id] = (terrain, triangles)
            while len(self._items) > self.capacity:
                self._items.popitem(last=False)
        return terrain_id, False

    def get(self, terrain_id: str) -> pb.Terrain:
        """The cached terrain; RequestError NOT_FOUND (field `terrain.terrain_id`) when absent."""
        with self._lock:
            item = self._items.get(terrain_id)
            if item is not None:
                self._items.move_to_end(terrain_id)
                return item[0]
        raise RequestError("terrain.terrain_id",
                           f"{terrain_id!r} is not in this server's terrain cache (evicted, or uploaded to "
                           f"another replica); upload it again with PutTerrain", code="NOT_FOUND")
