"""The post-processing's compiled kernels (engine/finish_kernels.py, engine/ik_kernels.py) against the numpy maths
they replace (still in skeleton.py and ik.py), on random poses and contacts: the same numbers up to the last bits
(or exactly, for the foot lock offsets), and each frame's from its own frame alone."""

from __future__ import annotations

import numpy as np

from pfnn_locomotion.engine import finish_kernels as fk
from pfnn_locomotion.engine import ik, ik_kernels, quat
from pfnn_locomotion.engine import skeleton as S

SK = S.default_skeleton()


def _rotations(rng, n: int) -> np.ndarray:
    return quat.normalize(rng.standard_normal((n, S.N_JOINTS, 4)))


def test_fk_matches_numpy_and_rows_are_independent():
    rng = np.random.default_rng(1)
    local, root = _rotations(rng, 40), rng.standard_normal((40, 3)) * 50
    cmajor = np.ascontiguousarray(np.moveaxis(local, (-1, -2), (0, 1)))
    want_rot, want_pos = S.forward_kinematics_cmajor(SK, root.T, cmajor)  # numpy
    got_rot, got_pos = S.forward_kinematics(SK, root, local)
    np.testing.assert_allclose(got_rot, np.moveaxis(want_rot, (0, 1), (-1, -2)), atol=1e-12)
    np.testing.assert_allclose(got_pos, np.moveaxis(want_pos, (0, 1), (-1, -2)), atol=1e-9)
    legs_rot, legs_pos = S.forward_kinematics(SK, root[5:9], local[5:9], upto=S.LEG_JOINTS_END)
    assert np.array_equal(legs_pos[:, : S.LEG_JOINTS_END], got_pos[5:9, : S.LEG_JOINTS_END])
    assert np.array_equal(legs_rot[:, : S.LEG_JOINTS_END], got_rot[5:9, : S.LEG_JOINTS_END])


def _fit_numpy(rot, j_xz, j_y, yaw):
    """finish.py's numpy fitting before the kernel: expmap, turned targets, fit, local, the root's yaw back."""
    v = np.ascontiguousarray(rot.reshape(-1, 31, 3).T, np.float64)
    g = quat.from_network_expmap_cmajor(v)
    xz = j_xz * np.exp(1j * yaw)[:, None]
    target = np.stack([xz.real.T, j_y.T, xz.imag.T])
    local = S.global_to_local_cmajor(SK, S.fit_rotations_cmajor(SK, g, target))
    quat.yaw_mul_cmajor(yaw, local[:, 0], out=local[:, 0])
    return local


def test_fit_local_matches_numpy():
    rng = np.random.default_rng(2)
    n = 60
    _, pos = S.forward_kinematics(SK, np.zeros((n, 3)), _rotations(rng, n))
    pos = pos + rng.standard_normal(pos.shape)  # the network's joints disagree with its rotations by a few cm
    rot = (rng.standard_normal((n, 93)) * 0.8).astype(np.float32)
    rot[::7, :6] = 0.001  # the small-angle branch
    yaw = rng.uniform(-3, 3, n)
    j_xz = (pos[..., 0] + 1j * pos[..., 2]) * np.exp(-1j * yaw)[:, None]
    want = _fit_numpy(rot, j_xz, pos[..., 1], yaw)
    got = np.empty((n, 31, 4)).T
    kid_start, kids = fk.children_table(SK)
    fk.fit_local(rot, j_xz, pos[..., 1], yaw, SK.parents, SK.rest_translation_cm, kid_start, kids, got.T)
    np.testing.assert_allclose(got, want, atol=1e-12)
    one = np.empty((1, 31, 4)).T
    fk.fit_local(
        rot[9:10], j_xz[9:10], pos[9:10, :, 1], yaw[9:10], SK.parents, SK.rest_translation_cm, kid_start, kids, one.T
    )
    assert np.array_equal(one[..., 0], got[..., 9])


