"""Paths on the ground plane: arc length, positions and tangents at any distance, corner easing.

A path is the user's polyline in world x,z (cm). It is resampled at a fixed spacing, then eased: a
moving average over arc length rounds every corner, so the character turns over several frames instead
of snapping. Each pass of a box filter of width w moves a point by at most w/2, so two passes of width
`radius` keep the eased path within `radius` of the original. Distances given by the user (gait segments)
stay distances along the original path; `to_eased` maps them.
"""

from __future__ import annotations

import dataclasses

import numpy as np

SPACING_CM = 2.0


def polyline_length(points_xz: np.ndarray) -> np.ndarray:
    """Cumulative arc length `[N]` of a polyline `[N,2]`."""
    seg = np.linalg.norm(np.diff(points_xz, axis=0), axis=-1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample(points_xz: np.ndarray, spacing_cm: float = SPACING_CM) -> tuple[np.ndarray, np.ndarray]:
    """Points `[M,2]` at even arc length `spacing_cm` (last point exactly at the end) and their distances."""
    pts = np.asarray(points_xz, np.float64)
    cum = polyline_length(pts)
    keep = np.r_[True, np.diff(cum) > 1e-9]
    pts, cum = pts[keep], cum[keep]
    n = max(int(np.ceil(cum[-1] / spacing_cm)), 1)
    s = np.linspace(0.0, cum[-1], n + 1)
    return np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], -1), s


def _box_filter(pts: np.ndarray, half: int) -> np.ndarray:
    """Moving average of `2*half+1` samples, ends extended along their tangents (so ends stay put)."""
    if half < 1 or len(pts) < 3:
        return pts
    d0 = pts[1] - pts[0]
    d1 = pts[-1] - pts[-2]
    k = np.arange(half, 0, -1)[:, None]
    padded = np.concatenate([pts[0] - k * d0, pts, pts[-1] + k[::-1] * d1])
    c = np.cumsum(np.vstack([np.zeros((1, 2)), padded]), axis=0)
    w = 2 * half + 1
    return (c[w:] - c[:-w]) / w


@dataclasses.dataclass(frozen=True)
class EasedPath:
    """A path resampled at `SPACING_CM` and eased, then resampled again at even eased arc length."""

    xz: np.ndarray  # [M,2] eased positions at even spacing
    s: np.ndarray  # [M] distance along the eased path
    tangent: np.ndarray  # [M,2] unit tangents of the eased path
    radius_cm: float
    original_at: np.ndarray  # [M] distance along the user's path of each eased sample

    @property
    def length(self) -> float:
        """Length of the eased path, cm."""
        return float(self.s[-1])

    @property
    def spacing(self) -> float:
        """Distance between consecutive samples, cm (about SPACING_CM)."""
        return float(self.s[1] - self.s[0]) if len(self.s) > 1 else SPACING_CM

    def to_eased(self, original_distance: np.ndarray | float) -> np.ndarray:
        """Map distances along the user's path (cm, any shape) to distances along the eased path (cm)."""
        return np.interp(original_distance, self.original_at, self.s)


def ease(points_xz: np.ndarray, radius_cm: float) -> EasedPath:
    """Resample and round the corners of a polyline `[N,2]` (world x,z, cm) within `radius_cm` of it."""
    orig, s0 = resample(points_xz)
    half = int(round(radius_cm / SPACING_CM / 2))
    filtered = _box_filter(_box_filter(orig, half), half)
    # Resample the eased curve at even arc length too (the frame loop indexes it directly).
    fs = polyline_length(filtered)
    fs = np.maximum.accumulate(fs + np.arange(len(fs)) * 1e-9)
    pts, s = resample(filtered)
    orig_at_eased = np.interp(s, fs, s0)  # distance along the user's path for each eased sample
    tan = np.gradient(pts, axis=0)
    norm = np.linalg.norm(tan, axis=-1, keepdims=True)
    tan = tan / np.maximum(norm, 1e-12)
    return EasedPath(xz=pts, s=s, tangent=tan, radius_cm=float(radius_cm), original_at=orig_at_eased)
