"""One network step for a whole batch of characters following their paths.

The path decides *where* (the future trajectory is read from the eased path at the planned distances);
the network decides *how* (root motion, turning, phase and pose come from its output). The root moves by
the network's own velocity and is kept within `MAX_LATERAL_CM` of the path, so feet and root agree.
Every array has a leading batch axis `B`; nothing loops over characters inside a frame.

Ground-plane points and directions are complex numbers `x + i*z`: with `e = exp(i*yaw)`, a world vector
`v` is `v * e` in the root's frame and a local vector `l` is `l / e` in the world (yaw about +Y, the
facing `(sin yaw, cos yaw)` is `1j / e`... see `facing()`). One complex multiply replaces a 2x2 rotation.
Vector layouts are `layout.py`'s: 12 trajectory samples at frame offsets -60..+50 (sample 6 is now).
"""

from __future__ import annotations

import time

import numpy as np

from . import facing as facing_mod
from . import lanes, layout, tables
from . import record as frame_record
from .jump import Obstacles
from .lanes import Lane
from .tables import Batch

HISTORY = 64  # ring buffer of past frames (needs 61: the oldest sample is 60 frames back)
FUTURE_OFFSETS = layout.SAMPLE_OFFSETS[layout.FUTURE]  # +10..+50 frames
PAST_RING = layout.SAMPLE_OFFSETS[layout.PAST]  # -60..-10 frames
# The root is kept this close to the path. Measured with the numpy prototype (pfnn-runtime.md): the root
# carries the hips' natural sway of about +-2 cm; pinning it on the path adds skate, clamping at about
# 10 cm gave 1.4-2.1 cm mean deviation walking (max 4.5) and the lowest skate.
MAX_LATERAL_CM = 10.0
LAG_HOLD_CM = 25.0  # the plan waits for a character that lags this far behind it
# Before a stand (a stop, the path end) the plan clock waits for a character more than this short of the stop,
# at most this many frames per character.
ARRIVE_HOLD_CM, ARRIVE_HOLD_FRAMES = 2.0, 120
CATCH_UP_FRAMES = 30.0  # a lag is made up over this many frames of the future trajectory
LAG_INTEGRAL_GAIN = 0.03  # a lag that persists (the network slower than shown) is remembered and added
CROSS_TRACK = 0.5  # the future trajectory aims this share of the root's sideways offset past the path
# Path samples (2 cm apart) searched around the last projection: 20 cm back, 80 cm ahead, more than a
# frame's motion (at most about 3.6 cm) by far; chosen, not measured. Small enough that a path crossing
# itself is followed rather than short-cut.
PROJECT_BACK, PROJECT_AHEAD = 10, 40
# No overshoot: past the path end (or a stand pause in force) each frame's advance is scaled by
# `1 - past / OVERSHOOT_CM`, so the root never passes the stop by more than this (network cm; x scale in the
# world; the issue allows 3).
# Measured before: jog 8.0 cm past the end, crouch 5.4, walk 3.4 (network cm, plan stands at the end).
OVERSHOOT_CM = 2.0
# ...applied only within this distance of the end along the path (a closed path's start is near its end).
END_ZONE_CM = 100.0
# A given start pose is frame 0 exactly and blends into the network's pose over this many frames (smoothstep
# weights): the network's first prediction differs from a given pose by up to 7-8 cm (measured, turned 90 deg).
START_BLEND_FRAMES = 20
JOINT_BLEND = 0.5  # the reference runtime's lerp(previous + velocity, predicted, 0.5) for joint positions
TWO_PI = 2.0 * np.pi

# Plan look-up columns: now, the 5 future samples, and next frame.
LOOKUP_INT = np.r_[0, FUTURE_OFFSETS, 1].astype(np.int64)
LOOKUP_NOW, LOOKUP_FUTURE, LOOKUP_NEXT = 0, slice(1, 6), 6
# The lag's share of each future sample, made up over CATCH_UP_FRAMES.
CATCH_UP = np.minimum(FUTURE_OFFSETS / CATCH_UP_FRAMES, 1.0)
# Ring columns of the 6 past samples and the current frame, per ring head (the current frame's column holds
# the root, its facing, gait and progress: the step stores them there when it ends).
PAST_NOW_COLS = [(h + np.r_[PAST_RING, 0]) % HISTORY for h in range(HISTORY)]


