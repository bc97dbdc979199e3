"""Terrain samplers: the triangle mesh against analytic surfaces and an independent barycentric
evaluation, the heightfield against the reference runtime's formula, off-mesh and overlapping cases."""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.engine.geometry.terrain import (
    HeightfieldTerrain,
    MeshTerrain,
    load_reference_heightmap,
    nearest_vertex_heights,
    to_heightfield,
)


def grid_mesh(fn, n=40, size=400.0, jitter=0.0, seed=0):
    """A triangulated grid over [-size/2, size/2]^2 with heights fn(x, z), optionally jittered in x,z."""
    rng = np.random.default_rng(seed)
    t = np.linspace(-size / 2, size / 2, n)
    x, z = np.meshgrid(t, t)
    x = x + rng.uniform(-jitter, jitter, x.shape)
    z = z + rng.uniform(-jitter, jitter, z.shape)
    v = np.stack([x, fn(x, z), z], -1).reshape(-1, 3)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, :-1], i[1:, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return v, tris


def brute_force(v, tris, q):
    """Highest barycentric height over all triangles containing each point (slow, independent)."""
    out = np.full(len(q), -np.inf)
    for t in tris:
        A, B, C = v[t][:, [0, 2]]
        m = np.array([B - A, C - A]).T
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        uv = np.linalg.solve(m, (q - A).T).T
        inside = (uv >= -1e-9).all(1) & (uv.sum(1) <= 1 + 1e-9)
        h = v[t[0], 1] + uv[:, 0] * (v[t[1], 1] - v[t[0], 1]) + uv[:, 1] * (v[t[2], 1] - v[t[0], 1])
        out[inside] = np.maximum(out[inside], h[inside])
    return out


def test_mesh_matches_an_analytic_plane():
    plane = lambda x, z: 0.3 * x - 0.2 * z + 12.0  # noqa: E731
    v, tris = grid_mesh(plane, jitter=3.0)
    q = np.random.default_rng(1).uniform(-190, 190, (5000, 2))
    got = MeshTerrain(v, tris).heights(q)
    assert np.abs(got - plane(q[:, 0], q[:, 1])).max() < 1e-3


def test_mesh_matches_a_sine_surface_at_its_vertices_and_its_triangles_between():
    sine = lambda x, z: 20.0 * np.sin(x / 37.0) * np.cos(z / 53.0)  # noqa: E731
    v, tris = grid_mesh(sine, n=20, jitter=2.0)
    terrain = MeshTerrain(v, tris)
    inner = (np.abs(v[:, 0]) < 190) & (np.abs(v[:, 2]) < 190)
    assert np.abs(terrain.heights(v[inner][:, [0, 2]]) - sine(v[inner, 0], v[inner, 2])).max() < 1e-3
    q = np.random.default_rng(2).uniform(-180, 180, (300, 2))
    assert np.abs(terrain.heights(q) - brute_force(v, tris, q)).max() < 1e-3


def test_mesh_takes_the_highest_surface_and_has_a_defined_answer_off_it():
    floor = np.array([[-100, 0, -100], [100, 0, -100], [-100, 0, 100], [100, 0, 100]], float)
    shelf = floor[:, :] * [0.3, 0, 0.3] + [0, 50, 0]
    v = np.vstack([floor, shelf])
    tris = np.array([[0, 2, 1], [1, 2, 3], [4, 6, 5], [5, 6, 7]])
    t = MeshTerrain(v, tris)
    assert np.allclose(t.heights(np.array([[0.0, 0.0], [80.0, 80.0]])), [50.0, 0.0])
    # Off the mesh: the nearest vertex's height, or the requested off-mesh height.
    assert np.allclose(t.heights(np.array([[500.0, 0.0]])), [0.0])
    assert np.allclose(MeshTerrain(v, tris, off_mesh_height_cm=-7.0).heights(np.array([[500.0, 0.0]])), [-7.0])


def test_seed_nearest_vertex_method_is_coarser_than_barycentric():
    sine = lambda x, z: 20.0 * np.sin(x / 37.0) * np.cos(z / 53.0)  # noqa: E731
    v, tris = grid_mesh(sine, n=24)
    q = np.random.default_rng(3).uniform(-150, 150, (2000, 2))
    exact = sine(q[:, 0], q[:, 1])
    assert (
        np.abs(nearest_vertex_heights(v, q) - exact).mean() > 3 * np.abs(MeshTerrain(v, tris).heights(q) - exact).mean()
    )


def test_heightfield_is_bilinear_and_clamps_outside():
    h = np.arange(12.0).reshape(3, 4)  # rows along z, cols along x
    t = HeightfieldTerrain(10.0, 20.0, 5.0, h)
    assert np.isclose(t.heights(np.array([[10.0 + 2.5, 20.0 + 5.0]]))[0], (h[1, 0] + h[1, 1]) / 2)
    assert np.isclose(t.heights(np.array([[-1e4, -1e4]]))[0], h[0, 0])
    assert np.isclose(t.heights(np.array([[1e4, 1e4]]))[0], h[-1, -1])


def test_reference_heightmap_follows_the_reference_runtime_convention(data_root):
    path = data_root / "heightmaps" / "hmap_001_smooth.txt"
    t = load_reference_heightmap(path)
    with open(path) as f:
        data = np.array([[float(v) for v in line.split()] for line in f if line.strip()])
    w, h = data.shape
    # demo/pfnn.cpp Heightmap::sample at a grid point (x index i, z index j): 3.0 * (data[i][j] - mean).
    i, j = 123, 77
    x, z = (i - w / 2) * 3.937007874, (j - h / 2) * 3.937007874
    assert np.isclose(t.heights(np.array([[x, z]]))[0], 3.0 * (data[i, j] - data.mean()))


def test_mesh_rasterised_for_the_frame_loop_stays_close():
    sine = lambda x, z: 20.0 * np.sin(x / 37.0) * np.cos(z / 53.0)  # noqa: E731
    v, tris = grid_mesh(sine, n=60)
    mesh = MeshTerrain(v, tris)
    grid = to_heightfield(mesh, (-150, 150), (-150, 150), cell_cm=4.0)
    q = np.random.default_rng(4).uniform(-140, 140, (2000, 2))
    assert np.abs(grid.heights(q) - mesh.heights(q)).max() < 0.5
