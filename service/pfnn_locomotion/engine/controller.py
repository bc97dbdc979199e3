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
from . import kernels, lanes, layout, tables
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
_CONSTS: dict[str, tuple[tuple, np.ndarray]] = {}


def kernel_consts() -> np.ndarray:
    """The constants the kernels read, in `kernels.K_*` order: this module's, as they are now (a benchmark
    may set them, as `benchmarks/calibrate_speeds.py` does)."""
    key = (
        LAG_HOLD_CM, LAG_INTEGRAL_GAIN, CROSS_TRACK, JOINT_BLEND, MAX_LATERAL_CM, END_ZONE_CM, OVERSHOOT_CM,
        ARRIVE_HOLD_CM, ARRIVE_HOLD_FRAMES, PROJECT_BACK, PROJECT_AHEAD, id(CATCH_UP),
    )  # fmt: skip
    last = _CONSTS.get("last")
    if last is not None and last[0] == key:  # a tuple compare: cheaper than hashing it every frame
        return last[1]
    k = np.r_[key[:-1], CATCH_UP].astype(np.float64)
    _CONSTS["last"] = (key, k)
    return k


assert len(kernel_consts()) == kernels.N_CONSTS and HISTORY == kernels.HISTORY
assert lanes.PACKED["state_f"].index("phase") == kernels.S_PHASE and lanes.PACKED["state_i"][-1] == "gait_q"


def heading(yaw: np.ndarray) -> np.ndarray:
    """`exp(i*yaw)`: multiply a world vector by it to get it in the frame of a root with that yaw."""
    return np.exp(1j * yaw)


def facing(yaw: np.ndarray) -> np.ndarray:
    """The unit facing `(sin yaw, cos yaw)` as `x + i*z`."""
    return np.sin(yaw) + 1j * np.cos(yaw)