def heading(yaw: np.ndarray) -> np.ndarray:
    """`exp(i*yaw)`: multiply a world vector by it to get it in the frame of a root with that yaw."""
    return np.exp(1j * yaw)


def facing(yaw: np.ndarray) -> np.ndarray:
    """The unit facing `(sin yaw, cos yaw)` as `x + i*z`."""
    return np.sin(yaw) + 1j * np.cos(yaw)


class Controller:
    """State of B characters in lanes; `step()` advances all of them by one 60 fps frame, returns its record.

    Lanes join (`merge`) and leave (`split`) at frame boundaries; every operation is per row or per lane
    (terrain look-ups, the start blend, the end clamp; network calls unless rows are call-independent), so a
    lane's results are byte-identical whatever else shares the batch."""

    path_xz_flat: np.ndarray  # these from tables.flat_tables: per path sample `[B*M+1]`, per plan frame `[B*P]`
    path_dir_flat: np.ndarray
    path_seg_flat: np.ndarray
    plan_dist_flat: np.ndarray
    plan_gait_flat: np.ndarray
    plan_gain_flat: np.ndarray
    plan_stand_flat: np.ndarray
    plan_phase_gain_flat: np.ndarray
    plan_stand_in_flat: np.ndarray
    plan_stop_xz_flat: np.ndarray
    plan_stop_dir_flat: np.ndarray
    plan_stop_cm_flat: np.ndarray

    def __init__(
        self,
        network,
        mode: str,
        batch: Batch,
        root_xz: np.ndarray,
        root_yaw: np.ndarray,
        joints_local_pos: np.ndarray,
        joints_local_vel: np.ndarray,
        given_pose: np.ndarray | None = None,
    ):
        """`network` a `network.Network`, `mode` one of its modes; per character the root `root_xz [B,2]`
        (cm, network scale), `root_yaw [B]` (rad), and the pose local to that root: joint positions
        `[B,31,3]` (cm, y above the ground) and velocities `[B,31,3]` (cm/frame). `given_pose [B]` (bool)
        marks characters whose pose was given: their records start at it and blend into the network's."""
        self.net = network
        self.mode = mode
        B = len(root_xz)
        self.B = B
        self.rows = np.arange(B)
        self.lanes = [Lane(batch.terrain, bool(np.any(given_pose)), batch.facing is not None)]
        self.bounds = [(0, B)]  # rows of each lane
        self.flat_ranges = [(0, B * batch.path_xz.shape[1] + 1, 0, B * batch.plan_dist.shape[1])]
        self.root = np.asarray(root_xz, np.float64) @ np.array([1.0, 1j])
        self.yaw = np.array(root_yaw, np.float64)
        h0 = self.heights(self.root)
        lp = np.asarray(joints_local_pos, np.float64)
        lv = np.asarray(joints_local_vel, np.float64)
        inv = 1.0 / heading(self.yaw)[:, None]
        self.j_xz: np.ndarray = (lp[..., 0] + 1j * lp[..., 2]) * inv + self.root[:, None]
        self.j_y = lp[..., 1] + h0[:, None]
        self.v_xz: np.ndarray = (lv[..., 0] + 1j * lv[..., 2]) * inv
        self.v_y = lv[..., 1].copy()
        self.given = np.zeros(B, bool) if given_pose is None else np.asarray(given_pose, bool)
        self.pose_local = lp[..., 0] + 1j * lp[..., 2]  # [B,31] the start pose in its root's frame
        self.pose_y = self.j_y.copy()
        self.phase = np.zeros(B)
        self.tau = np.zeros(B)  # plan time (frames)
        self.waited = np.zeros(B, np.int64)  # frames the plan clock waited for an arrival
        self.progress = np.zeros(B)  # distance along the eased path
        self.path_idx = np.zeros(B, np.int64)
        self.lag_sum = np.zeros(B)
        self.cross = np.zeros(B, complex)  # root minus its nearest path point
        self.steer = np.zeros((B, 2), complex)  # rows facing off the path: offset and yaw integrals (facing.steer)
        self.gait_now = batch.plan_gait[:, 0].copy()
        # Past trajectory: standing still at the start for a full window.
        self.hist_xz = np.repeat(self.root[:, None], HISTORY, 1)
        self.hist_dir = np.repeat(facing(self.yaw)[:, None], HISTORY, 1)
        self.hist_h = np.repeat(h0[:, None], HISTORY, 1)
        self.hist_gait = np.repeat(self.gait_now[:, None], HISTORY, 1)
        self.hist_d = np.zeros((B, HISTORY))  # progress along the path (the jumps' obstacles are placed by it)
        self.head = 0  # ring index of the current frame
        self.x = np.zeros((B, layout.X_DIM), np.float32)
        self.end_cm = (batch.path_n - 1) * batch.path_spacing
        self.last_idx = (batch.path_n - 1)[:, None]
        self.end_xz = batch.path_xz[self.rows, batch.path_n - 1]
        self.end_dir = batch.path_dir[self.rows, batch.path_n - 1]
        # Flat tables for 1-D `take` (much cheaper than 2-D fancy indexing on small arrays), per path sample and
        # per plan frame (tables.flat_tables)
        for name, table in tables.flat_tables(batch).items():
            setattr(self, name, table)
        self.path_base = self.rows[:, None] * batch.path_xz.shape[1]
        self.plan_base = self.rows[:, None] * batch.plan_dist.shape[1]
        self.spacing = np.asarray(batch.path_spacing, np.float64)
        self.inv_spacing = 1.0 / batch.path_spacing[:, None]
        self.last_seg = np.maximum(batch.path_n - 2, 0)[:, None]
        self.plan_last = (batch.plan_len - 1)[:, None]
        self.gait_q = self.plan_base[:, 0].copy()  # [B] the plan frame (flat index) gait_now was read from
        self.project_window = np.arange(-PROJECT_BACK, PROJECT_AHEAD + 1)
        self.facing_flat = None if batch.facing is None else tuple(a.reshape(-1) for a in batch.facing)
        # Jump obstacles per row, `[B,K]` (K = 0 when nobody jumps; rows without jumps have height 0).
        jumps = batch.jumps
        zeros = np.zeros((B, 0))
        self.jump_centre = zeros if jumps is None else jumps.centre
        self.jump_half = zeros if jumps is None else jumps.half
        self.jump_height = zeros if jumps is None else jumps.height
        self.jump_rows: np.ndarray = np.asarray((self.jump_height > 0.0).any(1))
        self.any_jumps = bool(self.jump_rows.any())
        # Flat ground: the 36 heights, the root height and the heights input never change (else None).
        self.flat_heights = tables.flat_heights(batch.terrain, B)

    @classmethod
    def merge(cls, parts: list[Controller]) -> Controller:
        """One controller stepping the lanes of `parts` side by side (`lanes.merge`)."""
        return lanes.merge(parts)

    def split(self) -> list[Controller]:
        """One controller per lane (`lanes.split`)."""
        return lanes.split(self)

    @property
    def network_seconds(self) -> float:
        """Time inside Network.evaluate, all lanes."""
        return sum(ln.network_seconds for ln in self.lanes)

    def heights(self, xz: np.ndarray) -> np.ndarray:
        """Terrain heights under network-scale points `xz` (complex, `[B, ...]`), in network scale."""
        if len(self.lanes) == 1:
            return self.lanes[0].terrain.heights_complex(xz)
        return np.concatenate([ln.terrain.heights_complex(xz[a:b]) for ln, (a, b) in zip(self.lanes, self.bounds)])

    def _evaluate(self, x: np.ndarray) -> np.ndarray:
        """The network's `y [B,311]` float32. Where the network's rows never depend on the rest of a call
        (`Network.rows_independent`: int8), one `Network.evaluate` for all lanes: lanes needing the same model
        (constant bin, linear pair, cubic) share its session calls; the time is shared out by rows. Otherwise
        one `Network.evaluate` per lane (the calls a lane alone makes)."""
        if len(self.lanes) == 1 or getattr(self.net, "rows_independent", False):
            t0 = time.perf_counter()
            y = self.net.evaluate(x, self.phase, self.mode)
            dt = time.perf_counter() - t0
            if len(self.lanes) == 1:
                self.lanes[0].network_seconds += dt
            else:
                for ln, (a, b) in zip(self.lanes, self.bounds):
                    ln.network_seconds += dt * (b - a) / self.B
            return y
        y = np.empty((self.B, layout.Y_DIM), np.float32)
        for ln, (a, b) in zip(self.lanes, self.bounds):
            t0 = time.perf_counter()
            y[a:b] = self.net.evaluate(x[a:b], self.phase[a:b], self.mode)
            ln.network_seconds += time.perf_counter() - t0
        return y

    def _lane_any(self, mask: np.ndarray) -> np.ndarray:
        """`[B]` bool: True on every row of a lane where `mask` is True on some row of it."""
        if len(self.lanes) == 1:
            return np.full(self.B, bool(mask.any()))
        starts = np.array([a for a, _ in self.bounds])
        return np.repeat(np.logical_or.reduceat(mask, starts), [b - a for a, b in self.bounds])

    def _plan_lookup(self):
        """Plan distance `[B,7]` and the future samples' gait `[B,5,6]` at plan frames tau + LOOKUP_INT (tau is a whole
        frame), and the speed-up of the shown trajectory `[B]` now."""
        i = np.minimum(self.tau.astype(np.int64)[:, None] + LOOKUP_INT, self.plan_last) + self.plan_base
        self.lookup_idx = i
        return (
            self.plan_dist_flat.take(i),
            self.plan_gait_flat.take(i[:, LOOKUP_FUTURE], 0),
            self.plan_gain_flat.take(i[:, 0]),
        )

    def _facing_dirs(self, tangent: np.ndarray, pos: np.ndarray, cols: slice = LOOKUP_FUTURE) -> np.ndarray:
        """The directions shown at the future samples `[B,5]` (complex unit): each character's planned
        facing at those plan frames (`cols` of the look-up), evaluated at positions `pos` on tangents `tangent`."""
        if self.facing_flat is None:
            return tangent
        ka, pa, kb, pb, w = (a.take(self.lookup_idx[:, cols]) for a in self.facing_flat)
        da = facing_mod.directions(ka, pa, tangent, pos)
        db = facing_mod.directions(kb, pb, tangent, pos)
        out = facing_mod.blend(da, db, w)
        if not all(ln.facing for ln in self.lanes):  # lanes without a facing plan show the tangents
            rows = np.repeat([ln.facing for ln in self.lanes], [b - a for a, b in self.bounds])
            out = np.where(rows[:, None], out, tangent)
        return out

    def _path_at(self, d):
        """Eased path positions and unit directions (complex) at distances `d[B,K]`."""
        gi = np.minimum(np.maximum(d * self.inv_spacing, 0.0), self.last_idx)
        i0 = np.minimum(gi.astype(np.int64), self.last_seg)
        f = gi - i0
        i0 = i0 + self.path_base
        seg = self.path_seg_flat.take(i0, 0)  # [B,K,4]: point, step to the next, direction, its step to the next
        dv = seg[..., 2] + seg[..., 3] * f
        return seg[..., 0] + seg[..., 1] * f, dv / np.abs(dv)

    def step(self) -> tuple[np.ndarray, np.ndarray]:
        """Advance every character one frame. Returns the record of this frame packed (`record.pack`: rows
        `[B, ...]` at network scale; `record.unpack` names them): root (complex x+iz, cm), root_h (cm), yaw
        (rad), j_xz (complex [B,31]) and j_y ([B,31]) joint world positions (cm), rot (the network's rotations
        [B,93]), contacts [B,4], phase (rad), progress (cm along the eased path), gait [B,6]."""
        B, x = self.B, self.x
        e = heading(self.yaw)
        # --- trajectory: past from history, now = root, future from the path at the planned distances
        cols = PAST_NOW_COLS[self.head]
        plan_d, plan_g, gain = self._plan_lookup()
        lag = np.minimum(np.maximum(plan_d[:, LOOKUP_NOW] - self.progress, -LAG_HOLD_CM), LAG_HOLD_CM)
        self.lag_sum = np.minimum(np.maximum(self.lag_sum + LAG_INTEGRAL_GAIN * lag, -LAG_HOLD_CM), LAG_HOLD_CM)
        fut_d = (
            self.progress[:, None]
            + (plan_d[:, LOOKUP_FUTURE] - plan_d[:, :1]) * gain[:, None]
            + (lag + self.lag_sum)[:, None] * CATCH_UP
        )
        fut_xz, fut_dir = self._path_at(np.minimum(fut_d, self.end_cm[:, None]))
        fut_xz = fut_xz - CROSS_TRACK * self.cross[:, None]
        fut_xz, fut_dir = facing_mod.steer(self, fut_xz, fut_dir, plan_d)  # the facings shown (facing.py)
        traj_xz = np.concatenate([self.hist_xz.take(cols, 1), fut_xz], 1)  # [B,12]
        traj_dir = np.concatenate([self.hist_dir.take(cols, 1), fut_dir], 1)
        # --- heights: centre and +-25 cm along each sample's local +X, which is (d.z, -d.x) = -1j * d
        jumps = self.any_jumps
        if self.flat_heights is not None and not jumps:
            hs, root_h, h_input = self.flat_heights
        else:
            side = -1j * layout.HEIGHT_SIDE_CM * traj_dir
            hs = self.heights(np.concatenate([traj_xz + side, traj_xz, traj_xz - side], 1))  # [B,36] as X_HEIGHTS
            root_h = tables.root_height(hs)  # the mean of the centre block (real terrain only)
            if jumps:  # a jump's box across the path, under all three rows of samples (jump.py)
                along = np.concatenate([self.hist_d.take(cols, 1), fut_d], 1)
                obstacles = Obstacles(self.jump_centre, self.jump_half, self.jump_height)
                hs = np.where(self.jump_rows[:, None], hs + np.tile(obstacles.heights(along), 3), hs)
                root_h = np.where(self.jump_rows, root_h + obstacles.lift(self.progress), root_h)  # over it, smoothly
            h_input = hs - root_h[:, None]
        self.hist_h[:, self.head] = root_h
        ec = e[:, None]
        lp = (traj_xz - self.root[:, None]) * ec
        ld = traj_dir * ec
        x[:, layout.X_TRAJ_X] = lp.real
        x[:, layout.X_TRAJ_Z] = lp.imag
        x[:, layout.X_TRAJ_DIR_X] = ld.real
        x[:, layout.X_TRAJ_DIR_Z] = ld.imag
        gait = x[:, layout.X_GAITS].reshape(B, layout.N_GAITS, layout.N_SAMPLES)
        gait[:, :, : layout.NOW + 1] = self.hist_gait.take(cols, 1).transpose(0, 2, 1)
        gait[:, :, layout.FUTURE] = plan_g.transpose(0, 2, 1)
        # --- joints relative to the previous frame's root
        prev = (self.head - 1) % HISTORY
        pe = 1j / self.hist_dir[:, prev : prev + 1]  # exp(i*yaw_prev) = 1j / facing
        jl = (self.j_xz - self.hist_xz[:, prev : prev + 1]) * pe
        vl = self.v_xz * pe
        x[:, layout.X_JOINT_POS_X] = jl.real
        x[:, layout.X_JOINT_POS_Y] = self.j_y - self.hist_h[:, prev : prev + 1]
        x[:, layout.X_JOINT_POS_Z] = jl.imag
        x[:, layout.X_JOINT_VEL_X] = vl.real
        x[:, layout.X_JOINT_VEL_Y] = self.v_y
        x[:, layout.X_JOINT_VEL_Z] = vl.imag
        x[:, layout.X_HEIGHTS] = h_input
        # --- network
        y = self._evaluate(x)
        # --- pose in the current root frame, blended with the previous pose moved by the velocities
        inv = 1.0 / ec
        w_xz = (y[:, layout.Y_JOINT_POS_X] + 1j * y[:, layout.Y_JOINT_POS_Z]) * inv + self.root[:, None]
        w_y = y[:, layout.Y_JOINT_POS_Y] + root_h[:, None]
        v_xz = (y[:, layout.Y_JOINT_VEL_X] + 1j * y[:, layout.Y_JOINT_VEL_Z]) * inv
        v_y = y[:, layout.Y_JOINT_VEL_Y]
        self.j_xz = (1 - JOINT_BLEND) * (self.j_xz + v_xz) + JOINT_BLEND * w_xz
        self.j_y = (1 - JOINT_BLEND) * (self.j_y + v_y) + JOINT_BLEND * w_y
        self.v_xz, self.v_y = v_xz, v_y
        rec_xz, rec_y = self.j_xz, self.j_y
        for ln, (a, b) in zip(self.lanes, self.bounds):
            if ln.age < START_BLEND_FRAMES and ln.given:
                if rec_xz is self.j_xz:
                    rec_xz, rec_y = self.j_xz.copy(), self.j_y.copy()
                u = ln.age / START_BLEND_FRAMES
                w = np.where(self.given[a:b], u * u * (3.0 - 2.0 * u), 1.0)[:, None]  # the network's share
                placed = self.pose_local[a:b] * inv[a:b] + self.root[a:b, None]  # the start pose carried by the root
                rec_xz[a:b] = w * self.j_xz[a:b] + (1.0 - w) * placed
                rec_y[a:b] = w * self.j_y[a:b] + (1.0 - w) * self.pose_y[a:b]
        for ln in self.lanes:
            ln.age += 1
        record = frame_record.pack(
            self.root, root_h, self.yaw, rec_xz, rec_y, self.phase, self.progress, self.gait_now, y
        )
        # --- root: moved by the network's own velocity (reference post_render), kept near the path
        stand_amount = self.plan_stand_flat.take(self.gait_q)
        new_root = self.root + (y[:, layout.Y_ROOT_VEL_X] + 1j * y[:, layout.Y_ROOT_VEL_Z]) * inv[:, 0] * stand_amount
        self.yaw = self.yaw - stand_amount * y[:, layout.Y_TURN]
        old_root = self.root
        idx = np.minimum(np.maximum(self.path_idx[:, None] + self.project_window, 0), self.last_idx)
        cand = self.path_xz_flat.take(idx + self.path_base)
        diff = new_root[:, None] - cand
        best = np.argmin(diff.real**2 + diff.imag**2, axis=1)
        k = best + self.rows * len(self.project_window)  # each row's best candidate, flat
        self.path_idx = idx.take(k)
        off = diff.take(k)
        dist = np.abs(off)
        pull = np.maximum(dist - MAX_LATERAL_CM, 0.0) / np.maximum(dist, 1e-9)
        self.root = new_root - off * pull
        self.cross = off * (1.0 - pull)
        # The stop in force: the path end, or a stand pause until it is over (measured before: 9.2 cm past a
        # stand after a walk, the plan braking in time but the network stopping late). Rows without stand
        # pauses have the path's last sample as their stop all along (the end clamp as before).
        self.progress = self.path_idx * self.spacing
        q = self.lookup_idx[:, 0]
        zone = np.abs(self.progress - self.plan_stop_cm_flat.take(q)) < END_ZONE_CM
        if zone.any():
            stop_xz, stop_dir = self.plan_stop_xz_flat.take(q), self.plan_stop_dir_flat.take(q)
            past = ((self.root - stop_xz) * np.conj(stop_dir)).real  # along the stop's tangent
            near = (past > 0.0) & zone
            if near.any():  # applied to every row of a lane with a row near its stop (as when the lane runs alone)
                was = np.maximum(((old_root - stop_xz) * np.conj(stop_dir)).real, 0.0)
                ahead = np.maximum(past - was, 0.0)  # this frame's advance past the stop: shrinks to 0 at the limit
                limited = np.maximum(was + ahead * np.maximum(1.0 - was / OVERSHOOT_CM, 0.0), np.minimum(past, was))
                fix = self._lane_any(near)
                self.root = np.where(fix, self.root - np.where(near, past - limited, 0.0) * stop_dir, self.root)
        self.phase = np.mod(self.phase + self.plan_phase_gain_flat.take(self.gait_q) * y[:, layout.Y_DPHASE], TWO_PI)
        # --- plan time: advance unless the character lags far behind the plan
        hold = (plan_d[:, LOOKUP_NEXT] - self.progress) > LAG_HOLD_CM
        # ...or when a stand is coming in while it has not reached the stop yet: a standing root cannot move,
        # so it would stand short of the stop (measured: 6 cm strafing, 22 cm walking backwards).
        stand_in = self.plan_stand_in_flat.take(q)
        if stand_in.any():
            short = (plan_d[:, LOOKUP_NOW] - self.progress > ARRIVE_HOLD_CM) & (self.waited < ARRIVE_HOLD_FRAMES)
            wait = stand_in & short & ~hold
            self.waited += wait
            hold |= wait
        self.tau = np.where(hold, self.tau, self.tau + 1)
        self.gait_q = np.where(hold, q, self.lookup_idx[:, LOOKUP_NEXT])
        self.gait_now = self.plan_gait_flat.take(self.gait_q, 0)
        # --- history
        self.head = (self.head + 1) % HISTORY
        self.hist_xz[:, self.head] = self.root
        self.hist_dir[:, self.head] = facing(self.yaw)
        self.hist_gait[:, self.head] = self.gait_now
        self.hist_d[:, self.head] = self.progress
        return record
