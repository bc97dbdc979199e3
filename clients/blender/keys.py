"""Writing keys on the armature (Blender calls). The generated motion is its own layer: a layered action
(Blender 4.4+/5.0: slots, layers, strips, channelbags) holding root location and every pose-bone quaternion,
filled with `keyframe_points.foreach_set`, played by an NLA track ("PFNN generated") under the artist's
active action. The active action blends in Combine mode, so keys the artist adds on top are offsets from the
generated motion (locations add, rotations multiply). A second run refills the generated action only; `bake`
merges both into one plain action for export."""

from __future__ import annotations

import bpy
import numpy as np

from .key_plan import PoseKeys

ACTION_TAG = "pfnn_locomotion"  # custom property marking actions this add-on owns (and may overwrite)
GENERATED_TRACK = "PFNN generated"  # the NLA track holding the generated action
_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def generated_track(armature_obj):
    ad = armature_obj.animation_data
    return None if ad is None else ad.nla_tracks.get(GENERATED_TRACK)


def pfnn_action(armature_obj):
    """The generated (PFNN) action of `armature_obj`: its NLA track's, or an older file's active one; or None."""
    track = generated_track(armature_obj)
    if track is not None and len(track.strips) and track.strips[0].action is not None:
        return track.strips[0].action
    ad = armature_obj.animation_data
    if ad is not None and ad.action is not None and ad.action.get(ACTION_TAG):
        return ad.action
    return None


def object_slot(action, armature_obj):
    return next((s for s in action.slots if s.target_id_type == "OBJECT"), None) or action.slots.new(
        id_type="OBJECT", name=armature_obj.name
    )


def _channelbag(action, slot):
    layer = action.layers[0] if action.layers else action.layers.new("PFNN")
    strip = layer.strips[0] if layer.strips else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def _empty_channelbag(action, slot):
    channelbag = _channelbag(action, slot)
    channelbag.fcurves.clear()
    for g in list(channelbag.groups):
        channelbag.groups.remove(g)
    return channelbag


def _generated_action(armature_obj):
    """The generated action to fill (ours from an earlier run, else a new one), its slot and channelbag (its
    curves are refilled, see `_curve`)."""
    ad = armature_obj.animation_data or armature_obj.animation_data_create()
    action = pfnn_action(armature_obj)
    if action is not None and ad.action is action:  # an older file keyed it as the active action
        ad.action = None
    if action is None:
        action = bpy.data.actions.new(f"{armature_obj.name} PFNN")
        action[ACTION_TAG] = 1
    slot = object_slot(action, armature_obj)
    return action, slot, _channelbag(action, slot)


def _play_in_nla(armature_obj, action, slot) -> None:
    """Put `action` alone on the generated track (made at the bottom when missing); the active action on
    top blends in Combine mode."""
    ad = armature_obj.animation_data
    track = generated_track(armature_obj)
    if track is None:
        track = ad.nla_tracks.new()
        track.name = GENERATED_TRACK
    for old in list(track.strips):
        track.strips.remove(old)
    strip = track.strips.new(action.name, int(action.frame_range[0]), action)
    strip.action_slot = slot
    strip.blend_type = "REPLACE"
    ad.action_blend_type = "COMBINE"


def interleave_keys(frames, values) -> np.ndarray:
    """`[f0, v0, f1, v1, ...]` (float32) of frames `[F]` and values `[F]`, for `keyframe_points.foreach_set("co",
    ...)`, which copies a float32 array as one buffer."""
    out = np.empty(2 * len(frames), np.float32)
    out[0::2] = frames
    out[1::2] = values
    return out


def _curve(channelbag, group_name: str, data_path: str, index: int):
    """The channel's fcurve: an earlier run's with its keys removed (refilling it costs a third of making
    it anew, which matters for live updates), else a new one in the group `group_name`."""
    fc = channelbag.fcurves.find(data_path, index=index)
    if fc is not None:
        fc.keyframe_points.clear()
        return fc
    fc = channelbag.fcurves.new(data_path, index=index)
    fc.group = channelbag.groups.get(group_name) or channelbag.groups.new(group_name)
    return fc


def _add_curve(channelbag, group_name, data_path, index, frames, values):
    fc = _curve(channelbag, group_name, data_path, index)
    points = fc.keyframe_points
    points.add(len(frames))
    points.foreach_set("co", interleave_keys(frames, values))
    points.foreach_set("interpolation", [_LINEAR] * len(frames))
    fc.update()
    return fc


def _fill(channelbag, names, keys: PoseKeys, locations: dict | None = None) -> None:
    """Root location and the quaternion of every bone of `names`; `locations`: {bone: [3][F]} for more.
    Curves of other channels (an earlier run's bones) are removed."""
    written = set()
    for j, name in enumerate(names):
        bone_path = f'pose.bones["{bpy.utils.escape_identifier(name)}"]'
        loc = keys.root_location if j == 0 else (locations or {}).get(name)
        channels = [(".location", c, loc[c]) for c in range(3)] if loc is not None else []
        channels += [(".rotation_quaternion", c, keys.rotations[j][c]) for c in range(4)]
        for prop, c, values in channels:
            _add_curve(channelbag, name, bone_path + prop, c, keys.frames, values)
            written.add((bone_path + prop, c))
    for fc in [fc for fc in channelbag.fcurves if (fc.data_path, fc.array_index) not in written]:
        channelbag.fcurves.remove(fc)


def apply_keys(armature_obj, names, keys: PoseKeys):
    """Key `keys` on `armature_obj`'s generated layer: root bone location (3 curves) and the quaternion of
    every bone in `names` (4 curves each), one key per frame. Returns the generated action."""
    action, slot, channelbag = _generated_action(armature_obj)
    for pb in armature_obj.pose.bones:
        if pb.name in names and pb.rotation_mode != "QUATERNION":
            pb.rotation_mode = "QUATERNION"
    _fill(channelbag, names, keys)
    _play_in_nla(armature_obj, action, slot)
    return action


def bake(scene, armature_obj, first: int, last: int):
    """Merge the generated layer and the artist's keys on top into one plain action (every pose bone's
    location and quaternion per frame, as evaluated), made the active action; the generated track goes, the
    artist's action is kept in the file (fake user). Returns the baked action."""
    bones = [pb for pb in armature_obj.pose.bones if pb.rotation_mode == "QUATERNION"]
    frames = list(range(first, last + 1))
    loc = {pb.name: [[0.0] * len(frames) for _ in range(3)] for pb in bones}
    rot = [[[0.0] * len(frames) for _ in range(4)] for _ in bones]
    keep = scene.frame_current
    for f_i, f in enumerate(frames):
        scene.frame_set(f)
        for b_i, pb in enumerate(bones):
            for c in range(3):
                loc[pb.name][c][f_i] = pb.location[c]
            for c in range(4):
                rot[b_i][c][f_i] = pb.rotation_quaternion[c]
    scene.frame_set(keep)
    ad = armature_obj.animation_data
    if ad.action is not None:
        ad.action.use_fake_user = True
    track = generated_track(armature_obj)
    if track is not None:
        ad.nla_tracks.remove(track)
    baked = bpy.data.actions.new(f"{armature_obj.name} baked")
    ad.action = baked
    ad.action_slot = object_slot(baked, armature_obj)
    ad.action_blend_type = "REPLACE"
    names = [pb.name for pb in bones]
    _fill(_empty_channelbag(baked, ad.action_slot), names, PoseKeys(frames, loc[names[0]], rot), loc)
    return baked