class Controller:
    """State of B characters in lanes; `step()` advances all of them by one 60 fps frame, returns its record.

    Lanes join (`merge`) and leave (`split`) at frame boundaries; every operation is per row or per lane
    (terrain look-ups, the start blend; network calls unless rows are call-independent), so a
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
    # views of the packed per-row state (lanes.PACKED, kernels.S_* ...): [B] plan time (frames), distance along the
    # eased path, lag integral, yaw, phase; [B] complex root and cross (root minus its nearest path point); [B] int
    # waited (frames the plan clock waited for an arrival), path_idx, gait_q (the flat plan frame gait_now is from);
    # [B,31] joint positions and velocities (complex x+iz, y); [B,HISTORY] rings of root, facing, height, progress
    tau: np.ndarray
    progress: np.ndarray
    lag_sum: np.ndarray
    yaw: np.ndarray
    phase: np.ndarray
    root: np.ndarray
    cross: np.ndarray
    waited: np.ndarray
    path_idx: np.ndarray
    gait_q: np.ndarray
    j_xz: np.ndarray
    v_xz: np.ndarray
    j_y: np.ndarray
    v_y: np.ndarray
    hist_xz: np.ndarray
    hist_dir: np.ndarray
    hist_h: np.ndarray
    hist_d: np.ndarray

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
        self.state_f, self.state_c = np.zeros((5, B)), np.zeros((2, B), complex)  # packed (kernels.S_*, SC_*)
        self.state_i = np.zeros((3, B), np.int64)  # kernels.SI_*
        self.joints_c, self.joints_f = np.zeros((2, B, layout.N_JOINTS), complex), np.zeros((2, B, layout.N_JOINTS))
        self.hist_c, self.hist_f = np.zeros((2, B, HISTORY), complex), np.zeros((2, B, HISTORY))
        lanes.state_views(self)
        self.root[:] = np.asarray(root_xz, np.float64) @ np.array([1.0, 1j])
        self.yaw[:] = np.array(root_yaw, np.float64)
        h0 = self.heights(self.root)
        lp = np.asarray(joints_local_pos, np.float64)
        lv = np.asarray(joints_local_vel, np.float64)
        inv = 1.0 / heading(self.yaw)[:, None]
        self.j_xz[:] = (lp[..., 0] + 1j * lp[..., 2]) * inv + self.root[:, None]
        self.j_y[:] = lp[..., 1] + h0[:, None]
        self.v_xz[:] = (lv[..., 0] + 1j * lv[..., 2]) * inv
        self.v_y[:] = lv[..., 1]
        self.given = np.zeros(B, bool) if given_pose is None else np.asarray(given_pose, bool)
        self.pose_local = lp[..., 0] + 1j * lp[..., 2]  # [B,31] the start pose in its root's frame
        self.pose_y = self.j_y.copy()
        # phase, tau (plan time, frames), waited (frames the plan clock waited for an arrival), progress (distance
        # along the eased path), path_idx, lag_sum, cross (root minus its nearest path point): zeros
        self.steer = np.zeros((B, 2), complex)  # rows facing off the path: offset and yaw integrals (facing.steer)
        self.gait_now = batch.plan_gait[:, 0].copy()
        # Past trajectory: standing still at the start for a full window.
        self.hist_xz[:] = self.root[:, None]
        self.hist_dir[:] = facing(self.yaw)[:, None]
        self.hist_h[:] = h0[:, None]
        self.hist_gait = np.repeat(self.gait_now[:, None], HISTORY, 1)
        # hist_d: progress along the path (the jumps' obstacles are placed by it), zeros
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
        self.gait_q[:] = self.plan_base[:, 0]  # [B] the plan frame (flat index) gait_now was read from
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

    def _evaluate(self, x: np.ndarray, y: np.ndarray) -> None:
        """The network's `y [B,311]` float32, into `y`. Where the network's rows never depend on the rest of a
        call (`Network.rows_independent`: int8), one `Network.evaluate` for all lanes: lanes needing the same
        model (constant bin, linear pair, cubic) share its session calls; the time is shared out by rows.
        Otherwise one `Network.evaluate` per lane (the calls a lane alone makes)."""
        net = self.net
        into = getattr(net, "evaluate_into", None)
        if len(self.lanes) == 1 or getattr(net, "rows_independent", False):
            t0 = time.perf_counter()
            if into is not None:
                into(x, self.phase, self.mode, y)
            else:
                y[:] = net.evaluate(x, self.phase, self.mode)
            dt = time.perf_counter() - t0
            if len(self.lanes) == 1:
                self.lanes[0].network_seconds += dt
            else:
                for ln, (a, b) in zip(self.lanes, self.bounds):
                    ln.network_seconds += dt * (b - a) / self.B
            return
        for ln, (a, b) in zip(self.lanes, self.bounds):
            t0 = time.perf_counter()
            if into is not None:
                into(x[a:b], self.phase[a:b], self.mode, y[a:b])
            else:
                y[a:b] = net.evaluate(x[a:b], self.phase[a:b], self.mode)
            ln.network_seconds += time.perf_counter() - t0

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

    def step(self, out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Advance every character one frame. Returns the record of this frame packed (`record.pack`: rows
        `[B, ...]` at network scale; `record.unpack` names them): root (complex x+iz, cm), root_h (cm), yaw
        (rad), j_xz (complex [B,31]) and j_y ([B,31]) joint world positions (cm), rot (the network's rotations
        [B,93]), contacts [B,4], phase (rad), progress (cm along the eased path), gait [B,6]; written into `out`
        (`[B,F64_WIDTH]` float64 and `[B,F32_WIDTH]` float32 arrays, e.g. a recorder's slot or
        `record_buffers()`) when given, else into new arrays.
        The per-row maths runs in `kernels.py` (one compiled loop over the rows per stage)."""
        x = self.x
        row_i, row_f, plan_f, plan_c = self._packed()
        k = kernel_consts()
        scr = self._scratch()
        lookup, scr_f, scr_c, y = scr
        self.lookup_idx = lookup
        sf, sc, hc, hf, jc, jf = self.state_f, self.state_c, self.hist_c, self.hist_f, self.joints_c, self.joints_f
        # --- trajectory: past from history, now = root, future from the path at the planned distances
        if self.facing_flat is None:
            kernels.front(
                sf, sc, row_i, row_f, plan_f, self.path_seg_flat, k, lookup, scr_f, scr_c, x, self.head, hc, hf,
                self.hist_gait, self.plan_gait_flat, jc, jf,
            )  # fmt: skip
        else:
            kernels.inputs(sf, sc, row_i, row_f, plan_f, self.path_seg_flat, k, lookup, scr_f, scr_c)
            plan_d = scr_f[:, kernels.W_PLAN_D : kernels.W_PLAN_D + 7]
            fut = slice(kernels.W_FUT_XZ, kernels.W_FUT_XZ + 5), slice(kernels.W_FUT_DIR, kernels.W_FUT_DIR + 5)
            # the facings shown (facing.py)
            scr_c[:, fut[0]], scr_c[:, fut[1]] = facing_mod.steer(self, scr_c[:, fut[0]], scr_c[:, fut[1]], plan_d)
            kernels.assemble(x, self.head, scr_c, hc, hf, self.hist_gait, sf, sc, lookup, self.plan_gait_flat, jc, jf)
        # --- heights: centre and +-25 cm along each sample's local +X, which is (d.z, -d.x) = -1j * d
        jumps = self.any_jumps
        if self.flat_heights is not None and not jumps:
            hs, root_h, h_input = self.flat_heights
            if not getattr(self, "_heights_in_x", False):  # constant: into x once (x keeps it, merged and split)
                x[:, layout.X_HEIGHTS] = h_input
                self._heights_in_x = True
        else:
            traj_xz = scr_c[:, kernels.W_TRAJ_XZ : kernels.W_TRAJ_XZ + 12]
            traj_dir = scr_c[:, kernels.W_TRAJ_DIR : kernels.W_TRAJ_DIR + 12]
            side = -1j * layout.HEIGHT_SIDE_CM * traj_dir
            hs = self.heights(np.concatenate([traj_xz + side, traj_xz, traj_xz - side], 1))  # [B,36] as X_HEIGHTS
            root_h = tables.root_height(hs)  # the mean of the centre block (real terrain only)
            if jumps:  # a jump's box across the path, under all three rows of samples (jump.py)
                fut_d = scr_f[:, kernels.W_FUT_D : kernels.W_FUT_D + 5]
                along = np.concatenate([self.hist_d.take(PAST_NOW_COLS[self.head], 1), fut_d], 1)
                obstacles = Obstacles(self.jump_centre, self.jump_half, self.jump_height)
                hs = np.where(self.jump_rows[:, None], hs + np.tile(obstacles.heights(along), 3), hs)
                root_h = np.where(self.jump_rows, root_h + obstacles.lift(self.progress), root_h)  # over it, smoothly
            x[:, layout.X_HEIGHTS] = hs - root_h[:, None]
            self._heights_in_x = False
        # --- network
        self._evaluate(x, y)
        # --- pose in the current root frame, blended with the previous pose moved by the velocities; the
        # record; the root moved by the network's own velocity (reference post_render), kept near the path, not
        # past the stop in force (the path end, or a stand pause until it is over: measured before, 9.2 cm past
        # a stand after a walk, the plan braking in time but the network stopping late); phase, plan clock
        rec, rec32 = out if out is not None else self.record_buffers(new=True)
        lns = self.lanes
        if len(lns) == 1:
            blending = lns[0].given and lns[0].age < START_BLEND_FRAMES
        else:
            blending = any(ln.age < START_BLEND_FRAMES and ln.given for ln in lns)
        old_root = self.root.copy() if blending else self.root
        kernels.back(
            y, root_h, sf, sc, self.state_i, self.gait_now, jc, jf, lookup, scr_f, scr_c, row_i, row_f,
            self.path_xz_flat, plan_f, plan_c, self.plan_gait_flat, hc, hf, self.hist_gait, self.head, k, rec, rec32,
        )  # fmt: skip
        self.head = (self.head + 1) % HISTORY
        if blending:
            lanes.start_blend(self, rec, scr_c[:, kernels.W_E], old_root, START_BLEND_FRAMES)
        for ln in lns:
            ln.age += 1
        return rec, rec32

    def record_buffers(self, new: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """`([B,F64_WIDTH] float64, [B,F32_WIDTH] float32)` arrays a frame's record can be written into: new ones,
        or (`new=False`) this controller's own, reused every frame (for a caller that copies the record out
        before the next step)."""
        if new:
            return np.empty((self.B, frame_record.F64_WIDTH)), np.empty((self.B, frame_record.F32_WIDTH), np.float32)
        bufs = getattr(self, "_record_bufs", None)
        if bufs is None or len(bufs[0]) != self.B:
            bufs = self._record_bufs = self.record_buffers(new=True)
        return bufs

    def _scratch(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A frame's working arrays, made once per controller: the plan look-up `[B,7]` (flat plan indices),
        floats `[B,12]` and complex `[B,35]` (`kernels.W_*` columns), the network's output `[B,311]` float32."""
        scr = getattr(self, "_scratch_arrays", None)
        if scr is None or len(scr[0]) != self.B:
            B = self.B
            scr = self._scratch_arrays = (
                np.zeros((B, 7), np.int64),
                np.zeros((B, kernels.W_FUT_D + 5)),
                np.zeros((B, kernels.W_COMPLEX), complex),
                np.zeros((B, layout.Y_DIM), np.float32),
            )
        return scr

    def _packed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The kernels' packed tables (`kernels.I_*`, `F_*`, `P_*`, `C_*` columns): per row ints `[B,5]` and floats
        `[B,3]`, per plan frame floats `[B*P,6]` and complex `[B*P,2]`; made on a controller's first step
        (merge and split make new controllers, with new flat tables)."""
        p = getattr(self, "_packed_tables", None)
        if p is not None and p[0] is self.plan_dist_flat and p[1] is self.path_seg_flat and len(p[2]) == self.B:
            return p[2:]
        row_i = np.stack([self.plan_last[:, 0], self.plan_base[:, 0], self.last_idx[:, 0], self.last_seg[:, 0],
                          self.path_base[:, 0]], 1).astype(np.int64)  # fmt: skip
        row_f = np.stack([self.end_cm, self.inv_spacing[:, 0], self.spacing], 1).astype(np.float64)
        plan_f = np.stack([self.plan_dist_flat, self.plan_gain_flat, self.plan_stand_flat, self.plan_phase_gain_flat,
                           self.plan_stop_cm_flat, self.plan_stand_in_flat.astype(np.float64)], 1)  # fmt: skip
        plan_c = np.stack([self.plan_stop_xz_flat, self.plan_stop_dir_flat], 1).astype(complex)
        self._packed_tables = (self.plan_dist_flat, self.path_seg_flat, row_i, row_f, plan_f, plan_c)
        return row_i, row_f, plan_f, plan_c
