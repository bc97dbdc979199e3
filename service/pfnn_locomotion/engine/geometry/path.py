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

from .. import path_kernels

SPACING_CM = 2.0


def _xz(points_xz) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(points_xz, np.float64).reshape(-1, 2))


def polyline_length(points_xz: np.ndarray) -> np.ndarray:
    """Cumulative arc length `[N]` of a polyline `[N,2]`."""
    return path_kernels.polyline_length(_xz(points_xz))


def resample(points_xz: np.ndarray, spacing_cm: float = SPACING_CM) -> tuple[np.ndarray, np.ndarray]:
    """Points `[M,2]` at even arc length `spacing_cm` (last point exactly at the end) and their distances."""
    return path_kernels.resample(_xz(points_xz), float(spacing_cm))


def tangents(points_xz: np.ndarray) -> np.ndarray:
    """Unit tangents `[M,2]` of evenly spaced points `[M >= 2, 2]` (central differences)."""
    return path_kernels.tangents(_xz(points_xz))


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
    # Resampled, two box filters of `half` samples each side, resampled again at even eased arc length (the frame
    # loop indexes it directly); each sample's distance along the user's path. Compiled (`path_kernels.ease`).
    half = int(round(radius_cm / SPACING_CM / 2))
    pts, s, tan, orig_at_eased = path_kernels.ease(_xz(points_xz), SPACING_CM, half)
    return EasedPath(xz=pts, s=s, tangent=tan, radius_cm=float(radius_cm), original_at=orig_at_eased)
