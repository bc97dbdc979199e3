"""Motion-quality metrics of `docs/quality.md` (shared/docs), on world joint positions at 60 fps, in cm.

Used by the tests (properties on small scenes) and by `benchmarks/quality.py` (the full table, engine and
mocap side by side). All functions take plain arrays: `joints [F,31,3]`, `contacts [F,4]`.
Every centimetre threshold is for the network's own size (quality.md): a function with a threshold takes the
character's `scale` and multiplies it (a character at scale 2 stands with its heels 2 x 9 cm up).
"""

from __future__ import annotations

import numpy as np

from . import finish_kernels, layout
from .geometry.path import resample
from .skeleton import FOOT_JOINTS, default_skeleton, forward_kinematics

MOCAP_CONTACT_DISP2 = 0.15  # cm^2 per frame: a mocap foot joint slower than this is in contact (quality.md)
HEEL_CLEAR, TOE_CLEAR = 5.0, 2.0  # penetration counts a heel below 5 cm, a toe below 2 cm (quality.md)
BVH_SCALE = 5.644  # the release's BVH offsets times this are the network's centimetres (pfnn-runtime.md)


def mocap_contacts(joints: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Contacts `[F,4]` bool (FOOT_JOINTS order) of mocap joints `[F,31,3]` (cm) from foot joint speeds
    (squared horizontal displacement below 0.15 x scale^2 cm^2 per frame)."""
    feet = joints[:, list(FOOT_JOINTS)][..., [0, 2]]
    d2 = np.sum(np.diff(feet, axis=0) ** 2, -1)
    return np.vstack([d2[:1], d2]) < MOCAP_CONTACT_DISP2 * scale * scale


def foot_skate(joints: np.ndarray, contacts: np.ndarray) -> dict:
    """Mean horizontal displacement per frame of heels and toes while in contact: joints `[F,31,3]` (cm),
    contacts `[F,4]` (> 0.5 is in contact) -> `{"heel", "toe"}` in cm/frame."""
    feet = joints[:, list(FOOT_JOINTS)][..., [0, 2]]
    disp = np.linalg.norm(np.diff(feet, axis=0), axis=-1)  # [F-1,4]
    c = np.asarray(contacts)[1:] > 0.5
    c = c & (np.asarray(contacts)[:-1] > 0.5)
    heels, toes = layout.CONTACT_HEELS, layout.CONTACT_TOES
    heel = disp[:, heels][c[:, heels]]
    toe = disp[:, toes][c[:, toes]]
    return {"heel": float(heel.mean()) if heel.size else 0.0, "toe": float(toe.mean()) if toe.size else 0.0}


def penetration(joints: np.ndarray, heights_fn, scale: float = 1.0) -> dict:
    """Largest depth (cm) of a heel/toe below terrain + clearance (heel 5, toe 2 cm, x `scale`), and the
    share of frames with any: joints `[F,31,3]` (cm), `heights_fn(xz [n,2]) -> [n]` (cm) ->
    `{"max_cm", "frames_share"}`. The four foot joints' ground in one query (heights are per point)."""
    feet = np.asarray(joints)[:, list(FOOT_JOINTS)]  # [F,4,3]
    ground = np.asarray(heights_fn(feet[..., [0, 2]].reshape(-1, 2))).reshape(feet.shape[:2])
    clear = np.array([HEEL_CLEAR, TOE_CLEAR, HEEL_CLEAR, TOE_CLEAR]) * scale
    depth = ground + clear - feet[..., 1]
    return {"max_cm": float(max(depth.max(), 0.0)), "frames_share": float(np.mean((depth > 0).any(1)))}


def float_height(joints: np.ndarray, contacts: np.ndarray, heights_fn) -> dict:
    """Mean height (cm) above the terrain of contact-labelled heels and toes (mocap: heel 8-11, toe 3-4.4):
    joints `[F,31,3]`, contacts `[F,4]`, `heights_fn(xz [n,2]) -> [n]` -> `{"heel", "toe"}`."""
    out = {}
    for name, idx in (("heel", layout.CONTACT_HEELS), ("toe", layout.CONTACT_TOES)):
        vals = []
        for k in idx:
            j = FOOT_JOINTS[k]
            c = np.asarray(contacts)[:, k] > 0.5
            if c.any():
                vals.append(joints[c, j, 1] - heights_fn(joints[c][:, j, [0, 2]]))
        out[name] = float(np.concatenate(vals).mean()) if vals else 0.0
    return out


def path_deviation(root_xz: np.ndarray, path_xz: np.ndarray) -> dict:
    """Horizontal distance from the root `[F,2]` to the nearest point of the polyline `[N,2]` (cm): mean and
    max, `{"mean_cm", "max_cm"}`."""
    best = np.empty(len(root_xz))
    finish_kernels.path_distances(
        np.ascontiguousarray(root_xz, np.float64), np.ascontiguousarray(path_xz, np.float64), best
    )  # compiled: every frame against every segment
    return {"mean_cm": float(best.mean()), "max_cm": float(best.max())}


def max_yaw_step_deg(yaw_rad: np.ndarray) -> float:
    """Largest change of facing between consecutive frames of `yaw_rad [F]`, degrees."""
    d = np.diff(np.unwrap(yaw_rad))
    return float(np.degrees(np.abs(d)).max()) if len(d) else 0.0


def joint_acceleration(joints: np.ndarray) -> np.ndarray:
    """Largest joint acceleration per frame `[F-2]` of joints `[F,31,3]` (cm), cm/frame^2."""
    acc = joints[2:] - 2 * joints[1:-1] + joints[:-2]
    return np.linalg.norm(acc, axis=-1).max(-1)


def transition_ratio(joints: np.ndarray, gait_change_frames, window: int = 30) -> float | None:
    """Largest joint acceleration within `window` frames of a gait change over the largest in the steady
    stretches around it (a robust max: the 99th percentile, so a single glitch does not decide). Joints
    `[F,31,3]` (cm), frame indices; None without a change or without steady frames."""
    if len(gait_change_frames) == 0:
        return None
    acc = joint_acceleration(joints)
    near = np.zeros(len(acc), bool)
    for f in gait_change_frames:
        near[max(f - window, 0) : f + window] = True
    if near.all() or not near.any():
        return None
    return float(np.percentile(acc[near], 99) / max(np.percentile(acc[~near], 99), 1e-9))


def cadence_steps_per_s(contacts: np.ndarray, fps: int = layout.INTERNAL_FPS) -> float:
    """Steps per second from the touchdowns (heel or toe, whichever lands first) of both feet, contacts
    `[F,4]` at `fps`."""
    c = np.asarray(contacts) > 0.5
    steps = 0
    for heel, toe in zip(layout.CONTACT_HEELS, layout.CONTACT_TOES):
        on = c[:, heel] | c[:, toe]
        steps += int(np.sum(on[1:] & ~on[:-1]))
    return steps / (len(c) / fps)


def bone_length_change(joints: np.ndarray, parents, scale: float = 1.0) -> float:
    """Largest relative change of any bone's length (bones longer than 1 cm x `scale`) over the animation,
    joints `[F,31,3]` (cm), `parents [31]`; a ratio."""
    worst = 0.0
    for j in range(1, joints.shape[1]):
        L = np.linalg.norm(joints[:, j] - joints[:, parents[j]], axis=-1)
        if L.mean() > 1.0 * scale:
            worst = max(worst, float((L.max() - L.min()) / L.mean()))
    return worst


def mocap_positions(names, parents, offsets_cm, root_cm, local_rot, scale: float = BVH_SCALE) -> np.ndarray:
    """World joint positions `[F,31,3]` in cm of a release clip: its joint `names`, `offsets_cm [J,3]`,
    `root_cm [F,3]` (both BVH units, times `scale`), `local_rot [F,J,4]` in the clip's joint order."""
    sk = default_skeleton()
    order = [names.index(n) for n in sk.names]
    _, pos = forward_kinematics(sk, root_cm * scale, local_rot[:, order], np.asarray(offsets_cm)[order] * scale)
    return pos


# ---- helpers for the quality table (benchmarks/quality.py) and its tests

STAND_TOL_CM = 1.0  # a stand pause is "reached" within this distance of its spot


def despike(x: np.ndarray) -> np.ndarray:
    """Median of each frame and its two neighbours (first and last frame kept), for mocap `[F,...]`: removes
    the clips' single-frame joint glitches and leaves smooth motion unchanged (a monotone stretch is its own
    3-median)."""
    x = np.asarray(x, np.float64)
    out = x.copy()
    if len(x) >= 3:
        out[1:-1] = np.median(np.stack([x[:-2], x[1:-1], x[2:]]), 0)
    return out


def gait_pieces(segments, length_cm: float, scale: float = 1.0) -> list:
    """The path as consecutive `(gait, start_cm, end_cm)` pieces: the given segments (tuples of name, start,
    end), gaps (longer than STAND_TOL_CM x `scale`) filled with walk (as the engine does); stand segments
    stay as zero-length pieces."""
    pieces, at = [], 0.0
    tol = STAND_TOL_CM * scale
    for gait, a, b in segments:
        if a > at + tol:
            pieces.append(("walk", at, a))
        pieces.append((gait, a, b))
        at = max(at, b)
    if at < length_cm - tol:
        pieces.append(("walk", at, length_cm))
    return pieces


def gait_change_frames(progress_cm, segments, length_cm: float, scale: float = 1.0) -> list[int]:
    """Frames where the requested gait changes, from the progress along the path `[F]` (cm): the first frame
    past each boundary between moving pieces of different gaits, and for each stand pause the frame it is
    reached and the frame it is left (within STAND_TOL_CM x `scale`; a pause at the very start or end adds
    only one of them)."""
    prog = np.asarray(progress_cm, np.float64)
    pieces = gait_pieces(segments, length_cm, scale)
    tol = STAND_TOL_CM * scale
    frames = []

    def first_at(d):
        hit = np.flatnonzero(prog >= d)
        return int(hit[0]) if hit.size else None

    prev = None
    for gait, a, _ in pieces:
        if gait == "stand":
            if a > tol:
                frames.append(first_at(a - tol))
            if a < length_cm - tol:
                frames.append(first_at(a + tol))
        elif prev is not None and prev != "stand" and prev != gait:
            frames.append(first_at(a))
        prev = gait
    return sorted({f for f in frames if f is not None})


def crossing_frame(progress_cm, distance_cm: float) -> float | None:
    """Fractional frame at which the progress `[F]` first reaches `distance_cm` (linear between frames)."""
    prog = np.asarray(progress_cm, np.float64)
    hit = np.flatnonzero(prog >= distance_cm)
    if not hit.size:
        return None
    i = int(hit[0])
    if i == 0:
        return 0.0
    step = prog[i] - prog[i - 1]
    return float(i - 1 + (distance_cm - prog[i - 1]) / step) if step > 0 else float(i)


def cadence_and_speed(
    root_xz, contacts, mask, fps: int = layout.INTERNAL_FPS, min_frames: int = 30, debounce_frames: int = 3
) -> dict | None:
    """Steps per second and mean horizontal root speed (m/s) over the frames in `mask [F]`, taken as
    contiguous stretches of at least `min_frames`; None when there are none. Contacts are debounced first
    (`debounce_contacts`), so a flickering contact does not count as extra steps."""
    mask = np.asarray(mask, bool)
    contacts = debounce_contacts(contacts, debounce_frames)
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    steps = dist = frames = 0.0
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a < min_frames:
            continue
        steps += cadence_steps_per_s(contacts[a:b], fps) * (b - a) / fps
        dist += float(np.sum(np.linalg.norm(np.diff(root_xz[a:b], axis=0), axis=-1)))
        frames += b - a - 1
    if frames == 0:
        return None
    return {"cadence_steps_per_s": steps / ((frames + 1) / fps), "speed_mps": dist / frames * fps / 100.0}


def distance_along_path(root_xz, path_xz, window_cm: float = 100.0, scale: float = 1.0) -> np.ndarray:
    """Distance along the polyline `[N,2]` of its point nearest to each root position `[F,2]` (cm, to 0.5 cm
    x `scale`), searched within `window_cm` x `scale` of the previous frame's answer, so a path that passes
    near itself again (a circle, a square) is followed in order."""
    window_cm *= scale
    pts, s = resample(np.asarray(path_xz, np.float64), 0.5 * scale)
    out = np.empty(len(root_xz))
    prev = 0.0
    for f, p in enumerate(np.asarray(root_xz, np.float64)):
        lo, hi = np.searchsorted(s, [prev - window_cm, prev + window_cm])
        i = lo + int(np.argmin(np.sum((pts[lo : hi + 1] - p) ** 2, -1)))
        prev = out[f] = s[i]
    return out


def fk_mismatch_cm(joints: np.ndarray, local_rot: np.ndarray, offsets_cm: np.ndarray) -> float:
    """Largest distance between the returned joint positions `[F,31,3]` and FK of the returned local rotations
    `[F,31,4]` with the returned bone offsets `[31,3]` (rotations and positions must tell the same motion)."""
    _, pos = forward_kinematics(default_skeleton(), joints[:, 0], local_rot, offsets_cm)
    return float(np.abs(pos - joints).max())


def debounce_contacts(contacts, min_frames: int) -> np.ndarray:
    """Contacts `[F,4]` (bool) without flicker: gaps shorter than `min_frames` inside a contact are filled,
    then contacts shorter than `min_frames` are dropped (mocap's speed-threshold contacts flicker when a
    foot rolls or lands slowly)."""
    c = np.asarray(contacts) > 0.5
    out = c.copy()
    for k in range(c.shape[1]):
        for value in (False, True):  # fill short gaps, then drop short contacts
            col = out[:, k]
            edges = np.flatnonzero(np.diff(np.r_[False, col == value, False].astype(np.int8)))
            for a, b in zip(edges[::2], edges[1::2]):
                if b - a < min_frames and a > 0 and b < len(col):
                    col[a:b] = not value
    return out
