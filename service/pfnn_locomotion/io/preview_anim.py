"""The moving preview: the skeleton walking, drawn with matplotlib's animation module.

Left, from above: a 3 m window that follows the first character, with the terrain heights, the path, the
footfalls and every character's skeleton. Right, from the side: the first character along its path (the
horizontal axis is distance along the path, so a curved path unrolls), over the terrain profile under it,
with its footfalls. Written at the output frame rate, or every `stride`-th frame (GIF delays are whole
1/100 s, so 60 fps plays as stride 2 at 30 fps); the GIF's comment states the stride and the rate.
`.gif` uses Pillow; `.mp4` uses ffmpeg and fails with a readable error when it is not installed.
"""

from __future__ import annotations

from typing import cast

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

from ..engine.errors import RequestError
from ..engine.skeleton import HEEL_L, HEEL_R, default_skeleton
from .preview import (
    LEFT,
    PATH,
    RIGHT,
    SKELETON,
    _terrain_image,
    arrays,
    default_stride,
    distance_along_path,
    footfalls,
    path_profile,
)

WINDOW_CM = 150.0  # half the width of the following views


class PaletteGifWriter(animation.PillowWriter):
    """Pillow's GIF writer, holding each frame as a 64-colour palette image (a quarter of the memory of RGB,
    so a thousand-frame preview stays under 100 MB) and writing `comment` into the file."""

    def __init__(self, *args, comment: str = "", **kwargs):
        super().__init__(*args, **kwargs)
        self.comment = comment

    def setup(self, fig, outfile, dpi=None):
        super().setup(fig, outfile, dpi=dpi)
        self._frames: list[Image.Image] = []

    def grab_frame(self, **savefig_kwargs):
        # The canvas as the caller drew it (blitted): a savefig per frame would render the whole figure.
        rgb = Image.fromarray(np.asarray(cast(FigureCanvasAgg, self.fig.canvas).buffer_rgba())[..., :3])
        self._frames.append(rgb.quantize(64, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))

    def finish(self):
        self._frames[0].save(
            self.outfile,
            save_all=True,
            append_images=self._frames[1:],
            duration=int(round(1000 / self.fps)),
            loop=0,
            comment=self.comment.encode(),
        )


def _bone_pairs() -> np.ndarray:
    sk = default_skeleton()
    return np.array([(int(sk.parents[j]), j) for j in range(1, len(sk.names)) if sk.bone_lengths_cm[j] > 1e-6])


