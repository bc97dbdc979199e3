"""Terrain heights under many (x, z) points at once, in cm.

Every terrain answers `heights(xz[..., 2]) -> [...]`. Kinds: flat ground, a bilinear heightfield (the
reference runtime's convention), and a triangle mesh (barycentric interpolation of the highest surface
under the point, with a hierarchical-grid acceleration whose memory is O(triangles) whatever their sizes).
`nearest_vertex_heights` is the seed's method, kept for comparison. The engine's frame loop samples a
heightfield; a mesh is rasterised to one first (`to_heightfield`), and foot IK uses the exact sampler.

Mesh preparation (`MeshTerrain(...)`, `to_heightfield`) takes an optional cooperative cancellation hook
`check: Callable[[], None] | None`, called between bounded steps; it stops the work by raising.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np

# The reference runtime's heightmap convention (demo/pfnn.cpp, Heightmap).
HMAP_CELL_CM = 3.937007874
HMAP_VERTICAL_SCALE = 3.0


class FlatTerrain:
    kind = "flat"

    def __init__(self, height_cm: float = 0.0):
        self.height_cm = float(height_cm)
        self.triangle_count = 0

    def heights(self, xz):
        return np.full(np.shape(xz)[:-1], self.height_cm)

    def heights_xz(self, x, z):
        return np.full(np.shape(x), self.height_cm)


class HeightfieldTerrain:
    """Heights on a grid: `heights_cm[row, col]` at `(x = origin_x + col*cell, z = origin_z + row*cell)`;
    bilinear between samples, clamped to the border outside."""

    kind = "heightfield"

    def __init__(self, origin_x_cm: float, origin_z_cm: float, cell_size_cm: float, heights_cm: np.ndarray):
        self.origin = np.array([origin_x_cm, origin_z_cm], np.float64)
        self.cell = float(cell_size_cm)
        self.h = np.ascontiguousarray(heights_cm, np.float64)
        self.rows, self.cols = self.h.shape
        self._flat = self.h.reshape(-1)
        self.triangle_count = 2 * (self.rows - 1) * (self.cols - 1)

    def heights(self, xz):
        xz = np.asarray(xz, np.float64)
        return self.heights_xz(xz[..., 0], xz[..., 1])

    def heights_xz(self, x, z):
        """Heights at separate x and z arrays of any (equal) shape."""
        gx = np.minimum(np.maximum((x - self.origin[0]) * (1.0 / self.cell), 0.0), self.cols - 1.0)
        gz = np.minimum(np.maximum((z - self.origin[1]) * (1.0 / self.cell), 0.0), self.rows - 1.0)
        c0 = np.minimum(gx.astype(np.int64), self.cols - 2)
        r0 = np.minimum(gz.astype(np.int64), self.rows - 2)
        ax = gx - c0
        az = gz - r0
        i = r0 * self.cols + c0
        f = self._flat
        top = f[i] * (1 - ax) + f[i + 1] * ax
        bot = f[i + self.cols] * (1 - ax) + f[i + self.cols + 1] * ax
        return top * (1 - az) + bot * az

    @property
    def nbytes(self) -> int:
        """Memory held by the height samples, bytes."""
        return int(self.h.nbytes)

    @property
    def extent(self):
        return (
            self.origin[0],
            self.origin[0] + (self.cols - 1) * self.cell,
            self.origin[1],
            self.origin[1] + (self.rows - 1) * self.cell,
        )


def load_reference_heightmap(path) -> HeightfieldTerrain:
    """A heightmap text file of the PFNN release (rows = x), centred on the origin like the reference runtime:
    3.937 cm per cell, heights `3.0 * (value - mean)`."""
    with open(path) as f:
        rows = [np.array(line.split(), np.float64) for line in f if line.strip()]
    data = np.array(rows)  # [w (x), h (z)]
    w, h = data.shape
    heights = HMAP_VERTICAL_SCALE * (data - data.mean())
    return HeightfieldTerrain(-w / 2 * HMAP_CELL_CM, -h / 2 * HMAP_CELL_CM, HMAP_CELL_CM, heights.T)


# Mesh indexing and sampling work in bounded steps; `check()` (when given) runs between them.
# Triangles indexed per step: at most 9 cell entries each; measured ~12 ms a step on the 1M-triangle
# benchmark mesh (16 steps of its ~0.2 s grid build).
CHECK_TRIANGLES = 1 << 16
# Heightfield samples rasterised per step (a band of rows): measured ~70 ms a step on the 1M-triangle
# benchmark mesh (4M samples in 4.2 s).
CHECK_CELLS = 1 << 16
# Candidate (query, triangle) pairs evaluated at once: measured 109 MiB peak for 100k queries on 2,000
# stacked triangles (130M pairs in batches); the old per-query chunking (2^18 queries) produced ~1M pairs
# on the 1M-triangle benchmark mesh, the same batch size, so normal meshes keep their memory.
MAX_PAIRS = 1 << 20
# Grid coordinates stay below 2^30 cells per axis so a cell key (z * nx + x) fits int64 with room to spare.
MAX_CELLS_PER_AXIS = 1 << 30
# A level's cell table is a dense array when it has at most this many cells per stored entry (plus a
# constant), else a sorted key list looked up by binary search: either way memory is O(entries) = O(T).
DENSE_CELLS_PER_ENTRY = 4
DENSE_MIN_CELLS = 1 << 12
# cKDTree's node (ckdtreenode: 4 intp + 1 double + 4 pointers) in bytes, for the memory count.
_KDTREE_NODE_BYTES = 72
# A k-d tree not built yet, per vertex: points 16 B + indices 8 B + heights 8 B + nodes (measured 84,031
# nodes for 501,264 points at leafsize 16, i.e. 0.17 per point, x 72 B = 12 B), rounded up.
_KDTREE_BYTES_PER_POINT = 48


def _never():
    return None


class _GridLevel:
    """One level of the hierarchical grid: cells of `cell` cm from the mesh's (x, z) minimum `origin`, each
    listing the triangles whose bounding box overlaps it. Every triangle of a level is at most one cell wide,
    so it is listed in at most 3 x 3 (in practice 2 x 2) cells."""

    def __init__(self, origin, span, cell: float, tris: np.ndarray, lo: np.ndarray, hi: np.ndarray, check):
        self.origin, self.cell = origin, cell
        self.nx = int(min(span[0] // cell, MAX_CELLS_PER_AXIS)) + 1
        self.nz = int(min(span[1] // cell, MAX_CELLS_PER_AXIS)) + 1
        key_parts: list[np.ndarray] = []
        owner_parts: list[np.ndarray] = []
        for s in range(0, len(tris), CHECK_TRIANGLES):
            check()
            t = tris[s : s + CHECK_TRIANGLES]
            i0 = self._cell_of(lo[t])
            i1 = self._cell_of(hi[t])
            nxs, nzs = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
            counts = nxs * nzs  # <= 9: the level was chosen so that the box is at most one cell wide
            rep = np.repeat(np.arange(len(t)), counts)
            k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
            cx = i0[rep, 0] + k % nxs[rep]
            cz = i0[rep, 1] + k // nxs[rep]
            key_parts.append(cz * self.nx + cx)
            owner_parts.append(t[rep])
        check()
        keys = np.concatenate(key_parts) if key_parts else np.zeros(0, np.int64)
        owners = np.concatenate(owner_parts) if owner_parts else np.zeros(0, np.int64)
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        self.tris = owners[order]
        check()
        n_cells = self.nx * self.nz
        self.dense = n_cells <= DENSE_CELLS_PER_ENTRY * len(keys) + DENSE_MIN_CELLS
        if self.dense:
            self.cell_start = np.searchsorted(keys, np.arange(n_cells + 1))
        else:
            self.keys, first = np.unique(keys, return_index=True)
            self.cell_start = np.append(first, len(keys))

    def _cell_of(self, p):
        """Cell coordinates [N,2] (int64) of points p [N,2] cm, clamped to the grid."""
        g = np.floor((p - self.origin) / self.cell)
        return np.minimum(np.maximum(g, 0), [self.nx - 1, self.nz - 1]).astype(np.int64)

    def lookup(self, q):
        """For queries q [Q,2] cm: (start [Q], count [Q]) of their cell's run in `self.tris` (count 0 outside)."""
        g = np.floor((q - self.origin) / self.cell)
        inside = (g[:, 0] >= 0) & (g[:, 0] < self.nx) & (g[:, 1] >= 0) & (g[:, 1] < self.nz)
        g = np.where(inside[:, None], g, 0).astype(np.int64)
        key = g[:, 1] * self.nx + g[:, 0]
        if self.dense:
            start = self.cell_start[key]
            count = self.cell_start[key + 1] - start
        else:
            pos = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
            found = self.keys[pos] == key
            inside &= found
            start = self.cell_start[pos]
            count = self.cell_start[pos + 1] - start
        return start, np.where(inside, count, 0)

    @property
    def nbytes(self) -> int:
        return int(self.tris.nbytes + self.cell_start.nbytes + (0 if self.dense else self.keys.nbytes))

    @property
    def max_cell_triangles(self) -> int:
        """The longest triangle list of a cell on this level."""
        return int(np.diff(self.cell_start).max(initial=0))


