"""Terrain heights under many (x, z) points at once, in cm.

Every terrain answers `heights(xz[..., 2]) -> [...]`. Kinds: flat ground, a bilinear heightfield (the
reference runtime's convention), and a triangle mesh (barycentric interpolation of the highest surface
under the point, with a uniform-grid acceleration). `nearest_vertex_heights` is the seed's method, kept for
comparison. The engine's frame loop samples a heightfield; a mesh is rasterised to one first
(`to_heightfield`), and foot IK uses the exact sampler.
"""

from __future__ import annotations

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
    def extent(self):
        return (self.origin[0], self.origin[0] + (self.cols - 1) * self.cell,
                self.origin[1], self.origin[1] + (self.rows - 1) * self.cell)


def load_reference_heightmap(path) -> HeightfieldTerrain:
    """A heightmap text file of the PFNN release (rows = x), centred on the origin like the reference runtime:
    3.937 cm per cell, heights `3.0 * (value - mean)`."""
    rows = [np.array(line.split(), np.float64) for line in open(path) if line.strip()]
    data = np.array(rows)  # [w (x), h (z)]
    w, h = data.shape
    heights = HMAP_VERTICAL_SCALE * (data - data.mean())
    return HeightfieldTerrain(-w / 2 * HMAP_CELL_CM, -h / 2 * HMAP_CELL_CM, HMAP_CELL_CM, heights.T)


class MeshTerrain:
    """A triangle mesh `vertices_cm [V,3]`, `indices [T,3]`; height = highest surface under the point."""

    kind = "mesh"

    def __init__(self, vertices_cm, indices, off_mesh_height_cm: float | None = None, max_cells: int = 1 << 22):
        v = np.asarray(vertices_cm, np.float64).reshape(-1, 3)
        t = np.asarray(indices, np.int64).reshape(-1, 3)
        self.v, self.t = v, t
        self.off_mesh_height_cm = off_mesh_height_cm
        self.triangle_count = len(t)
        a, b, c = v[t[:, 0]][:, [0, 2]], v[t[:, 1]][:, [0, 2]], v[t[:, 2]][:, [0, 2]]
        lo = np.minimum(np.minimum(a, b), c)
        hi = np.maximum(np.maximum(a, b), c)
        self.lo, self.hi = lo.min(0), hi.max(0)
        span = np.maximum(self.hi - self.lo, 1e-6)
        typical = float(np.median(np.max(hi - lo, axis=1))) if len(t) else 1.0
        cell = max(typical * 1.5, float(np.sqrt(span[0] * span[1] / max_cells)), 1e-3)
        self.cell = cell
        self.nx, self.nz = int(span[0] // cell) + 1, int(span[1] // cell) + 1
        i0 = ((lo - self.lo) // cell).astype(np.int64)
        i1 = ((hi - self.lo) // cell).astype(np.int64)
        i1 = np.minimum(i1, [self.nx - 1, self.nz - 1])
        nxs, nzs = i1[:, 0] - i0[:, 0] + 1, i1[:, 1] - i0[:, 1] + 1
        counts = nxs * nzs
        tri = np.repeat(np.arange(len(t)), counts)
        k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        cx = i0[tri, 0] + k % nxs[tri]
        cz = i0[tri, 1] + k // nxs[tri]
        cell_id = cz * self.nx + cx
        order = np.argsort(cell_id, kind="stable")
        self.cell_tris = tri[order]
        self.cell_start = np.searchsorted(cell_id[order], np.arange(self.nx * self.nz + 1))
        # Edge vectors for barycentric coordinates.
        self.a, self.e1, self.e2 = a, b - a, c - a
        self.y = v[t][:, :, 1]  # [T,3]
        det = self.e1[:, 0] * self.e2[:, 1] - self.e1[:, 1] * self.e2[:, 0]
        self.inv_det = np.where(np.abs(det) > 1e-12, 1.0 / np.where(det == 0, 1, det), 0.0)
        self._kdtree = None

    def _nearest_vertex_heights(self, xz):
        if self._kdtree is None:
            from scipy.spatial import cKDTree
            self._kdtree = cKDTree(self.v[:, [0, 2]])
        _, idx = self._kdtree.query(xz)
        return self.v[idx, 1]

    def heights(self, xz, chunk: int = 1 << 18):
        xz = np.asarray(xz, np.float64)
        shape = xz.shape[:-1]
        q = xz.reshape(-1, 2)
        out = np.empty(len(q))
        for s in range(0, len(q), chunk):
            out[s:s + chunk] = self._heights_flat(q[s:s + chunk])
        return out.reshape(shape)

    def _heights_flat(self, q):
        g = np.floor((q - self.lo) / self.cell).astype(np.int64)
        inside_grid = (g[:, 0] >= 0) & (g[:, 0] < self.nx) & (g[:, 1] >= 0) & (g[:, 1] < self.nz)
        cid = np.where(inside_grid, g[:, 1] * self.nx + g[:, 0], 0)
        start = self.cell_start[cid]
        count = np.where(inside_grid, self.cell_start[cid + 1] - start, 0)
        qi = np.repeat(np.arange(len(q)), count)
        k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        tri = self.cell_tris[start[qi] + k]
        d = q[qi] - self.a[tri]
        u = (d[:, 0] * self.e2[tri, 1] - d[:, 1] * self.e2[tri, 0]) * self.inv_det[tri]
        w = (self.e1[tri, 0] * d[:, 1] - self.e1[tri, 1] * d[:, 0]) * self.inv_det[tri]
        eps = 1e-9
        hit = (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps) & (self.inv_det[tri] != 0)
        y = self.y[tri]
        hy = y[:, 0] + u * (y[:, 1] - y[:, 0]) + w * (y[:, 2] - y[:, 0])
        out = np.full(len(q), -np.inf)
        np.maximum.at(out, qi[hit], hy[hit])
        miss = ~np.isfinite(out)
        if np.any(miss):
            if self.off_mesh_height_cm is not None:
                out[miss] = self.off_mesh_height_cm
            else:
                out[miss] = self._nearest_vertex_heights(q[miss])
        return out


def nearest_vertex_heights(vertices_cm, xz) -> np.ndarray:
    """The seed's method: the height of the nearest mesh vertex in x,z (for comparison only)."""
    from scipy.spatial import cKDTree
    v = np.asarray(vertices_cm, np.float64).reshape(-1, 3)
    _, idx = cKDTree(v[:, [0, 2]]).query(np.asarray(xz, np.float64).reshape(-1, 2))
    return v[idx, 1].reshape(np.shape(xz)[:-1])


def to_heightfield(terrain, x_range, z_range, cell_cm: float = 4.0, max_cells: int = 4_000_000):
    """Rasterise any terrain over a rectangle into a HeightfieldTerrain (for the engine's frame loop)."""
    if isinstance(terrain, (FlatTerrain, HeightfieldTerrain)):
        return terrain
    w, h = x_range[1] - x_range[0], z_range[1] - z_range[0]
    cell = max(cell_cm, float(np.sqrt(w * h / max_cells)))
    cols, rows = int(np.ceil(w / cell)) + 1, int(np.ceil(h / cell)) + 1
    xs = x_range[0] + np.arange(cols) * cell
    zs = z_range[0] + np.arange(rows) * cell
    grid = np.stack(np.meshgrid(xs, zs), -1)
    return HeightfieldTerrain(x_range[0], z_range[0], cell, terrain.heights(grid))
