"""Hostile terrains (issue 13): a mesh's preparation is bounded by its triangle and vertex counts, not by
triangle sizes or duplicate vertices; it can be cancelled; the limits and the terrain cache count vertices
and bytes."""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pfnn_locomotion.engine.geometry import terrain as terrain_mod
from pfnn_locomotion.engine.geometry.terrain import MeshTerrain, to_heightfield
from pfnn_locomotion.engine.specs import Limits
from pfnn_locomotion.proto import locomotion_pb2 as pb

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from bench_terrain import attack_mesh, duplicate_vertex_mesh
from pfnn_locomotion.server.limits import ServiceError, check_terrain_size
from pfnn_locomotion.server.terrain_cache import TerrainCache
from tests.test_terrain import brute_force, grid_mesh


class Stop(Exception):
    pass


def counting_check(stop_after=None):
    calls = []

    def check():
        calls.append(None)
        if stop_after is not None and len(calls) >= stop_after:
            raise Stop

    return check, calls


def test_the_42kb_attack_mesh_indexes_in_bounded_memory_and_time_and_stays_exact():
    import scipy.spatial  # noqa: F401  (its first import is not the index's cost)

    v, tris = attack_mesh()
    assert len(tris) == 1009 and np.abs(v).max() == 1e6
    tracemalloc.start()
    started = time.perf_counter()
    mesh = MeshTerrain(v, tris)
    seconds = time.perf_counter() - started
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # Before: 8.8 s and 2.1 GB (each huge triangle listed in ~4M grid cells). Now: ~5 ms and < 1 MB.
    assert seconds < 2.0 and peak < 50 * 2**20, (seconds, peak)
    assert mesh.nbytes < 5 * 2**20
    rng = np.random.default_rng(5)
    small_corners = v[:3003:3, [0, 2]]
    q = np.concatenate(
        [
            small_corners[:200] + rng.uniform(0, 0.5, (200, 2)) * [1, 0.4],  # on small triangles
            rng.uniform(-600, 600, (300, 2)),  # mostly on the huge ones
            rng.uniform(-9e5, 9e5, (100, 2)),
        ]
    )
    expected = brute_force(v, tris, q)
    assert (expected[:200] >= 0).all() and np.isfinite(expected[200:500]).all()  # small ones above huge ones
    got = mesh.heights(q)
    on = np.isfinite(expected)
    assert np.abs(got[on] - expected[on]).max() < 1e-6
    assert np.isin(got[~on], v[:, 1]).all()  # off every triangle: a vertex's height


def test_triangles_of_every_size_at_once_match_the_brute_force_highest_surface():
    rng = np.random.default_rng(7)
    n = 600
    centre = rng.uniform(-2000, 2000, (n, 1, 3))
    size = np.exp(rng.uniform(np.log(0.5), np.log(3000), (n, 1, 1)))  # 0.5 cm .. 30 m: many grid levels
    v = (centre + rng.uniform(-1, 1, (n, 3, 3)) * size).reshape(-1, 3)
    tris = np.arange(len(v)).reshape(-1, 3)
    mesh = MeshTerrain(v, tris)
    assert len(mesh.levels) > 5
    q = np.concatenate([rng.uniform(-2500, 2500, (1500, 2)), v[::7, [0, 2]] + rng.normal(0, 0.1, (len(v[::7]), 2))])
    expected = brute_force(v, tris, q)
    got = mesh.heights(q)
    on = np.isfinite(expected)
    assert on.sum() > 500
    assert np.abs(got[on] - expected[on]).max() < 1e-6


def test_a_mesh_of_one_vertex_repeated_answers_fast_and_with_that_vertex():
    v, tris = duplicate_vertex_mesh(1_000_000)
    q = np.random.default_rng(8).uniform(-1000, 1000, (100_000, 2))
    q[:10] = [10.0, -20.0]  # on the (degenerate) triangles themselves
    started = time.perf_counter()
    heights = MeshTerrain(v, tris).heights(q)
    # Before: ~2 ms a query (the k-d tree could not split equal points: a scan of 1M), 200 s for these.
    assert time.perf_counter() - started < 3.0
    assert np.all(heights == 3.0)


def test_off_mesh_answer_with_duplicates_is_the_nearest_position_and_its_highest_vertex():
    v, tris = grid_mesh(lambda x, z: 0.1 * x, n=12, size=100.0)
    rng = np.random.default_rng(9)
    copies = np.repeat(v, 40, axis=0)
    copies[:, 1] += rng.uniform(-5, 5, len(copies))  # the same (x, z) at 40 heights
    tris_copies = tris * 40 + rng.integers(0, 40, tris.shape)
    mesh = MeshTerrain(copies, tris_copies)
    q = rng.uniform(-300, 300, (400, 2))
    q = q[np.abs(q).max(1) > 55]  # off the mesh
    d = np.linalg.norm(v[None, :, [0, 2]] - q[:, None], axis=2)
    nearest = np.argmin(d, axis=1)
    top = copies[:, 1].reshape(-1, 40).max(1)
    assert np.array_equal(mesh.heights(q), top[nearest])


def test_a_normal_mesh_keeps_one_grid_level_and_its_cell():
    v, tris = grid_mesh(lambda x, z: 0 * x, n=30, jitter=2.0)
    mesh = MeshTerrain(v, tris)
    assert len(mesh.levels) == 1 and mesh.levels[0].dense
    extent = np.ptp(v[tris][:, :, [0, 2]], axis=1).max(1)
    assert mesh.cell == pytest.approx(1.5 * np.median(extent))


