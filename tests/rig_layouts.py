"""Humanoid test rigs from public naming schemes, as plain bone lists (no DCC): the Blender and Maya
retargeting tests build their armatures / joints from these, with rest poses and proportions that differ
from the network's."""

from __future__ import annotations

import math


def humanoid(
    names: dict,
    k: float,
    arm_down_deg: float,
    thigh: float,
    shin: float,
    elbow_deg: float = 0.0,
    twist_segments: bool = False,
    extras=(),
):
    """Bones `(name, parent, head, tail)` in a Z-up, -Y-facing armature space (metres) for a humanoid of size
    `k` (1 ~ the network), thigh/shin lengths in metres, arms `arm_down_deg` below horizontal."""
    ankle_z = 0.08 * k
    knee_z = ankle_z + shin
    hip_z = knee_z + thigh
    pelvis_z = hip_z + 0.07 * k
    out = []

    def bone(role, parent_role, head, tail):
        out.append((names[role], names[parent_role] if parent_role else None, head, tail))

    spine = [
        pelvis_z,
        pelvis_z + 0.10 * k,
        pelvis_z + 0.22 * k,
        pelvis_z + 0.34 * k,
        pelvis_z + 0.47 * k,
        pelvis_z + 0.53 * k,
        pelvis_z + 0.60 * k,
        pelvis_z + 0.80 * k,
    ]
    roles = ["hips", "spine0", "spine1", "spine2", "neck", "neck1", "head"]
    present = [i for i, role in enumerate(roles) if role in names]
    for n, i in enumerate(present):
        tail = spine[present[n + 1]] if n + 1 < len(present) else spine[-1]
        bone(roles[i], roles[present[n - 1]] if n else None, (0, 0, spine[i]), (0, 0, tail))
    a = math.radians(arm_down_deg)
    e = math.radians(elbow_deg)
    for side, x in (("L", 1.0), ("R", -1.0)):
        w = 0.09 * k
        thigh_mid = (x * w, -0.01 * k, hip_z - 0.5 * thigh)
        knee = (x * w, -0.02 * k, knee_z)
        ankle = (x * w, 0.0, ankle_z)
        if twist_segments:
            bone("thigh" + side, "hips", (x * w, 0, hip_z), thigh_mid)
            bone("thigh_b" + side, "thigh" + side, thigh_mid, knee)
            shin_mid = (x * w, -0.01 * k, ankle_z + 0.5 * shin)
            bone("shin" + side, "thigh_b" + side, knee, shin_mid)
            bone("shin_b" + side, "shin" + side, shin_mid, ankle)
            bone("foot" + side, "shin_b" + side, ankle, (x * w, -0.13 * k, 0.02 * k))
        else:
            bone("thigh" + side, "hips", (x * w, 0, hip_z), knee)
            bone("shin" + side, "thigh" + side, knee, ankle)
            bone("foot" + side, "shin" + side, ankle, (x * w, -0.13 * k, 0.02 * k))
        bone("toe" + side, "foot" + side, (x * w, -0.13 * k, 0.02 * k), (x * w, -0.2 * k, 0.02 * k))
        sh_z = pelvis_z + 0.46 * k
        shoulder = (x * 0.03 * k, -0.01 * k, sh_z)
        arm = (x * 0.17 * k, 0.01 * k, sh_z)
        d = (x * math.cos(a), 0.0, -math.sin(a))
        elbow = tuple(arm[i] + 0.28 * k * d[i] for i in range(3))
        d2 = (x * math.cos(a + 0.0) * math.cos(e), -math.sin(e), -math.sin(a) * math.cos(e))
        wrist = tuple(elbow[i] + 0.26 * k * d2[i] for i in range(3))
        hand_tail = tuple(wrist[i] + 0.18 * k * d2[i] for i in range(3))
        bone("shoulder" + side, "spine2", shoulder, arm)
        if twist_segments:
            arm_mid = tuple(0.5 * (arm[i] + elbow[i]) for i in range(3))
            fore_mid = tuple(0.5 * (elbow[i] + wrist[i]) for i in range(3))
            bone("arm" + side, "shoulder" + side, arm, arm_mid)
            bone("arm_b" + side, "arm" + side, arm_mid, elbow)
            bone("fore" + side, "arm_b" + side, elbow, fore_mid)
            bone("fore_b" + side, "fore" + side, fore_mid, wrist)
            bone("hand" + side, "fore_b" + side, wrist, hand_tail)
        else:
            bone("arm" + side, "shoulder" + side, arm, elbow)
            bone("fore" + side, "arm" + side, elbow, wrist)
            bone("hand" + side, "fore" + side, wrist, hand_tail)
    for name, parent_role, head_fn in extras:
        head = head_fn({n: h for n, _, h, _ in out})
        out.append((name, names[parent_role], head, (head[0], head[1], head[2] + 0.05 * k)))
    return out


MIXAMO = {"hips": "Hips", "spine0": "Spine", "spine1": "Spine1", "spine2": "Spine2", "neck": "Neck", "head": "Head"}
for _s, _side in (("L", "Left"), ("R", "Right")):
    MIXAMO.update(
        {
            "thigh" + _s: _side + "UpLeg",
            "shin" + _s: _side + "Leg",
            "foot" + _s: _side + "Foot",
            "toe" + _s: _side + "ToeBase",
            "shoulder" + _s: _side + "Shoulder",
            "arm" + _s: _side + "Arm",
            "fore" + _s: _side + "ForeArm",
            "hand" + _s: _side + "Hand",
        }
    )
MIXAMO = {k: "mixamorig:" + v for k, v in MIXAMO.items()}

RIGIFY = {
    "hips": "DEF-spine",
    "spine0": "DEF-spine.001",
    "spine1": "DEF-spine.002",
    "spine2": "DEF-spine.003",
    "neck": "DEF-spine.004",
    "neck1": "DEF-spine.005",
    "head": "DEF-spine.006",
}
for _s in ("L", "R"):
    RIGIFY.update(
        {
            "thigh" + _s: f"DEF-thigh.{_s}",
            "thigh_b" + _s: f"DEF-thigh.{_s}.001",
            "shin" + _s: f"DEF-shin.{_s}",
            "shin_b" + _s: f"DEF-shin.{_s}.001",
            "foot" + _s: f"DEF-foot.{_s}",
            "toe" + _s: f"DEF-toe.{_s}",
            "shoulder" + _s: f"DEF-shoulder.{_s}",
            "arm" + _s: f"DEF-upper_arm.{_s}",
            "arm_b" + _s: f"DEF-upper_arm.{_s}.001",
            "fore" + _s: f"DEF-forearm.{_s}",
            "fore_b" + _s: f"DEF-forearm.{_s}.001",
            "hand" + _s: f"DEF-hand.{_s}",
        }
    )

HUMANIK = {role: name.split(":", 1)[1] for role, name in MIXAMO.items()}

UNREAL = {
    "hips": "pelvis",
    "spine0": "spine_01",
    "spine1": "spine_02",
    "spine2": "spine_03",
    "neck": "neck_01",
    "head": "head",
}
for _s in ("l", "r"):
    _S = _s.upper()
    UNREAL.update(
        {
            "thigh" + _S: f"thigh_{_s}",
            "shin" + _S: f"calf_{_s}",
            "foot" + _S: f"foot_{_s}",
            "toe" + _S: f"ball_{_s}",
            "shoulder" + _S: f"clavicle_{_s}",
            "arm" + _S: f"upperarm_{_s}",
            "fore" + _S: f"lowerarm_{_s}",
            "hand" + _S: f"hand_{_s}",
        }
    )