def _polyline(points: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Bones as one polyline `[3*B, 2]` with NaN breaks, from joint points `[31,2]`."""
    seg = np.full((len(pairs), 3, 2), np.nan)
    seg[:, 0], seg[:, 1] = points[pairs[:, 0]], points[pairs[:, 1]]
    return seg.reshape(-1, 2)


def render_animation(
    results, paths_xz, heights_fn, out_path, stride: int | None = None, title: str = "", size_in=(9.0, 3.6), dpi=80
) -> dict:
    """Write the moving preview of `results` (pb.CharacterResult list; `paths_xz` `[N,2]` cm each, may be
    empty; `heights_fn` the terrain in cm) to `out_path` (`.gif` or `.mp4`), `size_in` inches at `dpi`.
    Returns {"frames", "stride", "fps"}: frames written, the stride over the output frames, playback rate."""
    suffix = str(out_path).lower().rsplit(".", 1)[-1]
    res0 = results[0]
    stride = stride or default_stride(res0.fps)
    fps = res0.fps / stride
    comment = f"pfnn-locomotion preview: every {stride} of {res0.fps} fps output frames, played at {fps:g} fps"
    if suffix == "gif":
        writer: animation.AbstractMovieWriter = PaletteGifWriter(fps=fps, comment=comment)
    elif suffix == "mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise RequestError(
                "PREVIEW", "an .mp4 preview needs ffmpeg on PATH (e.g. apt-get install ffmpeg): use .gif"
            )
        writer = animation.FFMpegWriter(fps=fps, metadata={"comment": comment})
    else:
        raise RequestError("PREVIEW", f"{out_path}: an animated preview is .gif or .mp4")
    data = [arrays(r) for r in results]
    root, joints, contacts = data[0]
    yaw = np.asarray(res0.root_yaw_rad) if len(res0.root_yaw_rad) else np.zeros(len(root))
    facing = np.stack([np.sin(yaw), np.cos(yaw)], -1)
    along = distance_along_path(res0, root)
    pairs = _bone_pairs()

    fig, (top, side) = plt.subplots(1, 2, figsize=size_in, dpi=dpi, layout="constrained", width_ratios=[1, 1.6])
    canvas = cast(FigureCanvasAgg, fig.canvas)
    allpts = np.vstack([p for p in paths_xz if len(p)] + [r[:, [0, 2]] for r, _, _ in data])
    lo, hi = allpts.min(0) - WINDOW_CM, allpts.max(0) + WINDOW_CM
    _terrain_image(top, heights_fn, lo, hi, n=120).set_interpolation("nearest")
    for p in paths_xz:
        top.plot(p[:, 0] / 100, p[:, 1] / 100, color=PATH, lw=4, alpha=0.7)
    steps = footfalls(joints, contacts)
    for name, color, j in (("left", LEFT, HEEL_L), ("right", RIGHT, HEEL_R)):
        top.scatter(joints[steps[name], j, 0] / 100, joints[steps[name], j, 2] / 100, s=10, color=color, zorder=3)
    trail = top.plot([], [], color="black", lw=0.8, animated=True)[0]
    top_bones = [top.plot([], [], color=SKELETON, lw=1.5, zorder=4, animated=True)[0] for _ in data]
    top.set(aspect="equal", xlabel="x (m)", ylabel="z (m)")
    top.set_title("from above", fontsize=9)

    path = paths_xz[0] if len(paths_xz) else root[:, [0, 2]]
    d, h = path_profile(np.asarray(path), heights_fn)
    side.fill_between(
        d / 100, (h.min() - 100) / 100, h / 100, color="#c9b38a", alpha=0.7, label="terrain along the path"
    )
    for name, color, j in (("left", LEFT, HEEL_L), ("right", RIGHT, HEEL_R)):
        f = steps[name]
        side.scatter(along[f] / 100, joints[f, j, 1] / 100, s=12, color=color, label=f"{name} footfalls", zorder=3)
    side_bones = side.plot([], [], color=SKELETON, lw=1.5, label="skeleton", zorder=4, animated=True)[0]
    side.set(xlabel="distance along the path (m)", ylabel="height (m)")
    side.legend(loc="upper right", fontsize=7)
    side.set_title(f"{title + ': ' if title else ''}from the side, along the path", fontsize=9)
    clock = side.text(0.01, 0.97, "", fontsize=8, va="top", transform=side.transAxes, animated=True)
    page: dict = {"top": None, "side": None, "background": None, "aspect": None}
    moving = [trail, *top_bones, side_bones, clock]

    def turn_pages(k: int, layout: bool = False) -> None:
        # The views move in pages (redrawn with their ticks when the character nears an edge); between
        # page turns only the moving lines are drawn over the saved background (matplotlib's blitting).
        c, margin = root[k, [0, 2]], 0.3 * WINDOW_CM
        turned = False
        if page["top"] is None or np.any(np.abs(c - page["top"]) > WINDOW_CM - margin):
            page["top"], turned = c.copy(), True
            top.set_xlim((c[0] - WINDOW_CM) / 100, (c[0] + WINDOW_CM) / 100)
            top.set_ylim((c[1] - WINDOW_CM) / 100, (c[1] + WINDOW_CM) / 100)
        if page["side"] is None or not page["side"] + margin < along[k] < page["side"] + 4 * WINDOW_CM - margin:
            page["side"], turned = along[k] - margin, True
            lo_cm = page["side"]
            side.set_xlim(lo_cm / 100, (lo_cm + 4 * WINDOW_CM) / 100)
            under = h[(d >= lo_cm) & (d <= lo_cm + 4 * WINDOW_CM)]
            y0 = (float(under.min()) if under.size else float(h.min())) / 100 - 0.3
            side.set_ylim(y0, y0 + 4 * WINDOW_CM / 100 * (page["aspect"] or 0.6))
        if layout:
            fig.canvas.draw()
            return
        if turned:
            fig.canvas.draw()
            page["background"] = canvas.copy_from_bbox(fig.bbox)
        canvas.restore_region(page["background"])

    def draw(k: int) -> None:
        turn_pages(k)
        trail.set_data(root[: k + 1, 0] / 100, root[: k + 1, 2] / 100)
        for line, (_, jnt, _) in zip(top_bones, data):
            line.set_data(*(_polyline(jnt[min(k, len(jnt) - 1)][:, [0, 2]] / 100, pairs).T))
        s = along[k] + (joints[k][:, [0, 2]] - root[k, [0, 2]]) @ facing[k]
        side_bones.set_data(*(_polyline(np.stack([s, joints[k, :, 1]], -1) / 100, pairs).T))
        clock.set_text(f"{k / res0.fps:5.2f} s  frame {k}/{len(root)} at {res0.fps} fps")
        for artist in moving:
            artist.axes.draw_artist(artist) if artist.axes else fig.draw_artist(artist)
        fig.canvas.blit(fig.bbox)

    turn_pages(0, layout=True)
    fig.set_layout_engine("none")  # laid out once: the axes stay put while the views page along
    box = side.get_window_extent()
    page["aspect"] = box.height / box.width  # the side view keeps metres equal on both axes
    page["top"] = page["side"] = None
    frames = range(0, len(root), stride)
    with writer.saving(fig, str(out_path), dpi):
        for k in frames:
            draw(k)
            writer.grab_frame()
    plt.close(fig)
    return {"frames": len(frames), "stride": stride, "fps": fps}