def test_the_check_hook_runs_every_bounded_step_and_stops_indexing():
    v, tris = grid_mesh(lambda x, z: 0 * x, n=400, size=4000.0)  # 318k triangles
    steps = len(tris) // terrain_mod.CHECK_TRIANGLES
    check, calls = counting_check()
    MeshTerrain(v, tris, check=check)
    assert len(calls) >= steps
    check, calls = counting_check(stop_after=2)
    with pytest.raises(Stop):
        MeshTerrain(v, tris, check=check)
    assert len(calls) == 2


def test_the_check_hook_stops_rasterisation():
    v, tris = grid_mesh(lambda x, z: 0 * x, n=40)
    mesh = MeshTerrain(v, tris)
    rows = 500 * 500 // terrain_mod.CHECK_CELLS
    check, calls = counting_check()
    full = to_heightfield(mesh, (-1000, 1000), (-1000, 1000), cell_cm=4.0, check=check)
    assert len(calls) >= rows and full.rows == 501
    assert np.array_equal(full.h, to_heightfield(mesh, (-1000, 1000), (-1000, 1000), cell_cm=4.0).h)
    check, calls = counting_check(stop_after=3)
    with pytest.raises(Stop):
        to_heightfield(mesh, (-1000, 1000), (-1000, 1000), cell_cm=4.0, check=check)
    assert len(calls) == 3


def mesh_message(v, tris) -> pb.Terrain:
    t = pb.Terrain()
    t.mesh.vertices_cm.extend(np.asarray(v, float).reshape(-1).tolist())
    t.mesh.indices.extend(np.asarray(tris).reshape(-1).tolist())
    return t


def test_terrain_size_counts_vertices_too():
    v, tris = duplicate_vertex_mesh(3000)
    msg = mesh_message(v, tris[:1])  # one triangle, 3000 vertices
    assert check_terrain_size(msg, Limits(max_mesh_vertices=3000)) == 1
    with pytest.raises(ServiceError) as err:
        check_terrain_size(msg, Limits(max_mesh_vertices=2999))
    assert err.value.code == "RESOURCE_EXHAUSTED" and "3000 vertices" in str(err.value)
    assert "terrain.mesh.vertices_cm" in str(err.value)
    hf = pb.Terrain()
    hf.heightfield.rows, hf.heightfield.cols = 1, 10_000  # no triangles, 10k samples
    with pytest.raises(ServiceError):
        check_terrain_size(hf, Limits(max_mesh_vertices=9_999))


def test_the_cache_counts_bytes_evicts_the_least_recent_and_refuses_what_cannot_fit():
    meshes = [grid_mesh(lambda x, z, k=k: k + 0 * x, n=20) for k in range(4)]
    msgs = [mesh_message(*m) for m in meshes]
    samplers = [MeshTerrain(*m) for m in meshes]
    one = msgs[0].ByteSize() + samplers[0].nbytes
    assert samplers[0].nbytes > 10 * msgs[0].ByteSize() > 0  # the built arrays dominate
    cache = TerrainCache(capacity=100, max_bytes=int(2.5 * one))
    ids = [cache.put(m, 722, s)[0] for m, s in zip(msgs[:2], samplers)]
    assert cache.nbytes == 2 * one and len(cache) == 2
    cache.get(ids[0])  # now the most recent
    ids.append(cache.put(msgs[2], 722, samplers[2])[0])
    assert len(cache) == 2 and cache.nbytes <= cache.max_bytes
    assert cache.get_sampler(ids[0]) is samplers[0] and cache.get(ids[2]) is msgs[2]
    with pytest.raises(Exception) as err:
        cache.get(ids[1])
    assert getattr(err.value, "code", None) == "NOT_FOUND"
    assert cache.put(msgs[0], 722)[1] is True  # already cached: not counted twice
    assert cache.nbytes == 2 * one
    with pytest.raises(ServiceError) as err:
        TerrainCache(max_bytes=one - 1).put(msgs[3], 722, samplers[3])
    assert err.value.code == "RESOURCE_EXHAUSTED"
    assert "--terrain-cache-mb" in str(err.value) and "decimate" in str(err.value)
    assert len(cache) == 2  # a refusal evicts nothing


def test_a_deep_stack_of_triangles_is_tested_in_bounded_batches_with_the_same_answer(monkeypatch):
    rng = np.random.default_rng(10)
    n = 300
    centre = rng.uniform(-50, 50, (n, 1, 3))
    v = (centre + rng.uniform(-1, 1, (n, 3, 3)) * [400, 30, 400]).reshape(-1, 3)  # all overlap the middle
    tris = np.arange(len(v)).reshape(-1, 3)
    mesh = MeshTerrain(v, tris)
    assert mesh.max_candidates > 100
    q = rng.uniform(-100, 100, (2000, 2))
    whole = mesh.heights(q)
    monkeypatch.setattr(terrain_mod, "MAX_PAIRS", 1000)  # many batches, some of a single query
    check, calls = counting_check()
    assert np.array_equal(mesh.heights(q, check=check), whole)
    assert len(calls) >= 2000 * 100 // 1000
    on = np.isfinite(brute_force(v, tris, q[:200]))
    assert np.abs(whole[:200][on] - brute_force(v, tris, q[:200])[on]).max() < 1e-6
