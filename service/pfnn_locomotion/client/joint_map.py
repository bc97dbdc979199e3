"""Joint maps: which rig bone carries each network joint. Plain Python, shared by both DCC clients.

A map comes from a `rig_presets` table (auto-detected from the bone names, with the rig's name prefix) or
from the artist, is checked against the rig (`check_map`) and is stored with the scene as JSON
(`map_to_json`, `map_from_json`). `retarget` re-exports all of it.
"""

from __future__ import annotations

import dataclasses
import json

from . import rig_presets

MAP_PROPERTY = "pfnn_joint_map"  # Blender: custom property of the armature object (JSON text)
MAYA_MAP_ATTRIBUTE = "pfnnJointMap"  # Maya: string attribute of the rig's root joint (JSON text)


class MapError(ValueError):
    """The joint map does not fit the rig; the message names the bones and says what to do."""


# ------------------------------------------------------------------------------------------ joint maps


@dataclasses.dataclass(frozen=True)
class Detection:
    """A preset resolved on a rig's bone names."""

    preset: str
    prefix: str
    joint_map: dict  # network joint -> rig bone, only bones the rig has
    missing_required: dict  # required network joint -> the bone name the preset expected
    score: float


def _table(preset: str, joint_names):
    if preset not in rig_presets.PRESETS:
        raise MapError(f"unknown rig preset '{preset}': use one of {', '.join(rig_presets.PRESETS)}")
    table, prefix = rig_presets.PRESETS[preset]
    return ({n: n for n in joint_names} if table is None else table), prefix


def resolve_preset(preset: str, joint_names, bone_names, prefix: str | None = None) -> Detection:
    """The preset's map on this rig with `prefix` before every bone name (None: its usual prefix)."""
    table, usual = _table(preset, joint_names)
    prefix = usual if prefix is None else prefix
    bones = set(bone_names)
    found = {j: prefix + b for j, b in table.items() if prefix + b in bones}
    missing = {j: prefix + table[j] for j in rig_presets.REQUIRED_JOINTS if j not in found}
    # ties between presets sharing a table (Mixamo/HumanIK): their usual prefix wins, else the bare one
    score = len(found) - 0.5 * (len(table) - len(found)) + (0.25 if prefix == usual else 0.1 if not usual else 0.0)
    return Detection(preset, prefix, found, missing, score)


def detect_preset(joint_names, bone_names) -> Detection:
    """The preset (and name prefix) that fits the rig's bone names best: every required joint found
    first, then the most names found with the fewest missing. The prefix is the preset's usual one or
    whatever the rig puts before the preset's hips bone (`mixamorig1:`, `Character1_`)."""
    best: Detection | None = None
    for preset in rig_presets.PRESETS:
        table, usual = _table(preset, joint_names)
        hips = table["Hips"]
        prefixes = {usual, ""} | {b[: len(b) - len(hips)] for b in bone_names if b.endswith(hips)}
        for prefix in sorted(prefixes):
            d = resolve_preset(preset, joint_names, bone_names, prefix)
            key = (not d.missing_required, d.score)
            if best is None or key > (not best.missing_required, best.score):
                best = d
    assert best is not None  # there are presets, and each resolves to a Detection
    return best


def check_map(joint_map: dict, joint_names, bone_names, rig_name: str = "the rig") -> dict:
    """`joint_map` checked against the network's joints and the rig's bones; returns it without empty
    entries. MapError naming every missing required joint, unknown bone or bone used twice."""
    known = set(joint_names)
    bones = set(bone_names)
    out = {j: b for j, b in joint_map.items() if b}
    unknown_joints = sorted(set(out) - known)
    if unknown_joints:
        raise MapError(
            f"the joint map names {', '.join(unknown_joints)}, which the network does not have: "
            f"map the network joints {', '.join(joint_names[:5])}, ..."
        )
    missing = [j for j in rig_presets.REQUIRED_JOINTS if j not in out]
    absent = sorted(f"'{b}' ({j})" for j, b in out.items() if b not in bones)
    problems = []
    if absent:
        problems.append(f"{rig_name} has no bone {', '.join(absent)}")
    if missing:
        problems.append(f"no rig bone is mapped to the required joint(s) {', '.join(missing)}")
    used: dict[str, list[str]] = {}  # rig bone -> the network joints mapped to it
    for j, b in out.items():
        used.setdefault(b, []).append(j)
    twice = [f"'{b}' ({' and '.join(js)})" for b, js in used.items() if len(js) > 1]
    if twice:
        problems.append(f"bones mapped twice: {', '.join(twice)}")
    if problems:
        raise MapError("; ".join(problems) + ": pick the bones in the joint map, or another preset")
    return out


def missing_bones_message(detection: Detection, rig_name: str) -> str:
    """What to tell the artist when a preset lacks required bones on this rig."""
    names = ", ".join(f"'{b}' ({j})" for j, b in detection.missing_required.items())
    return (
        f"{rig_name} has no bone {names} for the '{detection.preset}' preset: add or rename the bones, "
        "pick the bones in the joint map, or choose another preset"
    )


def map_to_json(joint_map: dict, preset: str = "custom", **extra) -> str:
    """The map as the JSON text stored with the scene: `{"preset", "joints": {joint: bone}, ...extra}`."""
    return json.dumps({"preset": preset, "joints": dict(joint_map), **extra}, sort_keys=True)


def map_from_json(text: str, where: str = "the stored joint map") -> dict:
    """The dict stored by `map_to_json`; MapError when the text is not such a map."""
    try:
        data = json.loads(text)
    except ValueError as err:
        raise MapError(f"{where} is not valid JSON ({err}): re-detect the map or fix the text") from None
    if (
        not isinstance(data, dict)
        or not isinstance(data.get("joints"), dict)
        or not all(isinstance(k, str) and isinstance(v, str) for k, v in data["joints"].items())
    ):
        raise MapError(f'{where} must be {{"joints": {{network joint: bone name}}}}: re-detect the map')
    return data


def mapping_rows(joint_map: dict, joint_names):
    """For the clients' map view: `(joint, bone or "", required)` for each network joint, in order."""
    return [(j, joint_map.get(j, ""), j in rig_presets.REQUIRED_JOINTS) for j in joint_names]


def choose_map(joint_names, bone_names, preset: str = "auto", stored: dict | None = None, rig_name: str = "the rig"):
    """The joint map to animate with: the one stored with the scene when there is one, else the preset's
    (`"auto"`: detected from the bone names). Returns `(joint_map, preset name)`; MapError naming the
    missing bones."""
    if stored is not None:
        return check_map(stored["joints"], joint_names, bone_names, rig_name), str(stored.get("preset", "custom"))
    if preset == "auto":
        d = detect_preset(joint_names, bone_names)
    else:
        d = resolve_preset(preset, joint_names, bone_names)
    if d.missing_required:
        raise MapError(missing_bones_message(d, rig_name))
    return d.joint_map, d.preset
