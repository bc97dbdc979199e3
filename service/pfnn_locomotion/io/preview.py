"""One PNG that shows what an animation did: the top view (path, root track, footfalls coloured by foot)
and the side view (heel and toe heights over time against the terrain under them)."""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from ..engine.skeleton import HEEL_L, HEEL_R, TOE_L, TOE_R

W, TOP_H, SIDE_H, M = 1000, 620, 300, 40
LEFT, RIGHT = (40, 110, 230), (220, 60, 50)


def _arrays(res):
    F = res.frame_count
    return (
        np.asarray(res.root_position_cm).reshape(F, 3),
        np.asarray(res.joint_positions_cm).reshape(F, 31, 3),
        np.asarray(res.contacts).reshape(F, 4),
    )


def render_preview(results, paths_xz, heights_fn, out_path, title: str = "") -> None:
    """`results`: pb.CharacterResult list; `paths_xz`: the requested polylines `[N,2]` (cm);
    `heights_fn(xz[...,2])` the terrain (cm)."""
    img = Image.new("RGB", (W, TOP_H + SIDE_H), "white")
    d = ImageDraw.Draw(img)
    allpts = np.vstack(list(paths_xz) + [_arrays(r)[0][:, [0, 2]] for r in results])
    centre = (allpts.min(0) + allpts.max(0)) / 2
    half = np.maximum((allpts.max(0) - allpts.min(0)) / 2 + 30, 150.0)  # at least 3 m across
    lo, hi = centre - half, centre + half
    s = min((W - 2 * M) / max(hi[0] - lo[0], 1), (TOP_H - 2 * M) / max(hi[1] - lo[1], 1))

    def top(xz):
        xz = np.asarray(xz)
        return [(M + (x - lo[0]) * s, TOP_H - M - (z - lo[1]) * s) for x, z in xz]

    d.text(
        (M, 8), (title + "  top view: path (grey), root (black), footfalls left blue / right red").strip(), fill="black"
    )
    for p in paths_xz:
        d.line(top(p), fill=(170, 170, 170), width=5)
    for r in results:
        root, joints, contacts = _arrays(r)
        d.line(top(root[:, [0, 2]]), fill="black", width=1)
        for joint, ci, color in ((HEEL_L, 0, LEFT), (HEEL_R, 2, RIGHT)):
            on = (contacts[:, ci] > 0.5) | (contacts[:, ci + 1] > 0.5)  # heel or toe lands first
            starts = np.flatnonzero(on & ~np.r_[False, on[:-1]])
            for f in starts:
                x, y = top(joints[f : f + 1, joint, [0, 2]])[0]
                d.ellipse([x - 3, y - 3, x + 3, y + 3], fill=color)
    # Side view of the first character: feet heights above ground over time.
    root, joints, contacts = _arrays(results[0])
    F = len(root)
    y0 = TOP_H
    d.line([(0, y0), (W, y0)], fill=(200, 200, 200))
    d.text(
        (M, y0 + 6),
        "side view (first character): heel/toe height above the terrain under it, cm; bars = contact",
        fill="black",
    )
    feet = [(HEEL_L, LEFT, 0), (TOE_L, (120, 170, 250), 1), (HEEL_R, RIGHT, 2), (TOE_R, (250, 150, 140), 3)]
    rel = np.stack([joints[:, j, 1] - heights_fn(joints[:, j, [0, 2]]) for j, _, _ in feet], 1)
    top_cm = max(30.0, float(np.percentile(rel, 99)))
    sx = (W - 2 * M) / max(F - 1, 1)
    sy = (SIDE_H - 60) / top_cm

    def side(t, h):
        return (M + t * sx, y0 + SIDE_H - 25 - h * sy)

    d.line([side(0, 0), side(F - 1, 0)], fill=(90, 60, 20), width=2)
    for k, (_, color, ci) in enumerate(feet):
        on = contacts[:, ci] > 0.5
        band = y0 + 30 + 6 * k
        for f in np.flatnonzero(on):
            d.line([(M + f * sx, band), (M + (f + 1) * sx, band)], fill=color)
        d.line([side(t, rel[t, k]) for t in range(F)], fill=color, width=1)
    for h in (0, 5, 10, 20):
        if h <= top_cm:
            x, y = side(0, h)
            d.text((4, y - 6), f"{h}", fill="gray")
    d.text((W - 150, y0 + SIDE_H - 18), f"{F} frames @ {results[0].fps} fps", fill="gray")
    img.save(out_path)
