"""Joint maps from the network's 31 joints to the bone names of common humanoid rigs (plain data).

A preset is a table `{network joint: bare bone name}` and the prefix its rigs usually put before every
name (Mixamo's `mixamorig:` namespace, Rigify's `DEF-` deform layer). Detection also tries the prefix
found in front of the preset's hips bone, so `mixamorig1:Hips`, `Character1_Hips` or `pfnn_Hips` resolve
too. Joints a table leaves out stay unmapped (their rig bones, if any, keep their rest pose); the network
joints a rig must have are `REQUIRED_JOINTS`.

Where a rig has more spine bones than the network (HumanIK's Spine..Spine2, Rigify's spine.001..003,
Unreal's spine_01..03), the map picks the bones that play the network joints' parts: the network's
`Spine1` carries the shoulders and the neck, `Spine` the chest, `LowerBack` the segment above the pelvis;
bones in between follow their parents in their rest pose.
"""

from __future__ import annotations

# Hips, both legs down to the ankle, the spine chain to the head, both arms to the hand.
REQUIRED_JOINTS = (
    "Hips",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "Spine",
    "Spine1",
    "Head",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightArm",
    "RightForeArm",
    "RightHand",
)

# The legs and arms the client core works with: (upper, lower, end) per side.
LEG_CHAINS = (("LeftUpLeg", "LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg", "RightFoot"))


def _sides(left: dict) -> dict:
    """A left-side table and its mirror: `Left*` joints and `*.L` / `*_l` / `Left*` bone names."""
    out = dict(left)
    for joint, bone in left.items():
        if not joint.startswith("Left"):
            continue
        if bone.endswith(".L"):
            mirrored = bone[:-2] + ".R"
        elif bone.endswith("_l"):
            mirrored = bone[:-2] + "_r"
        else:
            mirrored = bone.replace("Left", "Right", 1)
        out["Right" + joint[4:]] = mirrored
    return out


# Maya HumanIK names; Mixamo uses the same under its `mixamorig:` namespace.
HUMANIK = _sides(
    {
        "Hips": "Hips",
        "LowerBack": "Spine",
        "Spine": "Spine1",
        "Spine1": "Spine2",
        "Neck": "Neck",
        "Head": "Head",
        "LeftUpLeg": "LeftUpLeg",
        "LeftLeg": "LeftLeg",
        "LeftFoot": "LeftFoot",
        "LeftToeBase": "LeftToeBase",
        "LeftShoulder": "LeftShoulder",
        "LeftArm": "LeftArm",
        "LeftForeArm": "LeftForeArm",
        "LeftHand": "LeftHand",
    }
)

# Blender Rigify's human metarig; the generated rig's deform bones carry the same names after `DEF-`.
RIGIFY = _sides(
    {
        "Hips": "spine",
        "Spine": "spine.001",
        "Spine1": "spine.003",
        "Neck": "spine.004",
        "Neck1": "spine.005",
        "Head": "spine.006",
        "LeftUpLeg": "thigh.L",
        "LeftLeg": "shin.L",
        "LeftFoot": "foot.L",
        "LeftToeBase": "toe.L",
        "LeftShoulder": "shoulder.L",
        "LeftArm": "upper_arm.L",
        "LeftForeArm": "forearm.L",
        "LeftHand": "hand.L",
    }
)

# The Unreal Engine mannequin (UE4 names; UE5's spine_04/05 and neck_02 follow their parents).
UNREAL = _sides(
    {
        "Hips": "pelvis",
        "LowerBack": "spine_01",
        "Spine": "spine_02",
        "Spine1": "spine_03",
        "Neck": "neck_01",
        "Head": "head",
        "LeftUpLeg": "thigh_l",
        "LeftLeg": "calf_l",
        "LeftFoot": "foot_l",
        "LeftToeBase": "ball_l",
        "LeftShoulder": "clavicle_l",
        "LeftArm": "upperarm_l",
        "LeftForeArm": "lowerarm_l",
        "LeftHand": "hand_l",
    }
)

# name -> (table, usual prefix). "pfnn" is the network's own skeleton: every joint onto the bone of its name.
PRESETS = {
    "pfnn": (None, ""),
    "mixamo": (HUMANIK, "mixamorig:"),
    "humanik": (HUMANIK, ""),
    "rigify": (RIGIFY, "DEF-"),
    "rigify_metarig": (RIGIFY, ""),
    "unreal": (UNREAL, ""),
}

PRESET_LABELS = {
    "pfnn": "PFNN skeleton (31 joints)",
    "mixamo": "Mixamo (mixamorig:*)",
    "humanik": "Maya HumanIK",
    "rigify": "Rigify deform bones (DEF-*)",
    "rigify_metarig": "Rigify metarig",
    "unreal": "Unreal mannequin",
}