class MeshTerrain:
    """A triangle mesh `vertices_cm [V,3]`, `indices [T,3]`; height = highest surface under the point.

    Acceleration: a hierarchical uniform grid. Level 0's cell is 1.5x the median triangle's (x, z) extent;
    level L's is 2^L times that. Each triangle goes to the first level whose cell is at least as wide as its
    bounding box, so it is listed in at most 9 cells whatever its size: memory is O(T) and build time
    O(T log T) in the triangle count, independent of how large the triangles are. A level's cell table is
    dense when that costs O(entries), else a sorted key list. A query looks up its cell on each non-empty
    level (at most 31; normal meshes: one or two) and tests the listed triangles (`max_candidates` at most).
    Degenerate triangles (zero area in x, z) never answer and are not indexed.

    Off the mesh the answer is `off_mesh_height_cm`, or when None the height of the nearest vertex in (x, z)
    (of vertices sharing an (x, z), the highest), from a k-d tree over the distinct (x, z) positions, built
    at the first off-mesh query.

    `check` (optional, no arguments) is called between bounded steps of the indexing (every
    `CHECK_TRIANGLES` triangles, and around each level's sort) and may raise to abandon it; the exception
    propagates unchanged. `heights(..., check=)` and `to_heightfield(..., check=)` take the same hook.
    """

    kind = "mesh"

    def __init__(
        self, vertices_cm, indices, off_mesh_height_cm: float | None = None, check: Callable[[], None] | None = None
    ):
        check = check or _never
        v = np.asarray(vertices_cm, np.float64).reshape(-1, 3)
        t = np.asarray(indices, np.int64).reshape(-1, 3)
        self.v, self.t = v, t
        self.off_mesh_height_cm = off_mesh_height_cm
        self.triangle_count = len(t)
        a, b, c = v[t[:, 0]][:, [0, 2]], v[t[:, 1]][:, [0, 2]], v[t[:, 2]][:, [0, 2]]
        lo = np.minimum(np.minimum(a, b), c)
        hi = np.maximum(np.maximum(a, b), c)
        # Edge vectors for barycentric coordinates.
        self.a, self.e1, self.e2 = a, b - a, c - a
        self.y = v[t][:, :, 1]  # [T,3]
        det = self.e1[:, 0] * self.e2[:, 1] - self.e1[:, 1] * self.e2[:, 0]
        self.inv_det = np.where(np.abs(det) > 1e-12, 1.0 / np.where(det == 0, 1, det), 0.0)
        check()
        live = np.flatnonzero(self.inv_det != 0)
        self.lo: np.ndarray = lo[live].min(0) if len(live) else np.zeros(2)
        self.hi: np.ndarray = hi[live].max(0) if len(live) else np.zeros(2)
        span = np.maximum(self.hi - self.lo, 1e-6)
        extent = np.max(hi[live] - lo[live], axis=1)
        typical = float(np.median(extent)) if len(live) else 1.0
        # 1.5x the median triangle (as before the levels: normal meshes keep their cell and so their exact
        # results); at least 1e-3 cm, and coarse enough that a level spans at most 2^30 cells per axis.
        self.cell = max(typical * 1.5, 1e-3, float(span.max()) / MAX_CELLS_PER_AXIS)
        level = np.zeros(len(live), np.int64)
        big = extent > self.cell
        if big.any():
            level[big] = np.ceil(np.log2(extent[big] / self.cell)).astype(np.int64)
            level += extent > self.cell * np.exp2(level)  # rounding of log2: move up one level if still wider
        self.levels = []
        for lv in np.unique(level):
            check()
            self.levels.append(_GridLevel(self.lo, span, self.cell * 2.0**lv, live[level == lv], lo, hi, check))
        # The nearest-vertex k-d tree is built at the first off-mesh query (under a lock: a cached sampler is
        # shared by threads); `nbytes` counts it from the start so a cache's memory budget holds.
        self._tree: Any = None  # scipy.spatial.cKDTree (scipy has no type stubs)
        self._tree_lock = threading.Lock()

    def _build_nearest(self, check):
        """The k-d tree over distinct vertex (x, z) positions (first-occurrence order, so a mesh without
        duplicates gets the same tree as before), with the highest y at each position. Duplicates matter:
        cKDTree cannot split equal points, so 1M copies of one vertex made every query scan all of them."""
        from scipy.spatial import cKDTree

        check = check or _never
        xz = self.v[:, [0, 2]]
        order = np.lexsort((xz[:, 1], xz[:, 0]))
        s = xz[order]
        new = np.ones(len(s), bool)
        new[1:] = np.any(s[1:] != s[:-1], axis=1)
        starts = np.flatnonzero(new)
        first = np.minimum.reduceat(order, starts)
        top = np.maximum.reduceat(self.v[order, 1], starts)
        keep = np.argsort(first)
        check()
        tree_y = top[keep]
        tree = cKDTree(xz[first[keep]])
        check()
        return tree, tree_y

    def _nearest_vertex_heights(self, xz, check=None):
        with self._tree_lock:
            if self._tree is None:
                self._tree, self._tree_y = self._build_nearest(check)
        _, idx = self._tree.query(xz)
        return self._tree_y[idx]

    @property
    def max_candidates(self) -> int:
        """At most this many triangles are tested per query point (the longest cell lists, summed over the
        levels): a stack of overlapping triangles makes each query cost this much, whatever the index."""
        return sum(lv.max_cell_triangles for lv in self.levels)

    @property
    def nbytes(self) -> int:
        """Memory held by the sampler's arrays (vertices, triangles, barycentric set-up, grid, k-d tree), B."""
        arrays = (self.v, self.t, self.a, self.e1, self.e2, self.y, self.inv_det)
        n = sum(int(x.nbytes) for x in arrays) + sum(lv.nbytes for lv in self.levels)
        if self._tree is not None:
            n += int(
                self._tree.data.nbytes
                + self._tree.indices.nbytes
                + self._tree_y.nbytes
                + self._tree.size * _KDTREE_NODE_BYTES
            )
        elif self.off_mesh_height_cm is None:  # not built yet: what it will take at most
            n += len(self.v) * _KDTREE_BYTES_PER_POINT
        return n

    def heights(self, xz, chunk: int = 1 << 18, check: Callable[[], None] | None = None):
        """Heights [...] cm at points xz [..., 2] cm. `check` is called before each batch of at most
        `MAX_PAIRS` (point, triangle) tests and may raise to stop."""
        xz = np.asarray(xz, np.float64)
        shape = xz.shape[:-1]
        q = xz.reshape(-1, 2)
        out = np.empty(len(q))
        for s in range(0, len(q), chunk):
            out[s : s + chunk] = self._heights_flat(q[s : s + chunk], check or _never)
        return out.reshape(shape)

    def _heights_flat(self, q, check):
        out = np.full(len(q), -np.inf)
        for level in self.levels:
            start, count = level.lookup(q)
            ends = np.cumsum(count)
            s = 0
            while s < len(q):  # queries [s, e) with at most MAX_PAIRS candidates (or one query)
                base = ends[s - 1] if s else 0
                e = max(int(np.searchsorted(ends, base + MAX_PAIRS, side="right")), s + 1)
                check()
                self._test(q, out, s, start[s:e], count[s:e], level.tris)
                s = e
        miss = ~np.isfinite(out)
        if np.any(miss):
            if self.off_mesh_height_cm is not None:
                out[miss] = self.off_mesh_height_cm
            else:
                out[miss] = self._nearest_vertex_heights(q[miss], check)
        return out

    def _test(self, q, out, s, start, count, cell_tris):
        """Barycentric tests of queries q[s:s+len(count)] against their cells' triangles; max into `out`."""
        total = int(count.sum())
        if total == 0:
            return
        local = np.repeat(np.arange(len(count)), count)
        k = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        tri = cell_tris[start[local] + k]
        qi = local + s
        d = q[qi] - self.a[tri]
        u = (d[:, 0] * self.e2[tri, 1] - d[:, 1] * self.e2[tri, 0]) * self.inv_det[tri]
        w = (self.e1[tri, 0] * d[:, 1] - self.e1[tri, 1] * d[:, 0]) * self.inv_det[tri]
        eps = 1e-9
        hit = (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps) & (self.inv_det[tri] != 0)
        y = self.y[tri]
        hy = y[:, 0] + u * (y[:, 1] - y[:, 0]) + w * (y[:, 2] - y[:, 0])
        np.maximum.at(out, qi[hit], hy[hit])


