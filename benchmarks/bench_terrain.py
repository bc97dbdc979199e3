"""Terrain sampling speed: 100k height queries on a 1M-triangle mesh (uniform-grid barycentric), next to the
seed's nearest-vertex method, the bilinear heightfield and the mesh rasterised for the frame loop.

    python benchmarks/bench_terrain.py [--json FILE] [--triangles 1000000] [--queries 100000]
"""

from __future__ import annotations

import argparse
import json
import time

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


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json")
    ap.add_argument("--triangles", type=int, default=1_000_000)
    ap.add_argument("--queries", type=int, default=100_000)
    args = ap.parse_args()
    v, tris = sine_mesh(args.triangles)
    q = np.random.default_rng(0).uniform(-9000, 9000, (args.queries, 2))
    mesh, build_s = timed(lambda: MeshTerrain(v, tris))
    exact, mesh_s = timed(lambda: mesh.heights(q))
    _, mesh_again_s = timed(lambda: mesh.heights(q))
    _, nearest_s = timed(lambda: nearest_vertex_heights(v, q))
    grid, raster_s = timed(lambda: to_heightfield(mesh, (-9000, 9000), (-9000, 9000), cell_cm=4.0))
    _, grid_s = timed(lambda: grid.heights(q))
    rows = [
        {"method": "mesh grid build", "seconds": build_s},
        {"method": "mesh barycentric (highest surface)", "seconds": mesh_s},
        {"method": "mesh barycentric, again", "seconds": mesh_again_s},
        {"method": "seed nearest vertex (incl. k-d tree)", "seconds": nearest_s},
        {"method": f"rasterise to {grid.rows}x{grid.cols} heightfield", "seconds": raster_s},
        {"method": "heightfield bilinear", "seconds": grid_s},
    ]
    print(f"{len(tris)} triangles, {len(q)} queries")
    for r in rows:
        print(f"  {r['method']:42} {r['seconds'] * 1000:9.1f} ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"triangles": int(len(tris)), "queries": int(len(q)), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