def test_fk_out_positions_and_continuous_rotations():
    rng = np.random.default_rng(3)
    n = 30
    local = _rotations(rng, n)
    local[1::2] *= -1  # every other frame flipped: the output must undo it, within each animation
    first = np.zeros(n, bool)
    first[[0, 12]] = True
    scale, hips = rng.uniform(0.8, 1.2, n), rng.standard_normal((n, 3)) * 100
    joints, rotations = np.empty((n, 31, 3), np.float32), np.empty((n, 31, 4), np.float32)
    fk.fk_out(local, first, SK.parents, SK.rest_translation_cm, scale, hips, joints, rotations)
    _, pos = S.forward_kinematics(SK, np.zeros((n, 3)), local)
    np.testing.assert_allclose(joints, pos * scale[:, None, None] + hips[:, None], atol=1e-3)
    want = quat.make_continuous_cmajor(np.ascontiguousarray(np.moveaxis(local, (-1, -2), (0, 1))), [0, 12])
    np.testing.assert_array_equal(rotations, np.moveaxis(want, (0, 1), (-1, -2)).astype(np.float32))
    assert rotations[12, 0] @ local[12, 0] > 0  # an animation's first frame keeps its sign


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _angle(u, v):
    return np.arccos(np.clip(np.sum(_unit(u) * _unit(v), -1), -1.0, 1.0))


def _two_joint_numpy(a, b, c, t, a_gr, b_gr, a_lr, b_lr, eps=0.01):
    """ik.two_joint as it was in numpy (Holden's two-joint IK)."""
    lab, lcb = np.linalg.norm(b - a, axis=-1), np.linalg.norm(b - c, axis=-1)
    lat = np.clip(np.linalg.norm(t - a, axis=-1), eps, lab + lcb - eps)
    ac_ab_0, ba_bc_0, ac_at_0 = _angle(c - a, b - a), _angle(a - b, c - b), _angle(c - a, t - a)
    ac_ab_1 = np.arccos(np.clip((lcb * lcb - lab * lab - lat * lat) / (-2 * lab * lat), -1, 1))
    ba_bc_1 = np.arccos(np.clip((lat * lat - lab * lab - lcb * lcb) / (-2 * lab * lcb), -1, 1))
    axis0 = _unit(np.cross(c - a, b - a))
    axis1 = np.cross(c - a, t - a)
    n1 = np.linalg.norm(axis1, axis=-1, keepdims=True)
    axis1 = np.where(n1 > 1e-9, axis1 / np.maximum(n1, 1e-12), axis0)
    r0 = quat.from_axis_angle(quat.rotate(quat.conj(a_gr), axis0), ac_ab_1 - ac_ab_0)
    r1 = quat.from_axis_angle(quat.rotate(quat.conj(b_gr), axis0), ba_bc_1 - ba_bc_0)
    r2 = quat.from_axis_angle(quat.rotate(quat.conj(a_gr), axis1), ac_at_0)
    return quat.normalize(quat.mul(quat.mul(a_lr, r0), r2)), quat.normalize(quat.mul(b_lr, r1))


def test_two_joint_matches_numpy_and_reaches_targets_in_the_leg_plane():
    rng = np.random.default_rng(4)
    n = 50
    local = quat.normalize(_rotations(rng, n) * 0.2 + np.array([1.0, 0, 0, 0]))
    g_rot, g_pos = S.forward_kinematics(SK, rng.standard_normal((n, 3)), local, upto=S.LEG_JOINTS_END)
    hip, knee, heel = S.HIP_L, S.KNEE_L, S.HEEL_L
    a, b, c = g_pos[:, hip], g_pos[:, knee], g_pos[:, heel]
    target = a + (c - a) * rng.uniform(0.7, 1.0, (n, 1)) + (b - a) * rng.uniform(-0.2, 0.2, (n, 1))  # in the plane
    args = (a, b, c, target, g_rot[:, hip], g_rot[:, knee], local[:, hip], local[:, knee])
    got = ik.two_joint(*args)
    for g, w in zip(got, _two_joint_numpy(*args)):
        np.testing.assert_allclose(g, w, atol=1e-12)
    local[:, hip], local[:, knee] = got
    _, solved = S.forward_kinematics(SK, g_pos[:, 0], local, upto=S.LEG_JOINTS_END)
    reach = np.linalg.norm(b - a, axis=-1) + np.linalg.norm(c - b, axis=-1)
    inside = np.linalg.norm(target - a, axis=-1) < 0.98 * reach
    assert inside.sum() > n // 2
    assert np.abs(solved[inside, heel] - target[inside]).max() < 1e-6


