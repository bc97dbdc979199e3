"""Pictures of what an animation did, drawn with matplotlib (Agg, no display needed).

`render_preview` writes a still PNG: the top view (terrain heights, path, root tracks, footfalls by foot),
the heel and toe heights above the terrain over time, and the terrain profile along the first character's
path with its footfalls. `preview_anim.render_animation` writes a GIF or an MP4 of the
skeleton walking (`io.preview_anim`, which draws with the helpers here).
Inputs: `pb.CharacterResult`s (joint positions and contacts are what is drawn), the requested paths
`[N,2]` cm and the terrain `heights_fn(xz [...,2] cm) -> [...] cm`.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from ..engine.skeleton import HEEL_L, HEEL_R, TOE_L, TOE_R

LEFT, RIGHT, PATH, SKELETON = "#2a6fdb", "#d8402f", "#9a9a9a", "#111111"
FEET = (  # joint, label, colour, line style, contact column
    (HEEL_L, "left heel", LEFT, "-", 0),
    (TOE_L, "left toe", LEFT, ":", 1),
    (HEEL_R, "right heel", RIGHT, "-", 2),
    (TOE_R, "right toe", RIGHT, ":", 3),
)


def arrays(res) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Root `[F,3]`, joints `[F,31,3]` and contacts `[F,4]` of a result (cm)."""
    F = res.frame_count
    return (
        np.asarray(res.root_position_cm).reshape(F, 3),
        np.asarray(res.joint_positions_cm).reshape(F, 31, 3),
        np.asarray(res.contacts).reshape(F, 4),
    )


def footfalls(joints: np.ndarray, contacts: np.ndarray) -> dict[str, np.ndarray]:
    """Frames where each foot lands (heel or toe contact starts): {"left": [k], "right": [k]}."""
    out = {}
    for side, ci in (("left", 0), ("right", 2)):
        on = (contacts[:, ci] > 0.5) | (contacts[:, ci + 1] > 0.5)
        out[side] = np.flatnonzero(on & ~np.r_[False, on[:-1]])
    return out


def distance_along_path(res, root_cm: np.ndarray) -> np.ndarray:
    """`[F]` cm: the result's progress along its path (`path_distance_cm`), else the root's travelled distance."""
    if len(res.path_distance_cm) == len(root_cm):
        return np.asarray(res.path_distance_cm, np.float64)
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(root_cm[:, [0, 2]], axis=0), axis=-1))]


def path_profile(path_xz: np.ndarray, heights_fn, step_cm: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Distance along the polyline `[N,2]` cm and the terrain height under it, sampled every `step_cm`."""
    seg = np.linalg.norm(np.diff(path_xz, axis=0), axis=-1)
    s = np.r_[0.0, np.cumsum(seg)]
    d = np.arange(0.0, s[-1] + step_cm, step_cm)
    pts = np.stack([np.interp(d, s, path_xz[:, 0]), np.interp(d, s, path_xz[:, 1])], -1)
    return d, heights_fn(pts)


def _bounds(points_xz: np.ndarray, margin_cm: float = 50.0, least_cm: float = 300.0) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = points_xz.min(0), points_xz.max(0)
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2 + margin_cm, least_cm / 2)
    return centre - half, centre + half


def _terrain_image(ax, heights_fn, lo, hi, n: int = 160):
    gx, gz = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    h = heights_fn(np.stack([gx, gz], -1))
    extent = (lo[0] / 100, hi[0] / 100, lo[1] / 100, hi[1] / 100)
    return ax.imshow(h, origin="lower", extent=extent, cmap="Greens", alpha=0.55, interpolation="bilinear")


def render_preview(results, paths_xz, heights_fn, out_path, title: str = "") -> None:
    """A still PNG (1200 x 900 px) of `results` (pb.CharacterResult list) along `paths_xz` (`[N,2]` cm each,
    may be empty) over the terrain `heights_fn`."""
    fig = plt.figure(figsize=(12, 9), dpi=100, layout="constrained")
    grid = fig.add_gridspec(2, 2, height_ratios=[1.5, 1])
    top, feet, prof = fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    data = [arrays(r) for r in results]
    pts = np.vstack([p for p in paths_xz if len(p)] + [root[:, [0, 2]] for root, _, _ in data])
    lo, hi = _bounds(pts)
    im = _terrain_image(top, heights_fn, lo, hi)
    fig.colorbar(im, ax=top, label="terrain height (cm)", shrink=0.8)
    for k, p in enumerate(paths_xz):
        top.plot(p[:, 0] / 100, p[:, 1] / 100, color=PATH, lw=5, alpha=0.7, label="requested path" if k == 0 else None)
    for k, (root, joints, contacts) in enumerate(data):
        top.plot(root[:, 0] / 100, root[:, 2] / 100, color="black", lw=1, label="root track" if k == 0 else None)
        for side, color in (("left", LEFT), ("right", RIGHT)):
            f = footfalls(joints, contacts)[side]
            j = HEEL_L if side == "left" else HEEL_R
            label = f"{side} footfalls" if k == 0 else None
            top.scatter(joints[f, j, 0] / 100, joints[f, j, 2] / 100, s=14, color=color, label=label, zorder=3)
    top.set(xlabel="x (m)", ylabel="z (m)", aspect="equal", xlim=(lo[0] / 100, hi[0] / 100))
    top.set(ylim=(lo[1] / 100, hi[1] / 100), title=f"{title + ': ' if title else ''}top view")
    top.legend(loc="upper left", fontsize=8)
    root, joints, contacts = data[0]
    res = results[0]
    t = np.arange(len(root)) / res.fps
    for j, name, color, style, ci in FEET:
        rel = joints[:, j, 1] - heights_fn(joints[:, j, [0, 2]])
        feet.plot(t, rel, color=color, ls=style, lw=1, label=name)
        on = contacts[:, ci] > 0.5
        feet.fill_between(t, -3 - ci, -2 - ci, where=on, color=color, alpha=0.6 if style == "-" else 0.3, lw=0)
    feet.axhline(0, color="#6b4f2a", lw=1)
    feet.set(xlabel="time (s)", ylabel="height above terrain (cm)", ylim=(-7, None))
    feet.set_title(f"feet of {res.id!r}: heights, contacts below ({len(root)} frames at {res.fps} fps)", fontsize=10)
    feet.legend(loc="upper right", fontsize=8, ncols=2)
    path = paths_xz[0] if len(paths_xz) else root[:, [0, 2]]
    d, h = path_profile(np.asarray(path), heights_fn)
    prof.fill_between(d / 100, h.min() - 20, h, color="#c9b38a", alpha=0.6, label="terrain along the path")
    along = distance_along_path(res, root)
    prof.plot(along / 100, joints[:, 0, 1], color="black", lw=1, label="hips height")
    for side, color in (("left", LEFT), ("right", RIGHT)):
        f = footfalls(joints, contacts)[side]
        j = HEEL_L if side == "left" else HEEL_R
        prof.scatter(along[f] / 100, joints[f, j, 1], s=12, color=color, label=f"{side} footfalls", zorder=3)
    prof.set(xlabel="distance along the path (m)", ylabel="height (cm)")
    prof.set_title("terrain profile and footfalls", fontsize=10)
    prof.legend(loc="upper right", fontsize=8)
    fig.savefig(out_path)
    plt.close(fig)


def default_stride(fps: int, max_fps: int = 30) -> int:
    """The frame stride that keeps an animated preview at or under `max_fps` (GIF delays are 1/100 s)."""
    return max(1, int(np.ceil(fps / max_fps)))