def nearest_vertex_heights(vertices_cm, xz) -> np.ndarray:
    """The seed's method: the height of the nearest mesh vertex in x,z (for comparison only)."""
    from scipy.spatial import cKDTree

    v = np.asarray(vertices_cm, np.float64).reshape(-1, 3)
    _, idx = cKDTree(v[:, [0, 2]]).query(np.asarray(xz, np.float64).reshape(-1, 2))
    return v[idx, 1].reshape(np.shape(xz)[:-1])


def sampler_nbytes(terrain) -> int:
    """Memory held by a terrain sampler's arrays, bytes (0 for flat ground)."""
    return int(getattr(terrain, "nbytes", 0))


def to_heightfield(
    terrain, x_range, z_range, cell_cm: float = 4.0, max_cells: int = 4_000_000, check: Callable[[], None] | None = None
):
    """Rasterise any terrain over a rectangle (cm) into a HeightfieldTerrain (for the engine's frame loop):
    samples every `cell_cm` (coarser when that would exceed `max_cells` samples). Flat ground and
    heightfields are returned as they are.

    `check` (optional, no arguments) is called before each band of at most `CHECK_CELLS` samples and, on a
    mesh, before each batch of point-triangle tests; it may raise to abandon the rasterisation.
    """
    if isinstance(terrain, (FlatTerrain, HeightfieldTerrain)):
        return terrain
    check = check or _never
    w, h = x_range[1] - x_range[0], z_range[1] - z_range[0]
    cell = max(cell_cm, float(np.sqrt(w * h / max_cells)))
    cols, rows = int(np.ceil(w / cell)) + 1, int(np.ceil(h / cell)) + 1
    xs = x_range[0] + np.arange(cols) * cell
    zs = z_range[0] + np.arange(rows) * cell
    out = np.empty((rows, cols))
    band = max(1, CHECK_CELLS // cols)
    kwargs = {"check": check} if isinstance(terrain, MeshTerrain) else {}
    for r in range(0, rows, band):
        check()
        grid = np.stack(np.meshgrid(xs, zs[r : r + band]), -1)
        out[r : r + band] = terrain.heights(grid, **kwargs)
    return HeightfieldTerrain(x_range[0], z_range[0], cell, out)
