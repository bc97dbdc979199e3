"""Metrics of directed motion (issue 15): facing, stillness in stands, overshoot, crossing shins, jumps.

World joint positions at 60 fps in cm, as `metrics.py`; every centimetre threshold is for the network's own
size and multiplied by the character's `scale`. Computed from the returned motion and the request only (the
benchmark, `benchmarks/quality_directing.py`, says what was asked), never with the engine's own plan.
"""

from __future__ import annotations

import numpy as np

from . import layout

# A foot may re-plant once in a stand to square up (issue 15): one stretch of at most this many frames is left
# out of its motion. Measured on the 3 s stand after a walk: the squaring-up step takes 20-30 frames.
REPLANT_FRAMES = 40
# "Off the ground" in a jump: heel and toe joints this high above the terrain (cm x scale). Planted, mocap's
# heel joint stands 8-11 cm up and its toe 3-4.4 cm (quality.md); these are about 1.5 cm above those bands.
AIRBORNE_HEEL_CM, AIRBORNE_TOE_CM = 12.5, 6.0


def angle_deg(a: np.ndarray) -> np.ndarray:
    """Absolute angles (rad, any winding) `[...]` as degrees in [0, 180]."""
    return np.degrees(np.abs(np.angle(np.exp(1j * np.asarray(a, np.float64)))))


def facing_error_deg(yaw: np.ndarray, wanted: np.ndarray, mask: np.ndarray) -> dict | None:
    """Root facing `yaw [F]` against the facing asked `wanted [F]` (rad) over the frames of `mask [F]`:
    `{"mean", "max"}` in degrees, None without frames."""
    m = np.asarray(mask, bool)
    if not m.any():
        return None
    err = angle_deg(np.asarray(yaw)[m] - np.asarray(wanted)[m])
    return {"mean": float(err.mean()), "max": float(err.max())}


def segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Closest distance between the segments `p0-p1` and `q0-q1` (`[F,3]` each, cm) per frame `[F]`
    (Ericson, Real-Time Collision Detection 5.1.9, with parallel and degenerate segments handled)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1)
    b, c, f = np.sum(d1 * d2, -1), np.sum(d1 * r, -1), np.sum(d2 * r, -1)
    eps = 1e-9
    denom = a * e - b * b
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.maximum(denom, eps), 0.0, 1.0), 0.0)
    t = (b * s + f) / np.maximum(e, eps)
    # t outside [0, 1]: clamp it and recompute s for it.
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t != t_c, np.clip((b * t_c - c) / np.maximum(a, eps), 0.0, 1.0), s)
    t = t_c
    gap = (p0 + d1 * s[:, None]) - (q0 + d2 * t[:, None])
    return np.linalg.norm(gap, axis=-1)


def shin_gap_cm(joints: np.ndarray) -> np.ndarray:
    """Per frame `[F]`, the closest the two knee-to-heel segments of joints `[F,31,3]` come (cm): the legs'
    bone centre lines; 0 when the shins pass through each other."""
    j = np.asarray(joints, np.float64)
    return segment_distance(j[:, layout.KNEE_L], j[:, layout.HEEL_L], j[:, layout.KNEE_R], j[:, layout.HEEL_R])


def _max_from(p: np.ndarray, ref: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p - ref, axis=-1).reshape(len(p), -1).max(1)


def motion_with_one_replant(points: np.ndarray, replant_frames: int = REPLANT_FRAMES) -> float:
    """How far a planted foot moves over a stand, one re-plant allowed: `points [W,K,3]` (its heel and toe
    joints per frame, cm). The stand is split into a stretch before and one after a left-out stretch of at
    most `replant_frames` (placed where it leaves the least motion); the answer is the largest distance of
    a point from where it stood at the start of its stretch (before) or at the end (after), cm."""
    p = np.asarray(points, np.float64)
    W = len(p)
    if W == 0:
        return 0.0
    before = np.maximum.accumulate(_max_from(p, p[0]))  # [W]: motion over frames 0..a
    after = np.maximum.accumulate(_max_from(p, p[-1])[::-1])[::-1]  # [W]: motion over frames b..W-1
    best = float(before[-1])
    for a in range(W):
        b = a + replant_frames + 1
        lo = float(before[a - 1]) if a > 0 else 0.0
        hi = float(after[b]) if b < W else 0.0
        best = min(best, max(lo, hi))
    return best


def stand_stillness(root_xz: np.ndarray, joints: np.ndarray, window: slice) -> dict:
    """Root drift and foot motion over the frames of a stand `window`: root `[F,2]` and joints `[F,31,3]`
    (cm). `{"root_drift_cm"}`: the largest distance of the root from where it is at the window's start;
    `{"foot_motion_cm"}`: the larger foot's `motion_with_one_replant` (heel and toe joints)."""
    r = np.asarray(root_xz, np.float64)[window]
    j = np.asarray(joints, np.float64)[window]
    if len(r) == 0:
        return {"root_drift_cm": 0.0, "foot_motion_cm": 0.0}
    drift = float(np.linalg.norm(r - r[0], axis=-1).max())
    feet = [[layout.HEEL_L, layout.TOE_L], [layout.HEEL_R, layout.TOE_R]]
    motion = max(motion_with_one_replant(j[:, f]) for f in feet)
    return {"root_drift_cm": drift, "foot_motion_cm": motion}


def overshoot_cm(root_xz: np.ndarray, path_xz: np.ndarray, near_end: np.ndarray) -> float:
    """How far the root `[F,2]` passes the drawn path's end `path_xz [N,2]` along its last direction, over
    the frames `near_end [F]` (bool: near the end, so a closed path's start does not count), cm (>= 0)."""
    p = np.asarray(path_xz, np.float64)
    d = p[-1] - p[-2]
    d = d / max(float(np.linalg.norm(d)), 1e-9)
    past = (np.asarray(root_xz, np.float64) - p[-1]) @ d
    m = np.asarray(near_end, bool)
    return float(max(past[m].max(), 0.0)) if m.any() else 0.0


def airborne(joints: np.ndarray, heights_fn, scale: float = 1.0) -> np.ndarray:
    """Frames `[F]` (bool) with both feet off the ground: every heel and toe joint of joints `[F,31,3]` above
    the terrain (`heights_fn(xz [F,2]) -> [F]`, cm) by AIRBORNE_HEEL_CM / AIRBORNE_TOE_CM x `scale`."""
    up = []
    for j, lift in zip(layout.FOOT_JOINTS, (AIRBORNE_HEEL_CM, AIRBORNE_TOE_CM) * 2):
        up.append(joints[:, j, 1] - heights_fn(joints[:, j, [0, 2]]) > lift * scale)
    return np.all(up, axis=0)


def hips_height(joints: np.ndarray, heights_fn) -> np.ndarray:
    """The hips' height above the terrain under them, `[F]` cm."""
    return joints[:, layout.HIPS, 1] - heights_fn(joints[:, layout.HIPS, [0, 2]])
