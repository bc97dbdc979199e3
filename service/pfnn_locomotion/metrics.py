"""Motion-quality metrics of `docs/quality.md` (shared/docs), on world joint positions at 60 fps, in cm.

Used by the tests (properties on small scenes) and by `benchmarks/quality.py` (the full table, engine and
mocap side by side). All functions take plain arrays: `joints [F,31,3]`, `contacts [F,4]`.
"""

from __future__ import annotations

import numpy as np

from .skeleton import FOOT_JOINTS, default_skeleton, forward_kinematics

MOCAP_CONTACT_DISP2 = 0.15  # cm^2 per frame: a mocap foot joint slower than this is in contact
HEEL_CLEAR, TOE_CLEAR = 5.0, 2.0  # penetration counts a heel below 5 cm, a toe below 2 cm


def mocap_contacts(joints: np.ndarray) -> np.ndarray:
    """Contacts `[F,4]` of mocap from foot joint speeds (squared horizontal displacement below 0.15)."""
    feet = joints[:, list(FOOT_JOINTS)][..., [0, 2]]
    d2 = np.sum(np.diff(feet, axis=0) ** 2, -1)
    return np.vstack([d2[:1], d2]) < MOCAP_CONTACT_DISP2


def foot_skate(joints, contacts) -> dict:
    """Mean horizontal displacement per frame of heels and toes while in contact, cm/frame."""
    feet = joints[:, list(FOOT_JOINTS)][..., [0, 2]]
    disp = np.linalg.norm(np.diff(feet, axis=0), axis=-1)  # [F-1,4]
    c = np.asarray(contacts)[1:] > 0.5
    c = c & (np.asarray(contacts)[:-1] > 0.5)
    heel = disp[:, [0, 2]][c[:, [0, 2]]]
    toe = disp[:, [1, 3]][c[:, [1, 3]]]
    return {"heel": float(heel.mean()) if heel.size else 0.0, "toe": float(toe.mean()) if toe.size else 0.0}


def penetration(joints, heights_fn) -> dict:
    """Largest depth of a heel/toe below terrain + clearance, and the share of frames with any."""
    depth = []
    for j, clear in zip(FOOT_JOINTS, (HEEL_CLEAR, TOE_CLEAR, HEEL_CLEAR, TOE_CLEAR)):
        ground = heights_fn(joints[:, j, [0, 2]])
        depth.append(ground + clear - joints[:, j, 1])
    depth = np.stack(depth, 1)
    return {"max_cm": float(max(depth.max(), 0.0)), "frames_share": float(np.mean((depth > 0).any(1)))}


def float_height(joints, contacts, heights_fn) -> dict:
    """Mean height above the terrain of contact-labelled heels and toes (mocap: heel 8-11, toe 3-4.4)."""
    out = {}
    for name, idx in (("heel", (0, 2)), ("toe", (1, 3))):
        vals = []
        for k in idx:
            j = FOOT_JOINTS[k]
            c = np.asarray(contacts)[:, k] > 0.5
            if c.any():
                vals.append(joints[c, j, 1] - heights_fn(joints[c][:, j, [0, 2]]))
        out[name] = float(np.concatenate(vals).mean()) if vals else 0.0
    return out


def path_deviation(root_xz, path_xz) -> dict:
    """Horizontal distance from the root to the nearest point of the polyline: mean and max."""
    a, b = path_xz[:-1], path_xz[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, -1), 1e-12)
    best = np.full(len(root_xz), np.inf)
    for start in range(0, len(a), 512):
        sa, sab, sl = a[start:start + 512], ab[start:start + 512], L2[start:start + 512]
        t = np.clip(np.einsum("fsk,sk->fs", root_xz[:, None] - sa[None], sab) / sl, 0, 1)
        p = sa[None] + t[..., None] * sab[None]
        best = np.minimum(best, np.linalg.norm(root_xz[:, None] - p, axis=-1).min(1))
    return {"mean_cm": float(best.mean()), "max_cm": float(best.max())}


def max_yaw_step_deg(yaw_rad) -> float:
    """Largest change of facing between consecutive frames, degrees."""
    d = np.diff(np.unwrap(yaw_rad))
    return float(np.degrees(np.abs(d)).max()) if len(d) else 0.0


def joint_acceleration(joints) -> np.ndarray:
    """Largest joint acceleration per frame `[F-2]`, cm/frame^2."""
    acc = joints[2:] - 2 * joints[1:-1] + joints[:-2]
    return np.linalg.norm(acc, axis=-1).max(-1)


def transition_ratio(joints, gait_change_frames, window=30) -> float | None:
    """Largest joint acceleration within `window` frames of a gait change over the largest in the steady
    stretches around it (a robust max: the 99th percentile, so a single glitch does not decide)."""
    if len(gait_change_frames) == 0:
        return None
    acc = joint_acceleration(joints)
    near = np.zeros(len(acc), bool)
    for f in gait_change_frames:
        near[max(f - window, 0):f + window] = True
    if near.all() or not near.any():
        return None
    return float(np.percentile(acc[near], 99) / max(np.percentile(acc[~near], 99), 1e-9))


def cadence_steps_per_s(contacts, fps=60) -> float:
    """Steps per second from the touchdowns (heel or toe, whichever lands first) of both feet."""
    c = np.asarray(contacts) > 0.5
    steps = 0
    for k in (0, 2):
        on = c[:, k] | c[:, k + 1]
        steps += int(np.sum(on[1:] & ~on[:-1]))
    return steps / (len(c) / fps)


def bone_length_change(joints, parents) -> float:
    """Largest relative change of any bone's length over the animation."""
    worst = 0.0
    for j in range(1, joints.shape[1]):
        L = np.linalg.norm(joints[:, j] - joints[:, parents[j]], axis=-1)
        if L.mean() > 1.0:
            worst = max(worst, float((L.max() - L.min()) / L.mean()))
    return worst


def mocap_positions(names, parents, offsets_cm, root_cm, local_rot, scale=5.644):
    """World joint positions of a release clip `[F,31,3]` in cm (offsets and root times 5.644)."""
    sk = default_skeleton()
    order = [names.index(n) for n in sk.names]
    _, pos = forward_kinematics(sk, root_cm * scale, local_rot[:, order], np.asarray(offsets_cm)[order] * scale)
    return pos
