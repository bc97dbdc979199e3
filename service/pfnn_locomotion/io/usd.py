"""USD export (`.usda` text, `.usdc` / `.usd` crate) of the skeleton and its animation as UsdSkel, with the
`usd-core` package (`pxr`).

The stage states its units: `metersPerUnit = 0.01` (the service's centimetres), `upAxis = Y`, and
`timeCodesPerSecond = framesPerSecond =` the output frame rate, so time code k is frame k. Each character is
a `SkelRoot` `/World/<id>` with a `Skeleton` (joint paths `Hips/LHipJoint/...`, world bind transforms and
local rest transforms of the bind pose: rest rotations at the character's offsets) and a `SkelAnimation`
(per time sample: the hips' translation and every joint's offset, every joint's local rotation). A motion
with a separate root channel animates the SkelRoot's `xformOp:translate` with it.
"""

from __future__ import annotations

import numpy as np
from pxr import Gf, Tf, Usd, UsdGeom, UsdSkel, Vt

from ..engine.skeleton import default_skeleton
from .motion import Motion, matrices

USD_SUFFIXES = (".usd", ".usda", ".usdc")


def joint_paths() -> list[str]:
    """The skeleton's joints as UsdSkel joint paths (`Hips`, `Hips/LHipJoint`, ...), in joint order."""
    sk = default_skeleton()
    paths: list[str] = []
    for j, name in enumerate(sk.names):
        p = int(sk.parents[j])
        paths.append(name if p < 0 else f"{paths[p]}/{name}")
    return paths


def _usd_matrices(rot: np.ndarray, pos: np.ndarray) -> Vt.Matrix4dArray:
    # USD multiplies row vectors: its matrix is the transpose of ours (translation in the last row).
    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(np.swapaxes(matrices(rot, pos), -1, -2)))


def write_usd(path, motions: list[Motion]) -> None:
    """Write `motions` to a new stage at `path` (format by suffix: `.usda` text, `.usdc`/`.usd` binary).
    Time codes are frames of the first motion's fps; a motion at another rate is keyed at its own times."""
    sk = default_skeleton()
    fps = motions[0].fps
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max((m.frame_count - 1) * fps / m.fps for m in motions))
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    joints = joint_paths()
    seen: set[str] = set()
    for m in motions:
        name = Tf.MakeValidIdentifier(m.id)
        while name in seen:
            name += "_"
        seen.add(name)
        root = UsdSkel.Root.Define(stage, f"/World/{name}")
        root.GetPrim().SetCustomDataByKey("pfnn:id", m.id)
        root.GetPrim().SetCustomDataByKey("pfnn:fps", m.fps)
        skel = UsdSkel.Skeleton.Define(stage, f"/World/{name}/Skeleton")
        anim = UsdSkel.Animation.Define(stage, f"/World/{name}/Skeleton/Motion")
        bind_rot, bind_pos = m.bind_global(sk)
        rest_t = m.offsets_cm.copy()
        skel.CreateJointsAttr(joints)
        skel.CreateJointNamesAttr(list(sk.names))
        skel.CreateBindTransformsAttr(_usd_matrices(bind_rot, bind_pos))
        skel.CreateRestTransformsAttr(_usd_matrices(sk.rest_rotation, rest_t))
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
        anim.CreateJointsAttr(joints)
        anim.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(np.ones((len(joints), 3), np.float16)))
        t_attr, r_attr = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr()
        trans = np.broadcast_to(m.offsets_cm.astype(np.float32), (m.frame_count, len(joints), 3)).copy()
        trans[:, 0] = m.hips_cm
        rots = m.local_rot.astype(np.float32)  # Gf.Quatf's numpy layout is (i, j, k, real)
        rots = np.concatenate([rots[..., 1:], rots[..., :1]], -1)
        step = fps / m.fps
        translate = None
        if m.root_cm is not None:
            translate = UsdGeom.Xformable(root.GetPrim()).AddTranslateOp()
        for k in range(m.frame_count):
            time = Usd.TimeCode(k * step)
            t_attr.Set(Vt.Vec3fArray.FromNumpy(trans[k]), time)
            r_attr.Set(Vt.QuatfArray.FromNumpy(np.ascontiguousarray(rots[k])), time)
            if translate is not None and m.root_cm is not None:
                translate.Set(Gf.Vec3d(*m.root_cm[k].tolist()), time)
    stage.GetRootLayer().Save()


def read_usd_joints(path) -> dict[str, np.ndarray]:
    """Open a stage (any UsdSkel, through `pxr` only) and evaluate each skeleton's joint world positions at
    every time code from the start to the end: {character id (or prim name): `[T,J,3]` cm}."""
    stage = Usd.Stage.Open(str(path))
    to_cm = UsdGeom.GetStageMetersPerUnit(stage) * 100.0
    cache = UsdSkel.Cache()
    start, end = int(stage.GetStartTimeCode()), int(stage.GetEndTimeCode())
    out = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Skeleton):
            continue
        query = cache.GetSkelQuery(UsdSkel.Skeleton(prim))
        parent = prim.GetParent()
        key = parent.GetCustomDataByKey("pfnn:id") or parent.GetName()
        frames = []
        for t in range(start, end + 1):
            xf = UsdGeom.XformCache(Usd.TimeCode(t))
            world = np.array(query.ComputeJointWorldTransforms(xf, False))
            frames.append(world[:, 3, :3] * to_cm)
        out[str(key)] = np.stack(frames)
    return out


def is_usd(path) -> bool:
    """Whether `path` names a USD file by its suffix."""
    return str(path).lower().endswith(USD_SUFFIXES)
