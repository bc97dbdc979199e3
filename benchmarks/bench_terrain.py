"""Terrain sampling speed and index memory: a 1M-triangle mesh (hierarchical-grid barycentric), next to the
seed's nearest-vertex method, the bilinear heightfield and the mesh rasterised for the frame loop; and the
hostile meshes of issue 13 (a 42 KB upload with 8 triangles 20 km wide; a mesh whose vertices are all one
point), whose preparation must stay bounded in time and memory.

    python benchmarks/bench_terrain.py [--json FILE] [--triangles 1000000] [--queries 100000]

Build times are measured without tracemalloc; peak memory (tracemalloc, Python-visible allocations,
numpy's included) in a second build.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc

import numpy as np

from pfnn_locomotion.engine.geometry.terrain import MeshTerrain, nearest_vertex_heights, to_heightfield


def sine_mesh(triangles: int, size: float = 20000.0):
    n = int(np.sqrt(triangles / 2)) + 1
    t = np.linspace(-size / 2, size / 2, n)
    x, z = np.meshgrid(t, t)
    v = np.stack([x, 30 * np.sin(x / 170) * np.cos(z / 230), z], -1).reshape(-1, 3)
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1], i[:-1, 1:], i[1:, :-1], i[1:, 1:]
    return v, np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])


def attack_mesh(small: int = 1001, huge: int = 8, seed: int = 0):
    """Issue 13's 42 KB upload: `small` triangles with 1 cm legs scattered over +-500 cm (heights 0..0.5),
    plus `huge` triangles with corners at +-1e6 cm (flat, below them at heights -5, -6, ...). Returns
    (vertices [V,3] cm, indices [T,3])."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-500, 500, (small, 1, 3)) * [1, 0, 1]
    tris = base + np.array([[0, 0, 0], [1, 0.5, 0], [0, 0.2, 1]])
    r = 1e6
    big = [[[-r, -5 - k, -r * (1 if k % 2 else -1)], [r, -5 - k, -r], [k, -5 - k, r]] for k in range(huge)]
    v = np.concatenate([tris.reshape(-1, 3), np.array(big, float).reshape(-1, 3)])
    return v, np.arange(len(v)).reshape(-1, 3)


def duplicate_vertex_mesh(vertices: int = 1_000_000):
    """Issue 13's 12 MB upload: `vertices` copies of one vertex, joined into degenerate triangles."""
    v = np.tile([[10.0, 3.0, -20.0]], (vertices, 1))
    return v, np.arange(vertices - vertices % 3).reshape(-1, 3)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def peak_mib(fn) -> float:
    """Peak traced memory of fn(), MiB."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def build_row(name: str, v, tris) -> tuple[MeshTerrain, dict]:
    mesh, build_s = timed(lambda: MeshTerrain(v, tris))
    return mesh, {
        "method": f"{name}: index build",
        "seconds": build_s,
        "peak_mib": peak_mib(lambda: MeshTerrain(v, tris)),
        "index_mib": mesh.nbytes / 2**20,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--queries", type=int, default=100_000)
    args = ap.parse_args()
    import scipy.spatial  # noqa: F401  (imported once up front, not inside the first timed build)

    v, tris = sine_mesh(args.triangles)
    q = np.random.default_rng(0).uniform(-9000, 9000, (args.queries, 2))
    mesh, build = build_row(f"{len(tris)} triangles", v, tris)
    exact, mesh_s = timed(lambda: mesh.heights(q))
    _, mesh_again_s = timed(lambda: mesh.heights(q))
    _, nearest_s = timed(lambda: nearest_vertex_heights(v, q))
    grid, raster_s = timed(lambda: to_heightfield(mesh, (-9000, 9000), (-9000, 9000), cell_cm=4.0))
    _, grid_s = timed(lambda: grid.heights(q))
    av, at = attack_mesh()
    attack, attack_build = build_row(f"attack mesh ({len(at)} triangles, 8 of 2e6 cm)", av, at)
    aq = np.random.default_rng(1).uniform(-600, 600, (args.queries, 2))
    _, attack_s = timed(lambda: attack.heights(aq))
    dv, dt = duplicate_vertex_mesh()
    dup, dup_build = build_row(f"duplicate vertices ({len(dv)} copies)", dv, dt)
    _, dup_s = timed(lambda: dup.heights(aq))
    rows = [
        build,
        {"method": "mesh barycentric (highest surface)", "seconds": mesh_s},
        {"method": "mesh barycentric, again", "seconds": mesh_again_s},
        {"method": "seed nearest vertex (incl. k-d tree)", "seconds": nearest_s},
        {"method": f"rasterise to {grid.rows}x{grid.cols} heightfield", "seconds": raster_s},
        {"method": "heightfield bilinear", "seconds": grid_s},
        attack_build,
        {"method": "attack mesh: queries over +-600 cm", "seconds": attack_s},
        dup_build,
        {"method": "duplicate vertices: off-mesh queries", "seconds": dup_s},
    ]
    print(f"{len(q)} queries per row")
    print(f"  {'':58} {'time':>10} {'peak':>10} {'index':>10}")
    for r in rows:
        mem = f"{r['peak_mib']:7.1f} MiB {r['index_mib']:6.1f} MiB" if "peak_mib" in r else ""
        print(f"  {r['method']:58} {r['seconds'] * 1000:7.1f} ms {mem}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"triangles": int(len(tris)), "queries": int(len(q)), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
