"""The engine entry: `Engine.animate(request) -> response`, the same in-process, from the CLI and behind gRPC.

validate -> prepare (paths eased, plans, terrain sampler) -> batched controller loop (one network call per
mode group per frame) -> post-process per character (rotations fitted to the pose, foot IK, output frame
rate, hemisphere-continuous quaternions) -> `pb.AnimateResponse`.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Iterator

import numpy as np

from . import gaits, ik, metrics, quat
from . import skeleton as sk_mod
from .controller import Batch, Controller
from .errors import Cancelled, RequestError
from .geometry import path as path_mod
from .geometry import terrain as terrain_mod
from .network import MODES, shared_network
from .plan import Segment, build_plan
from ..client.contract import FRAME_FIELDS
from ..proto import locomotion_pb2 as pb
from ..codec.request import CharacterSpec, Limits, validate_request

LEAD_IN_MIN_CM = 5.0
TIMEOUT_SLACK = 1.5


@dataclasses.dataclass
class Prepared:
    spec: CharacterSpec
    path: path_mod.EasedPath  # network scale
    plan: object
    root_xz: np.ndarray  # network scale
    yaw: float
    local_pos: np.ndarray  # [31,3] root-local
    local_vel: np.ndarray
    lead_in_cm: float
    segments: list = dataclasses.field(default_factory=list)  # plan.Segment list (eased distances)


def auto_corner_radius(spec: CharacterSpec) -> float:
    """Easing radius from the fastest gait asked for: turning at most ~5 degrees per frame needs a radius
    of about speed / 0.09 rad; walking gives 40 cm, jogging 60 cm."""
    fastest = max([gaits.NATURAL_SPEED[s.gait] * s.speed_scale for s in spec.segments] + [gaits.NATURAL_SPEED["walk"]])
    return max(40.0, 21.0 * fastest)


def facing_from_pose(pose: np.ndarray) -> float:
    """Yaw of a pose from its hips and shoulders (left minus right is the character's +X)."""
    across = (pose[17] - pose[24]) + (pose[2] - pose[7])
    fwd = np.cross(across, [0.0, 1.0, 0.0])
    return float(np.arctan2(fwd[0], fwd[2]))


class Engine:
    """Loads the network once; animates requests of many characters in one batch per phase mode."""

    def __init__(self, weights=None, modes=MODES, limits: Limits | None = None, network=None):
        self.network = network or shared_network(weights, modes)
        self.limits = limits or Limits()
        self.skeleton = sk_mod.default_skeleton()
        w = self.network.weights
        y = w.Ymean.astype(np.float64)
        self.neutral_pos = y[32:125].reshape(31, 3)
        self.neutral_vel = np.zeros((31, 3))

    @property
    def weights_sha256(self) -> str:
        return self.network.weights_sha256

    # ---- messages about the engine
    def skeleton_proto(self) -> pb.Skeleton:
        sk = self.skeleton
        _, rest_pos = sk.rest_global()
        hip_h = float(rest_pos[0, 1] - min(rest_pos[sk_mod.HEEL_L, 1], rest_pos[sk_mod.TOE_L, 1]))
        return pb.Skeleton(
            joint_names=list(sk.names), parents=[int(p) for p in sk.parents],
            rest_translation_cm=sk.rest_translation_cm.reshape(-1).tolist(),
            rest_rotation=sk.rest_rotation.reshape(-1).tolist(), weak_joints=list(sk_mod.WEAK_JOINTS),
            hip_height_cm=hip_h, foot_joints=list(sk_mod.FOOT_JOINTS))

    def server_info_gaits(self) -> list:
        lo, hi = gaits.SPEED_SCALE_RANGE
        return [pb.GaitInfo(gait=gaits.name_to_proto(n), name=n, natural_speed_cm_per_frame=gaits.NATURAL_SPEED[n],
                            min_speed_cm_per_frame=gaits.NATURAL_SPEED[n] * lo,
                            max_speed_cm_per_frame=gaits.NATURAL_SPEED[n] * hi) for n in gaits.NAMES]

    # ---- preparation
    def _terrain(self, request, terrain_resolver):
        msg = request.terrain if request.HasField("terrain") else None
        if msg is not None and msg.WhichOneof("kind") == "terrain_id":
            if terrain_resolver is None:
                raise RequestError("terrain.terrain_id", f"{msg.terrain_id!r} is not known here; send the terrain "
                                                         "itself in-process", code="NOT_FOUND")
            msg = terrain_resolver(msg.terrain_id)
        return terrain_mod.terrain_from_proto(msg, self.limits.max_mesh_triangles)

    def _prepare_character(self, spec: CharacterSpec, heights_world) -> Prepared:
        sc = spec.scale
        path_xz = spec.path_xz / sc
        segments = list(spec.segments)
        lead = 0.0
        if spec.pose is not None:
            pose = spec.pose / sc
            root_xz = pose[0, [0, 2]].copy()
            lead = float(np.linalg.norm(root_xz - path_xz[0]))
            if lead > LEAD_IN_MIN_CM:
                path_xz = np.vstack([root_xz, path_xz])
            else:
                lead = 0.0
            yaw = facing_from_pose(pose)
            ground = float(heights_world(spec.pose[0, [0, 2]][None])[0]) / sc
            c, s = np.cos(yaw), np.sin(yaw)
            rel = pose - np.array([root_xz[0], ground, root_xz[1]])
            local = np.stack([rel[:, 0] * c - rel[:, 2] * s, rel[:, 1], rel[:, 0] * s + rel[:, 2] * c], -1)
            if spec.previous_pose is not None:
                v = (spec.pose - spec.previous_pose) / sc
                local_vel = np.stack([v[:, 0] * c - v[:, 2] * s, v[:, 1], v[:, 0] * s + v[:, 2] * c], -1)
            else:
                local_vel = np.zeros((31, 3))
        else:
            root_xz = path_xz[0].copy()
            d = path_xz[1] - path_xz[0]
            yaw = float(np.arctan2(d[0], d[1]))
            local, local_vel = self.neutral_pos, self.neutral_vel
        radius = (spec.corner_radius_cm or auto_corner_radius(spec)) / sc
        eased = path_mod.ease(path_xz, radius)
        # Segment distances are along the user's path (world); shift by the lead-in, map to the eased path.
        to_e = lambda d: float(eased.to_eased(d / sc + lead))  # noqa: E731
        plan_segments = [Segment(gait=s.gait, start_cm=to_e(s.start_cm), end_cm=to_e(s.end_cm),
                                 speed_scale=s.speed_scale, stand_frames=int(round(s.stand_seconds * 60)),
                                 arrival_frame_60=(s.arrival_frame * 60.0 / spec.output_fps) if s.arrival_frame else None,
                                 index=s.index) for s in segments]
        plan = build_plan(eased, plan_segments, int(round(spec.settle_seconds * 60)), f"characters[{spec.index}]",
                          spec.output_fps)
        if plan.frames > self.limits.max_frames:
            raise RequestError(f"characters[{spec.index}].path_xz_cm",
                               f"needs about {plan.frames} frames at 60 fps, the limit is {self.limits.max_frames}; "
                               "shorten the path or split it")
        return Prepared(spec, eased, plan, root_xz, yaw, local, local_vel, lead * sc, plan_segments)

    def prepare(self, request, terrain_resolver=None):
        specs = validate_request(request, self.limits)
        terrain = self._terrain(request, terrain_resolver)
        # The frame loop samples a heightfield: rasterise a mesh over the region the characters can reach.
        if isinstance(terrain, terrain_mod.MeshTerrain):
            allp = np.vstack([s.path_xz for s in specs] + [s.pose[:, [0, 2]] for s in specs if s.pose is not None])
            lo, hi = allp.min(0) - 300, allp.max(0) + 300
            loop_terrain = terrain_mod.to_heightfield(terrain, (lo[0], hi[0]), (lo[1], hi[1]))
        else:
            loop_terrain = terrain
        prepared = [self._prepare_character(s, terrain.heights) for s in specs]
        total = sum(p.plan.frames for p in prepared)
        if total > self.limits.max_character_frames:
            raise RequestError("characters", f"needs about {total} character-frames, the limit is "
                                             f"{self.limits.max_character_frames} per request; split the request")
        return prepared, terrain, loop_terrain

    # ---- the loop
    def _batch(self, group: list[Prepared], loop_terrain) -> Batch:
        M = max(len(p.path.s) for p in group)
        P = max(p.plan.frames for p in group)
        B = len(group)
        pxz, pdir = np.zeros((B, M), complex), np.zeros((B, M), complex)
        pd, pg, pgain = np.zeros((B, P)), np.zeros((B, P, 6)), np.ones((B, P))
        for i, p in enumerate(group):
            n, t = len(p.path.s), p.plan.frames
            c_xz = p.path.xz @ np.array([1.0, 1j])
            c_dir = p.path.tangent @ np.array([1.0, 1j])
            pxz[i, :n], pxz[i, n:] = c_xz, c_xz[-1]
            pdir[i, :n], pdir[i, n:] = c_dir, c_dir[-1]
            pd[i, :t], pd[i, t:] = p.plan.distance_cm, p.plan.distance_cm[-1]
            pg[i, :t], pg[i, t:] = p.plan.gait, p.plan.gait[-1]
            pgain[i, :t] = p.plan.show_gain
        return Batch(path_xz=pxz, path_dir=pdir, path_spacing=np.array([p.path.spacing for p in group]),
                     path_n=np.array([len(p.path.s) for p in group]),
                     plan_dist=pd, plan_gait=pg, plan_gain=pgain, plan_len=np.array([p.plan.frames for p in group]),
                     scale=np.array([p.spec.scale for p in group]), heights_world=loop_terrain.heights_xz)

    def run(self, prepared: list[Prepared], loop_terrain, progress=None, cancel=None):
        """Step every mode group together until each character has finished. Returns per-character raw
        records (dict of [T,...] arrays, network scale), which characters timed out, and the time spent in
        the network (`self.last_timing` also has the whole loop's)."""
        groups: dict[str, np.ndarray] = {}
        for i, p in enumerate(prepared):
            groups.setdefault(p.spec.mode, []).append(i)
        runs = []
        for mode, idx in groups.items():
            grp = [prepared[i] for i in idx]
            ctrl = Controller(self.network, mode, self._batch(grp, loop_terrain),
                              np.array([p.root_xz for p in grp]), np.array([p.yaw for p in grp]),
                              np.array([p.local_pos for p in grp]), np.array([p.local_vel for p in grp]))
            plan_len = np.array([p.plan.frames for p in grp])
            limit = (plan_len * TIMEOUT_SLACK).astype(int) + 120
            runs.append({"idx": idx, "ctrl": ctrl, "records": [], "plan_len": plan_len, "limit": limit,
                         "end": np.array([p.path.length for p in grp]), "done_at": np.full(len(grp), -1),
                         "finished": np.zeros(len(grp), bool)})
        frame = 0
        estimate = max(p.plan.frames for p in prepared)
        step_t = 0.0
        n_total = len(prepared)
        while any((r["done_at"] < 0).any() for r in runs):
            if cancel is not None and cancel():
                raise Cancelled("cancelled")
            t0 = time.perf_counter()
            for r in runs:
                if (r["done_at"] >= 0).all():
                    continue
                ctrl = r["ctrl"]
                r["records"].append(ctrl.step())
                finished = (ctrl.tau >= r["plan_len"] - 1) & (ctrl.progress >= r["end"] - 3.0)
                newly = (r["done_at"] < 0) & (finished | (frame + 1 >= r["limit"]))
                r["finished"] |= newly & finished
                r["done_at"][newly] = frame + 1
            step_t += time.perf_counter() - t0
            frame += 1
            if progress is not None and frame % 10 == 0:
                done = sum(int((r["done_at"] >= 0).sum()) for r in runs)
                progress(pb.Progress(frames_done=frame, frames_total=max(estimate, frame),
                                     characters_done=done, characters_total=n_total))
        if progress is not None:
            progress(pb.Progress(frames_done=frame, frames_total=frame, characters_done=n_total,
                                 characters_total=n_total))
        raws: list = [None] * n_total
        timed_out = np.zeros(n_total, bool)
        for r in runs:
            stacked = {key: np.stack([rec[key] for rec in r["records"]]) for key in r["records"][0]}
            for k, i in enumerate(r["idx"]):
                raws[i] = {key: val[:r["done_at"][k], k] for key, val in stacked.items()}
                timed_out[i] = not r["finished"][k]
        self.last_timing = {"loop_seconds": step_t, "network_seconds": sum(r["ctrl"].network_seconds for r in runs)}
        return raws, timed_out, self.last_timing["network_seconds"]

    def _refine_arrivals(self, prepared, raws, timed_out, loop_terrain, progress, cancel):
        """Characters with arrival frames: measure when the root really crossed each constrained segment
        end, move the plan's targets by the miss (the network answers a plan a frame or two early or late
        around gait changes), and run those characters once more. Deterministic, one pass."""
        redo = []
        for i, p in enumerate(prepared):
            constrained = [sg for sg in p.segments if sg.arrival_frame_60 is not None]
            if not constrained or timed_out[i]:
                continue
            root = np.stack([raws[i]["root"].real, raws[i]["root"].imag], -1)
            along = metrics.distance_along_path(root, p.path.xz)
            misses = {}
            for sg in constrained:
                crossed = metrics.crossing_frame(along, sg.end_cm)
                misses[sg.index] = (len(along) if crossed is None else crossed) - sg.arrival_frame_60
            if max(abs(m) for m in misses.values()) <= 0.5:
                continue
            shifted = [dataclasses.replace(sg, arrival_frame_60=sg.arrival_frame_60 - misses[sg.index])
                       if sg.index in misses else sg for sg in p.segments]
            try:
                plan = build_plan(p.path, shifted, int(round(p.spec.settle_seconds * 60)), "")
            except RequestError:
                continue  # the corrected target is outside the gaits' range: keep the first result
            redo.append((i, dataclasses.replace(p, plan=plan, segments=shifted)))
        if not redo:
            return raws, timed_out
        again, again_timed_out, _ = self.run([p for _, p in redo], loop_terrain, progress, cancel)
        raws, timed_out = list(raws), np.array(timed_out)
        for (i, _), raw, t in zip(redo, again, again_timed_out):
            raws[i], timed_out[i] = raw, t
        return raws, timed_out

    # ---- post-processing
    def finish_all(self, prepared: list[Prepared], raws: list[dict], terrain, timed_out) -> list:
        """Rotations fitted to the pose, foot IK and FK for all characters at once (their frames side by
        side), then per character: output frame rate, continuous quaternions, the result message.

        Rotations and positions stay component-major (`[4|3, 31, N]`, frames last and contiguous) from the
        network outputs to the final FK; only the foot IK and the messages see `[N, 31, 4]`."""
        sk = self.skeleton
        lengths = np.array([len(r["yaw"]) for r in raws])
        ends = np.cumsum(lengths)
        bounds = list(zip(ends - lengths, ends))
        cat = {k: np.concatenate([r[k] for r in raws]) for k in
               ("root", "root_h", "yaw", "j_xz", "j_y", "rot", "contacts", "phase", "progress")}
        N = len(cat["yaw"])
        scale = np.repeat([p.spec.scale for p in prepared], lengths)
        hips = np.stack([cat["j_xz"][:, 0].real, cat["j_y"][:, 0], cat["j_xz"][:, 0].imag], -1)  # [N,3]
        local = np.empty((4, 31, N))
        for f in sk_mod.frame_blocks(N):
            # The network's rotations are relative to the root's facing (global = yaw rotation * quat(v)).
            # Fitting commutes with turning everything about +Y, so it runs in that facing frame, on the
            # joint positions turned by -yaw; only the root's local rotation then needs the yaw back (every
            # other local rotation is relative to a parent that carries the same yaw). [4|3, 31, n]
            v = np.empty((3, 31, f.stop - f.start))
            v[...] = cat["rot"][f].reshape(-1, 31, 3).T
            g_rot = quat.from_network_expmap_cmajor(v)
            xz = cat["j_xz"][f] * np.exp(1j * cat["yaw"][f])[:, None]  # x + iz turned by -yaw about +Y
            target = v  # reuse the buffer: network scale positions
            target[0], target[1], target[2] = xz.real.T, cat["j_y"][f].T, xz.imag.T
            lf = sk_mod.global_to_local_cmajor(sk, sk_mod.fit_rotations_cmajor(sk, g_rot, target), out=local[..., f])
            quat.yaw_mul_cmajor(cat["yaw"][f], lf[:, 0], out=lf[:, 0])
        use_ik = [i for i, p in enumerate(prepared) if p.spec.foot_ik]
        if use_ik:
            every = len(use_ik) == len(prepared)
            rows = slice(None) if every else np.concatenate([np.arange(*bounds[i]) for i in use_ik])
            sub_ends = np.cumsum(lengths[use_ik])
            sub_scale = scale[rows]

            def heights_net(xz):
                sc = sub_scale.reshape((-1,) + (1,) * (xz.ndim - 1))
                return terrain.heights(xz * sc) / sc[..., 0]
            # ik takes [N,31,4]: the transposed view is one, and ik's own copy of it keeps this memory
            # order, so its result transposes back to component-major without a copy.
            ik_local, hips[rows] = ik.solve(sk, hips[rows], local[:, :, rows].T, cat["contacts"][rows],
                                            heights_net, list(zip(sub_ends - lengths[use_ik], sub_ends)),
                                            ground_ref=cat["root_h"][rows])
            if every:
                local = np.asarray(ik_local).T
            else:
                local[:, :, rows] = np.asarray(ik_local).T
        # Per character: output frame rate (linear / slerp resampling of the few not at 60 fps).
        series = []
        for i, p in enumerate(prepared):
            a, b = bounds[i]
            sc = p.spec.scale
            root = np.stack([cat["root"][a:b].real, cat["root_h"][a:b], cat["root"][a:b].imag], -1)
            series.append(resample({"root": root * sc, "hips": hips[a:b] * sc, "yaw": np.unwrap(cat["yaw"][a:b]),
                                    "contacts": cat["contacts"][a:b], "phase": np.unwrap(cat["phase"][a:b]),
                                    "progress": cat["progress"][a:b] * sc, "local": local[:, :, a:b]},
                                   p.spec.output_fps))
        out_len = np.array([len(s["yaw"]) for s in series])
        out_end = np.cumsum(out_len)
        if all(p.spec.output_fps == 60 for p in prepared):
            out_local = local
        else:
            out_local = np.concatenate([s["local"] for s in series], -1)
        del local
        # Continuous quaternions per character, then one FK for everyone (unit scale, scaled after).
        quat.make_continuous_cmajor(out_local, out_end - out_len)
        out_scale = np.repeat([p.spec.scale for p in prepared], out_len)
        _, rel = sk_mod.forward_kinematics_cmajor(sk, np.zeros((3, 1)), out_local, rotations=False)  # unit scale
        rel *= out_scale
        rel += np.concatenate([s["hips"] for s in series]).T[:, None]
        # One transposing copy each to the messages' float32 [N, 31, 3|4], then cheap slices.
        joints, rotations = _frames_major(rel), _frames_major(out_local)
        return [self._result(p, s, joints[e - n:e], rotations[e - n:e], bool(t))
                for p, s, n, e, t in zip(prepared, series, out_len, out_end, timed_out)]

    def _result(self, p: Prepared, series: dict, joints, rotations, timed_out: bool) -> pb.CharacterResult:
        sk = self.skeleton
        progress = np.maximum(series["progress"] - p.lead_in_cm, 0.0)
        warnings = []
        if timed_out:
            warnings.append("did not reach the end of the path in time; check the path for spots the character "
                            "cannot pass (very sharp turns, steep terrain)")
        res = pb.CharacterResult(id=p.spec.id, fps=p.spec.output_fps, frame_count=len(joints), warnings=warnings)
        res.MergeFromString(b"".join(_packed_floats(pb.CharacterResult.DESCRIPTOR.fields_by_name[name].number, arr)
                                     for name, arr in (
            ("root_position_cm", series["root"]),
            ("root_yaw_rad", np.mod(series["yaw"] + np.pi, 2 * np.pi) - np.pi),
            ("joint_positions_cm", joints),
            ("joint_rotations", rotations),
            ("contacts", np.clip(series["contacts"], 0, 1)),
            ("phase_rad", np.mod(series["phase"], 2 * np.pi)),
            ("path_distance_cm", progress),
            ("bone_offsets_cm", sk.rest_translation_cm * p.spec.scale))))
        return res

    # ---- entry points
    def animate(self, request, progress: Callable | None = None, cancel: Callable | None = None,
                terrain_resolver: Callable | None = None) -> pb.AnimateResponse:
        t0 = time.perf_counter()
        prepared, terrain, loop_terrain = self.prepare(request, terrain_resolver)
        raws, timed_out, net_t = self.run(prepared, loop_terrain, progress, cancel)
        raws, timed_out = self._refine_arrivals(prepared, raws, timed_out, loop_terrain, progress, cancel)
        results = self.finish_all(prepared, raws, terrain, timed_out)
        stats = pb.AnimateStats(character_frames=int(sum(len(r["yaw"]) for r in raws)),
                                seconds=time.perf_counter() - t0, network_seconds=net_t,
                                weights_sha256=self.weights_sha256)
        return pb.AnimateResponse(characters=results, stats=stats)

    def animate_events(self, request, cancel: Callable | None = None, terrain_resolver: Callable | None = None,
                       chunk_frames: int = 240) -> Iterator[pb.AnimateEvent]:
        """Progress events while stepping, then each character's frames in chunks, then the stats.

        The loop runs in a worker thread so progress streams while it computes; `cancel()` stops it."""
        import queue
        import threading

        events: queue.Queue = queue.Queue()
        out: dict = {}

        def work():
            try:
                out["response"] = self.animate(request, progress=lambda pr: events.put(pr), cancel=cancel,
                                               terrain_resolver=terrain_resolver)
            except BaseException as exc:  # handed to the consumer thread
                out["error"] = exc
            finally:
                events.put(None)

        worker = threading.Thread(target=work, name="pfnn-animate", daemon=True)
        worker.start()
        while True:
            item = events.get()
            if item is None:
                break
            yield pb.AnimateEvent(progress=item)
        worker.join()
        if "error" in out:
            raise out["error"]
        resp = out["response"]
        for ci, res in enumerate(resp.characters):
            for first in range(0, max(res.frame_count, 1), chunk_frames):
                yield pb.AnimateEvent(chunk=pb.FrameChunk(character_index=ci, first_frame=first,
                                                          frames=slice_result(res, first, first + chunk_frames)))
        yield pb.AnimateEvent(done=resp.stats)


def _frames_major(a) -> np.ndarray:
    """Component-major `[C, 31, N]` to contiguous float32 `[N, 31, C]` (one 2-D transpose per component:
    about twice as fast as numpy's 3-D one)."""
    out = np.empty(a.shape[::-1], np.float32)
    for c in range(a.shape[0]):
        out[..., c] = a[c].T
    return out


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _packed_floats(field_number: int, arr) -> bytes:
    """Wire bytes of a packed `repeated float` field: far faster than filling it from a Python list."""
    data = np.ascontiguousarray(arr, "<f4").tobytes()
    if not data:
        return b""
    return _varint(field_number << 3 | 2) + _varint(len(data)) + data


def slice_result(res: pb.CharacterResult, a: int, b: int) -> pb.CharacterResult:
    """Frames [a, b) of a result (the first slice also carries warnings and bone offsets)."""
    b = min(b, res.frame_count)
    part = pb.CharacterResult(id=res.id, fps=res.fps, frame_count=res.frame_count)
    for name, width in FRAME_FIELDS.items():
        getattr(part, name).extend(getattr(res, name)[a * width:b * width])
    if a == 0:
        part.warnings.extend(res.warnings)
        part.bone_offsets_cm.extend(res.bone_offsets_cm)
    return part


def resample(series: dict, fps: int) -> dict:
    """60 fps series to `fps`: linear for vectors `[T, ...]`, slerp for `local` quaternions, component-major
    `[4, 31, T]` (time last)."""
    T = len(series["yaw"])
    if fps == 60 or T < 2:
        return series
    n = int(np.floor((T - 1) * fps / 60.0)) + 1
    t = np.arange(n) * 60.0 / fps
    i0 = np.minimum(t.astype(np.int64), T - 2)
    f = t - i0
    out = {}
    for key, val in series.items():
        if key == "local":
            out[key] = quat.slerp_cmajor(val[..., i0], val[..., i0 + 1], f)
        else:
            ff = f.reshape((-1,) + (1,) * (val.ndim - 1))
            out[key] = val[i0] * (1 - ff) + val[i0 + 1] * ff
    return out
