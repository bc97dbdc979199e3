"""Shared core of the DCC clients (Blender, Maya): plain Python, no numpy, no bpy/maya.

Everything a client needs between its scene and the service's messages: unit and axis conversion,
quaternion maths, forward kinematics, building an `AnimateRequest` from plain lists, and turning a
`CharacterResult` into per-bone key lists for a rig whose bones may be oriented however the DCC likes.

Conventions: quaternions are tuples `(w, x, y, z)` acting on column vectors; flat lists are frame-major
as in the contract (`[F,31,3]` flattened). "Service space" is the contract's: centimetres, Y up.
"Blender space" is Z up, metres: `(x, y, z)_blender -> 100 * (x, z, -y)_service`.

Keys are world-space offsets from the rest pose (`delta_j = G_j * G_rest_j^-1`) applied to the rig's own
rest orientations, so a rig whose bones point elsewhere (Blender's Y-along-the-bone) is keyed correctly.
Artists' rigs with other names, rest poses and proportions go through `client.retarget` (joint maps,
presets, rest-pose alignment, foot IK), which builds on the functions here.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import struct
from array import array
from pathlib import Path

N_JOINTS = 31
CM_PER_M = 100.0
SUPPORTED_OUTPUT_FPS = (24, 25, 30, 50, 60)
INTERNAL_FPS = 60

# ---------------------------------------------------------------------------------------------- axes

_H = math.sqrt(0.5)
# Rotation taking service-space vectors to Blender-space vectors: +90 degrees about X
# (service +Y up -> Blender +Z up, service +Z forward -> Blender -Y).
Q_BLENDER_FROM_SERVICE = (_H, _H, 0.0, 0.0)
Q_SERVICE_FROM_BLENDER = (_H, -_H, 0.0, 0.0)


def service_cm_from_blender_m(p_m):
    """One Blender point `(x, y, z)` in metres -> service point in cm: `100 * (x, z, -y)`."""
    x, y, z = p_m
    return (CM_PER_M * x, CM_PER_M * z, -CM_PER_M * y)


def blender_m_from_service_cm(p_cm):
    """One service point in cm -> Blender point in metres (inverse of `service_cm_from_blender_m`)."""
    x, y, z = p_cm
    return (x / CM_PER_M, -z / CM_PER_M, y / CM_PER_M)


def service_cm_from_blender_m_flat(flat_m):
    """Flat `[N*3]` Blender metres -> flat `[N*3]` service cm."""
    out = [0.0] * len(flat_m)
    out[0::3] = [CM_PER_M * v for v in flat_m[0::3]]
    out[1::3] = [CM_PER_M * v for v in flat_m[2::3]]
    out[2::3] = [-CM_PER_M * v for v in flat_m[1::3]]
    return out


def blender_m_from_service_cm_flat(flat_cm):
    """Flat `[N*3]` service cm -> flat `[N*3]` Blender metres."""
    out = [0.0] * len(flat_cm)
    out[0::3] = [v / CM_PER_M for v in flat_cm[0::3]]
    out[1::3] = [-v / CM_PER_M for v in flat_cm[2::3]]
    out[2::3] = [v / CM_PER_M for v in flat_cm[1::3]]
    return out


def blender_quat_from_service(q):
    """A rotation written in service axes -> the same physical rotation written in Blender axes."""
    return quat_mul(quat_mul(Q_BLENDER_FROM_SERVICE, q), Q_SERVICE_FROM_BLENDER)


# --------------------------------------------------------------------------------------- quaternions

IDENTITY = (1.0, 0.0, 0.0, 0.0)


def quat_mul(a, b):
    """Hamilton product `a * b` (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_conj(q):
    """Conjugate, the inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n == 0.0:
        return IDENTITY
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q, v):
    """Rotate the vector `v` (3) by the unit quaternion `q`."""
    w, x, y, z = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx))


def quat_between(u, v):
    """The shortest rotation taking direction `u` to direction `v` (both 3-vectors, any length > 0)."""
    nu = math.sqrt(sum(c * c for c in u))
    nv = math.sqrt(sum(c * c for c in v))
    ux, uy, uz = (c / nu for c in u)
    vx, vy, vz = (c / nv for c in v)
    d = ux * vx + uy * vy + uz * vz
    if d < -0.999999:  # opposite: turn half way round any axis perpendicular to u
        ax, ay, az = (0.0, -uz, uy) if abs(ux) < 0.9 else (-uy, ux, 0.0)
        return quat_normalize((0.0, ax, ay, az))
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    return quat_normalize((1.0 + d, cx, cy, cz))


def quat_to_matrix3(q):
    """Row-major 3x3 rotation matrix (tuple of 3 rows) of a unit quaternion."""
    w, x, y, z = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_from_matrix3(m):
    """Unit quaternion (w >= 0) of a row-major 3x3 rotation matrix."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    q = quat_normalize(q)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def quat_from_yaw(yaw_rad):
    """Rotation by `yaw_rad` about service +Y."""
    return (math.cos(0.5 * yaw_rad), 0.0, math.sin(0.5 * yaw_rad), 0.0)


# ------------------------------------------------------------------------------------------ skeleton

@dataclasses.dataclass(frozen=True)
class SkeletonDef:
    """The network skeleton as plain lists: from the `Skeleton` message or `data/skeleton.json`."""
    names: tuple
    parents: tuple                 # [31], -1 for the root
    rest_translation_cm: tuple     # [31] of (x, y, z): local offset from the parent
    rest_rotation: tuple           # [31] of (w, x, y, z): local rest rotation; joint 0's is global

    @classmethod
    def from_message(cls, msg) -> "SkeletonDef":
        """From a `pfnn.locomotion.v1.Skeleton` message (the GetSkeleton answer)."""
        t = list(msg.rest_translation_cm)
        r = list(msg.rest_rotation)
        return cls(tuple(msg.joint_names), tuple(msg.parents),
                   tuple(tuple(t[3 * j:3 * j + 3]) for j in range(len(msg.joint_names))),
                   tuple(quat_normalize(tuple(r[4 * j:4 * j + 4])) for j in range(len(msg.joint_names))))

    @classmethod
    def from_json(cls, data: dict) -> "SkeletonDef":
        """From the dict of `pfnn_locomotion/data/skeleton.json`."""
        return cls(tuple(data["joint_names"]), tuple(data["parents"]),
                   tuple(tuple(p) for p in data["rest_translation_cm"]),
                   tuple(quat_normalize(tuple(q)) for q in data["rest_rotation_wxyz"]))

    @classmethod
    def bundled(cls) -> "SkeletonDef":
        """The skeleton shipped with the package (`data/skeleton.json`), for use without a server."""
        path = Path(__file__).resolve().parent.parent / "data" / "skeleton.json"
        return cls.from_json(json.loads(path.read_text()))

    def children(self, j: int) -> list:
        return [i for i, p in enumerate(self.parents) if p == j]

    def rest_global(self):
        """Rest-pose global rotations and positions (service cm), root at its rest offset."""
        return forward_kinematics(self.parents, self.rest_translation_cm,
                                  self.rest_translation_cm[0], self.rest_rotation)


def forward_kinematics(parents, offsets_cm, root_position_cm, local_rotations):
    """Global rotations `[31] (w,x,y,z)` and positions `[31] (x,y,z)` of one frame, from the root's
    world position, the local rotations (joint 0's is global) and the bone offsets `[31] (x,y,z)`.
    Parents must precede their children (they do in the network skeleton)."""
    n = len(parents)
    g_rot = [IDENTITY] * n
    g_pos = [(0.0, 0.0, 0.0)] * n
    g_rot[0] = tuple(local_rotations[0])
    g_pos[0] = tuple(root_position_cm)
    for j in range(1, n):
        p = parents[j]
        g_rot[j] = quat_mul(g_rot[p], local_rotations[j])
        off = quat_rotate(g_rot[p], offsets_cm[j])
        pp = g_pos[p]
        g_pos[j] = (pp[0] + off[0], pp[1] + off[1], pp[2] + off[2])
    return g_rot, g_pos


# ------------------------------------------------------------------------------------- rig building

@dataclasses.dataclass(frozen=True)
class RestBone:
    """One bone of a rig built for the network skeleton, in Blender armature space (metres, Z up)."""
    name: str
    parent: int
    head_m: tuple          # (x, y, z)
    rotation: tuple        # (w, x, y, z): bone frame; its +Y axis runs from head to tail
    length_m: float


def _bone_direction_service(sk: SkeletonDef, g_pos, j: int):
    """Service-space direction a bone should point: to the mean of its nearest descendants that do not
    sit on it (zero-length joints are looked through), the spine for the root, else its parent's
    direction (end joints)."""
    if sk.parents[j] < 0:
        return (0.0, 1.0, 0.0)
    targets, frontier = [], list(sk.children(j))
    while frontier:
        c = frontier.pop()
        d = [g_pos[c][k] - g_pos[j][k] for k in range(3)]
        if math.sqrt(sum(v * v for v in d)) > 1e-3:
            targets.append(d)
        else:
            frontier.extend(sk.children(c))
    if targets:
        mean = [sum(t[k] for t in targets) / len(targets) for k in range(3)]
        if math.sqrt(sum(v * v for v in mean)) > 1e-3:
            return tuple(mean)
    p = sk.parents[j]
    while p >= 0:
        d = [g_pos[j][k] - g_pos[p][k] for k in range(3)]
        if math.sqrt(sum(v * v for v in d)) > 1e-3:
            return tuple(d)
        p = sk.parents[p]
    return (0.0, 1.0, 0.0)


def rest_bones_blender(sk: SkeletonDef, min_length_cm: float = 4.0):
    """Bones for a Blender armature in the network's rest pose: heads at the rest joint positions
    relative to the ground point under the root (so the object origin is where the character stands),
    each bone's Y axis pointing along the limb. Returns `(bones, origin_offset_cm)` where
    `origin_offset_cm` is the service-space point the armature origin stands for (root x, 0, root z).
    The mesh of the demo character is placed with the same offset."""
    g_rot, g_pos = sk.rest_global()
    origin = (g_pos[0][0], 0.0, g_pos[0][2])
    bones = []
    for j, name in enumerate(sk.names):
        d = _bone_direction_service(sk, g_pos, j)
        # bone frame = joint frame, turned so that its Y axis (the bone's length) points along d; as a
        # matrix it takes bone-local vectors to service space, and C then to Blender's armature space
        local_d = quat_rotate(quat_conj(g_rot[j]), d)
        frame_service = quat_mul(g_rot[j], quat_between((0.0, 1.0, 0.0), local_d))
        length_cm = max(min_length_cm, math.sqrt(sum(v * v for v in d)) if sk.parents[j] >= 0 else 10.0)
        head = tuple(g_pos[j][k] - origin[k] for k in range(3))
        bones.append(RestBone(name, sk.parents[j], blender_m_from_service_cm(head),
                              quat_mul(Q_BLENDER_FROM_SERVICE, frame_service), length_cm / CM_PER_M))
    return bones, origin


# ------------------------------------------------------------------------------------------- keying

@dataclasses.dataclass
class PoseKeys:
    """Keys for a rig, ready for `keyframe_points.foreach_set("co", ...)`: frame numbers and per-channel
    values. `root_location[c]` is channel c (x, y, z) of the root bone's pose location for every frame;
    `rotations[j][c]` is channel c (w, x, y, z) of bone j's pose quaternion for every frame."""
    frames: list
    root_location: list        # [3][F]
    rotations: list            # [31][4][F]

    @property
    def frame_count(self) -> int:
        return len(self.frames)


def _hemisphere_continuous(qs):
    """Flip quaternion signs in place so consecutive keys interpolate the short way."""
    for i in range(1, len(qs)):
        a, b = qs[i - 1], qs[i]
        if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0:
            qs[i] = (-b[0], -b[1], -b[2], -b[3])


def pose_keys_from_result(sk: SkeletonDef, result, bone_rest_rotations, root_rest_head_m,
                          object_rotation=IDENTITY, object_location_m=(0.0, 0.0, 0.0),
                          object_scale=1.0, first_frame=1):
    """Pose-bone keys reproducing a `CharacterResult` on a rig in the network's rest pose.

    `bone_rest_rotations`: [31] (w,x,y,z) rest orientation of each rig bone in armature space (Blender's
    `bone.matrix_local`, which the rig may orient any way); `root_rest_head_m`: the root bone's rest head
    in armature space; `object_*`: the armature object's world transform (uniform scale). Pose bones are
    assumed to inherit rotation from their parent (Blender's default).

    Armature space is the character's own frame, in which the rig stands in the network's rest pose
    (facing -Y, the service's +Z). The rotation delta from rest of joint j, in Blender axes, is
    `D_j = C G_j G0_j^-1 C^-1` (G: global rotations, C: service -> Blender axes), and bone j must end at
    armature-space orientation `O^-1 D_j R_j` (O: the object's rotation). With Blender's pose rule
    `pose_j = pose_p R_p^-1 R_j basis_j`, the object rotation cancels below the root and
    `basis_j = A_j L_j B_j` with per-bone constants `A_j = R_j^-1 [O^-1 for the root] C G0_p` and
    `B_j = G0_j^-1 C^-1 R_j` (L: local rotations, G0_p the parent's rest global rotation, identity for
    the root): two products per bone and frame.
    """
    F = int(result.frame_count)
    rot = result.joint_rotations
    pos = result.joint_positions_cm
    if len(rot) != F * N_JOINTS * 4 or len(pos) != F * N_JOINTS * 3:
        raise ValueError(f"result '{result.id}': expected {F} frames of {N_JOINTS} joints, got "
                         f"{len(rot) // (4 * N_JOINTS)} rotations and {len(pos) // (3 * N_JOINTS)} positions")
    g0_rot, _ = sk.rest_global()
    o_inv = quat_conj(object_rotation)
    a_const, b_const = [], []
    for j in range(N_JOINTS):
        p = sk.parents[j]
        r_inv = quat_conj(bone_rest_rotations[j])
        if p >= 0:
            a = quat_mul(r_inv, quat_mul(Q_BLENDER_FROM_SERVICE, g0_rot[p]))
        else:
            a = quat_mul(quat_mul(r_inv, o_inv), Q_BLENDER_FROM_SERVICE)
        a_const.append(a)
        b_const.append(quat_mul(quat_mul(quat_conj(g0_rot[j]), Q_SERVICE_FROM_BLENDER), bone_rest_rotations[j]))
    rotations = []
    for j in range(N_JOINTS):
        a, b = a_const[j], b_const[j]
        qs = [None] * F
        for f in range(F):
            o = 4 * (f * N_JOINTS + j)
            qs[f] = quat_mul(quat_mul(a, (rot[o], rot[o + 1], rot[o + 2], rot[o + 3])), b)
        _hemisphere_continuous(qs)
        rotations.append([[q[c] for q in qs] for c in range(4)])
    # root: armature-space head = O^-1 (world - t) / s; pose location = R_0^-1 (head - rest_head)
    r0_inv = quat_conj(bone_rest_rotations[0])
    inv_scale = 1.0 / object_scale
    loc = [[0.0] * F for _ in range(3)]
    for f in range(F):
        o = 3 * f * N_JOINTS
        w = blender_m_from_service_cm((pos[o], pos[o + 1], pos[o + 2]))
        arm = quat_rotate(o_inv, tuple((w[k] - object_location_m[k]) * inv_scale for k in range(3)))
        l = quat_rotate(r0_inv, tuple(arm[k] - root_rest_head_m[k] for k in range(3)))
        loc[0][f], loc[1][f], loc[2][f] = l
    return PoseKeys(list(range(first_frame, first_frame + F)), loc, rotations)


def interleave_keys(frames, values):
    """`[f0, v0, f1, v1, ...]` for `keyframe_points.foreach_set("co", ...)`."""
    out = [0.0] * (2 * len(frames))
    out[0::2] = frames
    out[1::2] = values
    return out


def joint_world_positions_blender(result, frame: int):
    """The service's world joint positions of one result frame, in Blender metres: [31] of (x,y,z)."""
    o = 3 * frame * N_JOINTS
    p = result.joint_positions_cm
    return [blender_m_from_service_cm((p[o + 3 * j], p[o + 3 * j + 1], p[o + 3 * j + 2]))
            for j in range(N_JOINTS)]


# ----------------------------------------------------------------------------------------- requests

GAIT_NAMES = ("STAND", "WALK", "JOG", "CROUCH", "JUMP")  # the contract's Gait values 1..5, in order
MODE_NAMES = ("CONSTANT", "LINEAR", "CUBIC")              # PhaseMode 1..3
# Fallback natural speeds (cm per 60 fps frame) for the frame-count estimate before the server was asked.
FALLBACK_SPEED_CM_PER_FRAME = {"WALK": 1.76, "JOG": 2.87, "CROUCH": 1.69, "JUMP": 2.81, "STAND": 0.0}  # gaits.py


@dataclasses.dataclass
class GaitMark:
    """A gait from a point along the path on, as an artist enters it: `start` in cm, or in percent of the
    path length when `percent` is true; `speed_scale` 0 means 1.0."""
    gait: str
    start: float = 0.0
    percent: bool = False
    speed_scale: float = 1.0
    stand_seconds: float = 0.0


def polyline_length(path_xz_cm) -> float:
    """Length in cm of a flat `[N*2]` polyline."""
    total = 0.0
    for i in range(2, len(path_xz_cm) - 1, 2):
        total += math.hypot(path_xz_cm[i] - path_xz_cm[i - 2], path_xz_cm[i + 1] - path_xz_cm[i - 1])
    return total


def gait_segments(marks, path_length_cm: float):
    """Gait marks -> sorted, non-overlapping `(gait, start_cm, end_cm, speed_scale, stand_seconds)`:
    each segment ends where the next mark starts (or at the path end); a STAND has zero length."""
    starts = []
    for m in marks:
        s = m.start * path_length_cm / 100.0 if m.percent else m.start
        starts.append((min(max(s, 0.0), path_length_cm), m))
    starts.sort(key=lambda t: t[0])
    out = []
    for i, (s, m) in enumerate(starts):
        end = starts[i + 1][0] if i + 1 < len(starts) else path_length_cm
        if m.gait == "STAND":
            end = s
        elif end <= s:
            continue
        out.append((m.gait, s, end, m.speed_scale or 1.0, m.stand_seconds))
    return out


def estimate_frame_count(path_length_cm, segments, output_fps, speeds_cm_per_frame=None,
                         settle_seconds=1.0):
    """Expected output frames for a path: each stretch at its gait's natural speed x speed scale (walking
    where no segment covers the path), standing time, and the settle time at the end."""
    speeds = dict(FALLBACK_SPEED_CM_PER_FRAME)
    speeds.update(speeds_cm_per_frame or {})
    frames60, covered = 0.0, 0.0
    for gait, s, e, scale, stand in segments:
        if gait == "STAND":
            frames60 += (stand or 2.0) * INTERNAL_FPS
            continue
        frames60 += (e - s) / max(1e-3, speeds[gait] * (scale or 1.0))
        covered += e - s
    frames60 += max(0.0, path_length_cm - covered) / speeds["WALK"]
    frames60 += settle_seconds * INTERNAL_FPS
    return int(round(frames60 * output_fps / INTERNAL_FPS))


def build_animate_request(pb2, path_xz_cm, marks=(), *, character_id="character", output_fps=60,
                          mode="CONSTANT", foot_ik=True, joint_positions_cm=None, scale=1.0,
                          terrain=None):
    """An `AnimateRequest` (of the `pb2` stubs module) for one character from plain lists.

    `path_xz_cm`: flat `[N*2]` world x,z in cm; `marks`: `GaitMark`s; `joint_positions_cm`: optional
    flat `[31*3]` initial pose in world cm; `terrain`: a `Terrain` message or None for flat ground.
    Raises ValueError with a message for the artist when the inputs cannot make a valid request."""
    if output_fps not in SUPPORTED_OUTPUT_FPS:
        raise ValueError(f"scene frame rate {output_fps:g} fps is not supported: set the scene to one of "
                         f"{', '.join(map(str, SUPPORTED_OUTPUT_FPS))} fps")
    if len(path_xz_cm) < 4 or polyline_length(path_xz_cm) <= 1.0:
        raise ValueError("the path curve is shorter than 1 cm on the ground: draw a longer curve")
    length = polyline_length(path_xz_cm)
    ch = pb2.CharacterRequest(id=character_id, path_xz_cm=path_xz_cm, scale=scale)
    if joint_positions_cm:
        ch.joint_positions_cm.extend(joint_positions_cm)
    for gait, s, e, speed, stand in gait_segments(marks, length):
        seg = ch.segments.add(gait=pb2.Gait.Value("GAIT_" + gait), start_cm=s, end_cm=e, speed_scale=speed)
        if stand:
            seg.stand_seconds = stand
    ch.options.mode = pb2.PhaseMode.Value("PHASE_MODE_" + mode)
    ch.options.output_fps = int(output_fps)
    ch.options.foot_ik = bool(foot_ik)
    req = pb2.AnimateRequest(characters=[ch])
    if terrain is not None:
        req.terrain.CopyFrom(terrain)
    return req


def mesh_terrain(pb2, vertices_cm, indices):
    """A `Terrain` message holding a triangle mesh (flat `[V*3]` service cm, flat `[T*3]` indices)."""
    return pb2.Terrain(mesh=pb2.TriangleMesh(vertices_cm=vertices_cm, indices=indices))


def terrain_content_hash(terrain) -> str:
    """`sha256:<hex>` of a serialized `Terrain`, to reuse an upload the server already holds."""
    return "sha256:" + hashlib.sha256(terrain.SerializeToString(deterministic=True)).hexdigest()


# -------------------------------------------------------------------------------------- demo mesh

VERTEX_FLOATS = 15  # position 3, normal 3, ambient occlusion 1, bone weights 4, bone indices 4


@dataclasses.dataclass
class CharacterMesh:
    """The PFNN demo character mesh in the rest pose, service space (cm): flat lists."""
    positions_cm: array            # [V*3]
    normals: array                 # [V*3]
    triangles: array               # [T*3] uint32
    weights: array                 # [V*4]
    joints: list                   # [V*4] int joint indices

    @property
    def vertex_count(self) -> int:
        return len(self.positions_cm) // 3


def find_character_mesh_dir(*candidates):
    """The first directory among `candidates` (and their `network/` subfolders) that holds
    `character_vertices.bin` and `character_triangles.bin`, or None."""
    for c in candidates:
        if not c:
            continue
        for d in (Path(c), Path(c) / "network", Path(c).parent):
            if (d / "character_vertices.bin").is_file() and (d / "character_triangles.bin").is_file():
                return d
    return None


def load_character_mesh(directory) -> CharacterMesh:
    """Read `character_vertices.bin` (V x 15 float32 little-endian: position, normal, AO, 4 weights,
    4 joint indices stored as floats -- the layout of the reference runtime's vertex attributes) and
    `character_triangles.bin` (uint32 indices) from `directory`."""
    d = Path(directory)
    raw = array("f")
    raw.frombytes((d / "character_vertices.bin").read_bytes())
    tris = array("I")
    tris.frombytes((d / "character_triangles.bin").read_bytes())
    if struct.pack("=I", 1) != struct.pack("<I", 1):
        raw.byteswap()
        tris.byteswap()
    if len(raw) % VERTEX_FLOATS or len(tris) % 3:
        raise ValueError(f"{d}: character files are not {VERTEX_FLOATS} floats per vertex / 3 indices per "
                         "triangle; point the add-on at the PFNN release's network folder")
    v = len(raw) // VERTEX_FLOATS
    pos, nrm = array("f", bytes(12 * v)), array("f", bytes(12 * v))
    wts, jnt = array("f", bytes(16 * v)), [0] * (4 * v)
    for k in range(3):
        pos[k::3] = raw[k::VERTEX_FLOATS]
        nrm[k::3] = raw[3 + k::VERTEX_FLOATS]
    for k in range(4):
        wts[k::4] = raw[7 + k::VERTEX_FLOATS]
        jnt[k::4] = [int(x) for x in raw[11 + k::VERTEX_FLOATS]]
    if max(tris) >= v:
        raise ValueError(f"{d}: triangle index {max(tris)} is past the {v} vertices")
    return CharacterMesh(pos, nrm, tris, wts, jnt)


def mesh_positions_blender(mesh: CharacterMesh, origin_cm=(0.0, 0.0, 0.0)):
    """The mesh's rest positions as flat Blender metres, relative to the service point `origin_cm`
    (the `origin_offset_cm` of `rest_bones_blender`, so mesh and armature line up)."""
    p = list(mesh.positions_cm)
    for k in range(3):
        if origin_cm[k]:
            p[k::3] = [x - origin_cm[k] for x in p[k::3]]
    return blender_m_from_service_cm_flat(p)


def skin_groups(mesh: CharacterMesh, min_weight: float = 1e-4):
    """Per joint, the `(vertex index, weight)` pairs of the skin: {joint: [(v, w), ...]}."""
    groups = {}
    for i in range(mesh.vertex_count):
        for k in range(4):
            w = mesh.weights[4 * i + k]
            if w > min_weight:
                groups.setdefault(mesh.joints[4 * i + k], []).append((i, w))
    return groups
