"""What the frame loop reads per character, made once before it: the padded batch (`Batch`), flat tables per
path sample and per plan frame (the controller reads them with 1-D `take`, much cheaper than 2-D fancy
indexing on small arrays), and the heights on flat ground. Every table holds exactly the values the loop
computed per frame before (the same operations on the same numbers), so results are unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import gaits, layout
from .jump import Obstacles
from .units import ScaledGridTerrain

TWO_PI = 2.0 * np.pi


@dataclasses.dataclass
class Batch:
    """Everything the frame loop needs, padded to the batch. Distances are along each eased path, whose
    samples are `path_spacing` apart."""

    path_xz: np.ndarray  # [B,M] complex
    path_dir: np.ndarray  # [B,M] complex unit tangents
    path_spacing: np.ndarray  # [B]
    path_n: np.ndarray  # [B] valid samples
    plan_dist: np.ndarray  # [B,P] padded with the last value
    plan_gait: np.ndarray  # [B,P,6]
    plan_gain: np.ndarray  # [B,P] future trajectory speed-up (plan.Plan.show_gain)
    plan_len: np.ndarray  # [B]
    terrain: ScaledGridTerrain  # heights under network-size points, per character's scale
    # Facing per plan frame (facing.FacingPlan's five arrays, each [B,P]); None: every character faces
    # along its path (the directions shown are then the path tangents, as before facings existed).
    facing: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    # Path sample of the stop in force per plan frame [B,P] (plan.Plan.stop_idx); None: the path end.
    plan_stop: np.ndarray | None = None
    # Virtual obstacles of jump segments, shown to the network only (jump.py); None: nobody jumps.
    jumps: Obstacles | None = None


def flat_tables(batch: Batch) -> dict[str, np.ndarray]:
    """The batch's paths and plans as flat tables: `path_*_flat` per path sample (row-major, `[B*M+1]`: one
    more sample so the one after a row's last exists), `plan_*_flat` per plan frame (`[B*P]`)."""
    B, M = batch.path_xz.shape
    P = batch.plan_dist.shape[1]
    path_base = np.arange(B)[:, None] * M
    plan_base = np.arange(B)[:, None] * P
    xz = np.append(batch.path_xz.reshape(-1), batch.path_xz[-1, -1])
    dr = np.append(batch.path_dir.reshape(-1), batch.path_dir[-1, -1])
    # Per path sample: it, the step to the next, its direction and that direction's step (the last repeats).
    nx, nd = np.append(xz[1:], xz[-1]), np.append(dr[1:], dr[-1])
    gait = batch.plan_gait.reshape(-1, layout.N_GAITS)
    # The reference's stand factor `(1 - stand)^0.25`, the phase's speed `(0.9 stand factor + 0.1) 2 pi`, and
    # whether a stand comes in at the next plan frame (clamped at the plan's last).
    stand = gait[:, gaits.STAND]
    stand_factor = np.sqrt(np.sqrt(np.maximum(1.0 - stand, 0.0)))
    plan_last = (batch.plan_len - 1)[:, None]
    nxt = (np.minimum(np.arange(P)[None, :] + 1, plan_last) + plan_base).reshape(-1)
    # The stop in force per plan frame (a path sample: the path's last where the plan has no stand pause),
    # its point and tangent on the path and its distance along it.
    stops = batch.plan_stop if batch.plan_stop is not None else np.repeat((batch.path_n - 1)[:, None], P, 1)
    si = np.asarray(stops, np.int64)
    spacing = np.asarray(batch.path_spacing, np.float64)
    return {
        "path_xz_flat": xz,
        "path_dir_flat": dr,
        "path_seg_flat": np.stack([xz, nx - xz, dr, nd - dr], 1),
        "plan_dist_flat": batch.plan_dist.reshape(-1),
        "plan_gait_flat": gait,
        "plan_gain_flat": batch.plan_gain.reshape(-1),
        "plan_stand_flat": stand_factor,
        "plan_phase_gain_flat": (stand_factor * 0.9 + 0.1) * TWO_PI,
        "plan_stand_in_flat": stand.take(nxt) > stand,
        "plan_stop_xz_flat": xz.take(si + path_base).reshape(-1),
        "plan_stop_dir_flat": dr.take(si + path_base).reshape(-1),
        "plan_stop_cm_flat": (si * spacing[:, None]).reshape(-1),
    }


def root_height(hs: np.ndarray) -> np.ndarray:
    """The root height `[B]`: the mean of the centre row of the 36 sample heights `hs [B,36]`."""
    n = layout.N_SAMPLES
    return hs[:, n : 2 * n].sum(1) * (1.0 / n)


def flat_heights(terrain: ScaledGridTerrain, rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """On flat ground the heights of the 36 samples `[rows,36]`, their root height `[rows]` and the network's
    heights input (float32), which never change; None on other ground."""
    hs = terrain.constant_heights((rows, 3 * layout.N_SAMPLES))
    if hs is None:
        return None
    root_h = root_height(hs)
    return hs, root_h, (hs - root_h[:, None]).astype(np.float32)