def test_leg_offsets_equal_the_vectorised_numpy():
    rng = np.random.default_rng(5)
    for trial in range(200):
        n = int(rng.integers(1, 150))
        heel, toe = rng.standard_normal((n, 3)) * 10, rng.standard_normal((n, 3)) * 10
        p = rng.uniform(0.3, 0.9)
        if trial % 2:  # contact runs, as a walk has
            hc = np.repeat(rng.random(n // 5 + 1) < p, 5)[:n]
            tc = np.repeat(rng.random(n // 7 + 1) < p, 7)[:n]
        else:
            hc, tc = rng.random(n) < p, rng.random(n) < p
        first = np.zeros(n, bool)
        first[0] = True
        first[rng.integers(0, n, size=int(rng.integers(0, 4)))] = True  # several animations back to back
        got = np.empty((n, 3))
        ik_kernels.leg_offsets(heel, toe, hc, tc, first, ik.FADE_FRAMES, got)
        assert np.array_equal(got, ik._leg_offsets(heel, toe, hc, tc, first))


def test_path_deviation_matches_brute_force():
    rng = np.random.default_rng(6)
    root, path = rng.standard_normal((80, 2)) * 100, np.cumsum(rng.standard_normal((12, 2)) * 50, 0)
    a, ab = path[:-1], np.diff(path, axis=0)
    t = np.clip(np.einsum("fsk,sk->fs", root[:, None] - a, ab) / np.sum(ab * ab, -1), 0, 1)
    dist = np.linalg.norm(root[:, None] - (a + t[..., None] * ab), axis=-1).min(1)
    got = np.empty(80)
    fk.path_distances(root, path, got)
    np.testing.assert_allclose(got, dist, rtol=1e-12)


def test_sincos_within_1e13_of_libm():
    x = np.linspace(0.0, 4.0, 4001)  # past 3.2 it is libm's own
    got = np.array([fk._sincos(v) for v in x])
    assert np.abs(got - np.stack([np.sin(x), np.cos(x)], -1)).max() < 2e-13


def test_finish_buffers_reuse_memory_and_never_change_a_result(monkeypatch):
    from pfnn_locomotion.engine import finish_buffers as fb

    monkeypatch.setattr(fb, "_POOL", {})
    a = fb.take("t", 100, (31, 4))
    assert a.shape == (100, 31, 4)
    fb.give("t", a)
    b = fb.take("t", 60, (31, 4))  # shorter: the same memory, its first frames
    assert b.shape == (60, 31, 4) and np.shares_memory(a, b)
    c = fb.take("t", 60, (31, 4))  # taken already: a fresh one
    assert not np.shares_memory(b, c)
    d = fb.take("t", 60, (31, 4))
    fb.give("t", b)
    fb.give("t", c)  # two threads' blocks: both kept
    fb.give("t", d)  # a third: not kept (no larger than those)
    fb.give("t", fb.take("t", fb.MAX_FRAMES + 1, (31, 3), 1), 1)  # too long to keep: the pool keeps the old ones
    got = [fb.take("t", 10, (31, 4)) for _ in range(3)]
    assert np.shares_memory(got[0], a) and np.shares_memory(got[1], c)
    assert not any(np.shares_memory(got[2], x) for x in (a, c, d))
    # foot IK over two animations, with an empty pool and with pooled (dirty) memory: the same bytes
    rng = np.random.default_rng(4)
    n = 120
    local = _rotations(rng, n)
    hips = rng.standard_normal((n, 3)) * 5 + [0.0, 90.0, 0.0]
    contacts = (rng.random((n, 4)) > 0.5).astype(np.float64)
    heights = lambda xz: 2.0 * np.sin(xz[..., 0] / 50.0)  # noqa: E731
    runs = []
    for _ in range(3):
        got_local, got_hips = ik.solve(SK, hips, local, contacts, heights, [(0, 70), (70, n)], hips[:, 1] - 90.0)
        runs.append((got_local.tobytes(), got_hips.tobytes()))
        for kept in fb._POOL.values():
            for buf in kept:
                buf[...] = np.nan  # whatever a pooled array held before is never read
    assert runs[0] == runs[1] == runs[2]


def test_spread_animations_equal_scipy_per_animation_bit_for_bit():
    """One compiled pass over every animation gives each animation's scipy filters exactly (lengths 1..300,
    contacts, lifts, the hip drop's one column), nothing crossing an animation's bounds."""
    rng = np.random.default_rng(5)
    for trial in range(60):
        lens = rng.integers(1, 300, size=int(rng.integers(1, 7)))
        ends = np.cumsum(lens)
        bounds = list(zip((ends - lens).tolist(), ends.tolist()))
        cols, half = int(rng.integers(1, 3)), int(rng.choice([3, 5]))
        v = rng.random((int(ends[-1]), cols))
        v = v > 0.6 if trial % 2 else np.maximum(rng.normal(size=v.shape), 0.0) * 4
        got = ik.spread_animations(v, bounds, half)
        want = np.concatenate([ik._spread(v[a:b], half) for a, b in bounds])
        assert got.dtype == np.float64 and np.array_equal(got.view(np.int64), want.view(np.int64))


def test_ik_rotate_equals_quat_rotate_bit_for_bit():
    rng = np.random.default_rng(8)
    q = quat.normalize(rng.standard_normal((500, 2, 4)))
    for v in (rng.standard_normal((500, 2, 3)) * 30, np.array([[1.0, -2.0, 14.0], [0.5, 0.0, 13.0]])):
        got, want = ik._rotate(q, v), quat.rotate(q, v)
        assert got.shape == want.shape and np.array_equal(got.view(np.int64), want.view(np.int64))


def test_ground_pitch_equals_the_numpy_steps_bit_for_bit():
    """ik_kernels.ground_pitch: ik._planted_heights, the rise, ik.pitch_to_ground and quat.rotate as one pass."""
    rng = np.random.default_rng(9)
    N = 400
    heel_y = rng.uniform(5, 12, (N, 2))
    v = np.stack([rng.normal(0, 3, (N, 2)), rng.normal(-4, 3, (N, 2)), rng.uniform(10, 16, (N, 2))], -1)
    gh, gt, ref = rng.normal(0, 8, (N, 2)), rng.normal(0, 8, (N, 2)), rng.normal(0, 5, N)
    planted = np.clip(rng.uniform(-0.5, 1.5, (N, 2)), 0, 1)
    heel_up, toe_up = ik._planted_heights(heel_y, heel_y + v[..., 1], gh, gt, ref[:, None])
    want_pitch = ik.pitch_to_ground(v, gt + toe_up - gh - heel_up - v[..., 1], planted)
    want_v = quat.rotate(want_pitch, v)
    pitch, v_p = np.empty((N, 2, 4)), np.empty((N, 2, 3))
    ik_kernels.ground_pitch(
        heel_y, v, gh, gt, ref, planted, ik.NETWORK_TERRAIN_GAIN, ik.MAX_PITCH_RAD, ik.MAX_PITCH_SINE, pitch, v_p
    )
    assert np.array_equal(pitch.view(np.int64), want_pitch.view(np.int64))
    assert np.array_equal(v_p.view(np.int64), want_v.view(np.int64))


def test_plant_lift_equals_the_numpy_steps():
    """ik_kernels.plant_lift: ik.solve's planted vertical move of the targets and the clearance lift, one pass."""
    rng = np.random.default_rng(10)
    N = 400
    heel_y, gh, gt, ref = (
        rng.uniform(4, 12, (N, 2)),
        rng.normal(0, 8, (N, 2)),
        rng.normal(0, 8, (N, 2)),
        rng.normal(0, 5, N),
    )
    v = rng.normal(0, 4, (N, 2, 3))
    th, tt = rng.normal(0, 10, (N, 2, 3)), rng.normal(0, 10, (N, 2, 3))
    planted = np.clip(rng.uniform(-0.5, 1.5, (N, 2)), 0, 1)
    heel_up, toe_up = ik._planted_heights(heel_y, heel_y + v[..., 1], gh, gt, ref[:, None])
    want_h, want_t = th.copy(), tt.copy()
    delta = planted * np.minimum(gh + heel_up - want_h[..., 1], gt + toe_up - want_t[..., 1])
    want_h[..., 1] += delta
    want_t[..., 1] += delta
    want_lift = np.maximum(
        np.maximum(gh + ik.HEEL_CLEARANCE_CM - want_h[..., 1], gt + ik.TOE_CLEARANCE_CM - want_t[..., 1]), 0.0
    )
    lift = np.empty((N, 2))
    ik_kernels.plant_lift(
        heel_y,
        v,
        th,
        tt,
        gh,
        gt,
        ref,
        planted,
        ik.NETWORK_TERRAIN_GAIN,
        ik.HEEL_CLEARANCE_CM,
        ik.TOE_CLEARANCE_CM,
        lift,
    )
    assert np.array_equal(th, want_h) and np.array_equal(tt, want_t) and np.array_equal(lift, want_lift)
