"""The size boundary: where world size becomes network size, and back.

The network was trained on one character; a character of another size (`scale`, its leg-length ratio)
runs at network size on a world scaled by `1 / scale`. Everything inside the engine (plan, frame loop, IK)
works in network centimetres; the specs come in and the motion goes out in world centimetres. The terrain
stays in world units and is seen through `ScaledTerrain`, the one place its heights are scaled.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .specs import CharacterSpec, GridTerrain, Terrain


@dataclasses.dataclass(frozen=True)
class NetworkCharacter:
    """A character's lengths in network cm (world cm / scale)."""

    path_xz: np.ndarray  # [N,2]
    corner_radius: float
    segment_bounds: tuple[tuple[float, float], ...]  # (start, end) along the drawn path, per segment
    pose: np.ndarray | None  # [31,3] joint positions
    pose_velocity: np.ndarray | None  # [31,3] per 60 fps frame
    ground_under_pose: float  # terrain height under the pose's root


def to_network(spec: CharacterSpec, terrain: Terrain, corner_radius_world_cm: float) -> NetworkCharacter:
    """`spec`'s lengths at network size; `corner_radius_world_cm` is the resolved easing radius (world cm)."""
    sc = spec.scale
    pose = vel = None
    ground = 0.0
    if spec.pose_cm is not None:
        pose = spec.pose_cm / sc
        ground = float(terrain.heights(spec.pose_cm[0, [0, 2]][None])[0]) / sc
        if spec.previous_pose_cm is not None:
            vel = (spec.pose_cm - spec.previous_pose_cm) / sc
    return NetworkCharacter(
        path_xz=spec.path_xz_cm / sc,
        corner_radius=corner_radius_world_cm / sc,
        segment_bounds=tuple((s.start_cm / sc, s.end_cm / sc) for s in spec.segments),
        pose=pose,
        pose_velocity=vel,
        ground_under_pose=ground,
    )


def to_world(lengths: np.ndarray, scale) -> np.ndarray:
    """Network-size lengths back at world size: `lengths * scale` (scale broadcasts, e.g. `[N,1]` per row)."""
    return lengths * scale


class ScaledTerrain:
    """A world terrain seen by characters at network size: row `b` of a query belongs to a character of
    scale `scale[b]`, so its points are scaled up into the world and the heights back down."""

    def __init__(self, terrain: Terrain, scale: np.ndarray):
        self.terrain = terrain
        self.scale = np.asarray(scale, np.float64)  # [B]

    def heights(self, xz: np.ndarray) -> np.ndarray:
        """Heights under network-size points `xz` (`[B, ..., 2]`), network cm."""
        sc = self.scale.reshape((-1,) + (1,) * (xz.ndim - 1))
        return self.terrain.heights(xz * sc) / sc[..., 0]


class ScaledGridTerrain(ScaledTerrain):
    """`ScaledTerrain` over a grid terrain (the frame loop's), which can also be read at complex points."""

    def __init__(self, terrain: GridTerrain, scale: np.ndarray):
        super().__init__(terrain, scale)
        self.grid = terrain

    def heights_complex(self, xz: np.ndarray) -> np.ndarray:
        """Heights under network-size points `xz` (complex `x + iz`, `[B, ...]`), network cm."""
        sc = self.scale.reshape((-1,) + (1,) * (xz.ndim - 1))
        w = xz * sc
        return self.grid.heights_xz(w.real, w.imag) / sc

    def constant_heights(self, shape: tuple[int, ...]) -> np.ndarray | None:
        """On flat ground, `heights_complex` of any points of `shape` (they do not depend on where); else None."""
        if getattr(self.grid, "kind", None) != "flat":
            return None
        return self.heights_complex(np.zeros(shape, complex))
