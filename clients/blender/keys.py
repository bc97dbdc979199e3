"""Writing keys on the armature (Blender calls): one layered action (Blender 4.4+/5.0: slots, layers, strips,
channelbags) holding root location and every pose-bone quaternion, filled with
`keyframe_points.foreach_set`. A second run refills the same action, so results never stack."""

from __future__ import annotations

import bpy

from .key_plan import PoseKeys

ACTION_TAG = "pfnn_locomotion"  # custom property marking actions this add-on owns (and may overwrite)
_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def pfnn_action(armature_obj):
    """The PFNN action assigned to `armature_obj`, or None."""
    ad = armature_obj.animation_data
    if ad is not None and ad.action is not None and ad.action.get(ACTION_TAG):
        return ad.action
    return None


def _prepare_action(armature_obj):
    """The action to fill and its channelbag for the object, emptied; reuses our previous action."""
    ad = armature_obj.animation_data or armature_obj.animation_data_create()
    action = pfnn_action(armature_obj)
    if action is None:
        if ad.action is not None:  # an artist's own action: keep it in the file, don't overwrite it
            ad.action.use_fake_user = True
        action = bpy.data.actions.new(f"{armature_obj.name} PFNN")
        action[ACTION_TAG] = 1
    slot = ad.action_slot if ad.action is action and ad.action_slot is not None else None
    if slot is None:
        slot = next((s for s in action.slots if s.target_id_type == "OBJECT"), None) or action.slots.new(
            id_type="OBJECT", name=armature_obj.name
        )
    layer = action.layers[0] if action.layers else action.layers.new("PFNN")
    strip = layer.strips[0] if layer.strips else layer.strips.new(type="KEYFRAME")
    channelbag = strip.channelbag(slot, ensure=True)
    channelbag.fcurves.clear()
    for g in list(channelbag.groups):
        channelbag.groups.remove(g)
    if ad.action is not action:
        ad.action = action
    ad.action_slot = slot
    return action, channelbag


def interleave_keys(frames, values) -> list:
    """`[f0, v0, f1, v1, ...]` of frames `[F]` and values `[F]`, for `keyframe_points.foreach_set("co", ...)`."""
    out = [0.0] * (2 * len(frames))
    out[0::2] = frames
    out[1::2] = values
    return out


def _add_curve(channelbag, group, data_path, index, frames, values):
    fc = channelbag.fcurves.new(data_path, index=index)
    fc.group = group
    points = fc.keyframe_points
    points.add(len(frames))
    points.foreach_set("co", interleave_keys(frames, values))
    points.foreach_set("interpolation", [_LINEAR] * len(frames))
    fc.update()
    return fc


def apply_keys(armature_obj, names, keys: PoseKeys):
    """Key `keys` on `armature_obj`: root bone location (3 curves) and the quaternion of every bone in
    `names` (4 curves each), one key per frame. Returns the action."""
    action, channelbag = _prepare_action(armature_obj)
    for pb in armature_obj.pose.bones:
        if pb.name in names:
            pb.rotation_mode = "QUATERNION"
    for j, name in enumerate(names):
        group = channelbag.groups.new(name)
        bone_path = f'pose.bones["{bpy.utils.escape_identifier(name)}"]'
        if j == 0:
            for c in range(3):
                _add_curve(channelbag, group, bone_path + ".location", c, keys.frames, keys.root_location[c])
        for c in range(4):
            _add_curve(channelbag, group, bone_path + ".rotation_quaternion", c, keys.frames, keys.rotations[j][c])
    return action
