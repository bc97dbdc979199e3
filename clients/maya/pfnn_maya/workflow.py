"""The two actions of the PFNN window: "Create PFNN skeleton" and "Generate". They read the scene
(`scene_read`), talk to the service (`LocomotionClient`), plan the keys (`key_plan`) and key them
(`keys`) in one undo step, as the Blender add-on's `workflow` does. Anything an artist can fix comes back as
a UserError whose text says what to do; the scene is changed only after the server's result is complete,
and not at all on an error.
"""

from __future__ import annotations

import dataclasses

from pfnn_locomotion.client import LocomotionClient, RemoteError, contract, quality, request_build, retarget
from pfnn_locomotion.client.errors import explain_error
from pfnn_locomotion.client.skeleton import SkeletonDef
from pfnn_locomotion.client.transport import InsecureTokenError
from pfnn_locomotion.proto import locomotion_pb2 as pb

from . import character as character_build
from . import key_plan, keys, scene_read
from .errors import UserError
from .settings import Settings, parse_gait_row, validate

PATH_SPACING_CM = 5.0  # curve sampling step; the service resamples anyway
CALL_TIMEOUT_S = 15.0  # skeleton, server info, terrain upload
ANIMATE_TIMEOUT_S = 900.0


@dataclasses.dataclass
class Outcome:
    """What a generate run did, for the status line and the tests."""

    frames: int
    first_frame: float
    last_frame: float
    keys: int
    channels: int
    fps: int
    path_length_cm: float
    warnings: list
    result: object  # the CharacterResult
    preset: str = ""  # the joint map's preset
    solved: object = None  # retarget.RetargetFrames: the rig's solved joint heads per frame
    report: list = dataclasses.field(default_factory=list)  # the quality report's lines, verdict first
    bookmarks: list = dataclasses.field(default_factory=list)  # (name, scene frame) of the timing bookmarks


SETTINGS_HINT = "the Server section (address, token, TLS) of the PFNN window"


def explain(err: RemoteError, target: str) -> str:
    """A service error as a sentence that says what to do (the contract's wording, with the request field
    the server named as data)."""
    return explain_error(err, target, SETTINGS_HINT)


def _client(settings: Settings) -> LocomotionClient:
    """The client for the window's server settings; UserError (nothing sent) when they would send the token
    in clear to another machine."""
    tls = (settings.tls_ca.strip() or True) if settings.use_tls else None
    try:
        return LocomotionClient(
            settings.server.strip(),
            token=settings.token.strip() or None,
            tls=tls,
            retries=2,
            allow_insecure_token=settings.allow_insecure_token,
        )
    except InsecureTokenError as err:
        raise UserError(explain_error(err, settings.server.strip(), SETTINGS_HINT)) from None


def create_skeleton(settings: Settings, name_prefix: str = "") -> str:
    """Build the 31 network joints at the origin (rest pose from the server, or the bundled skeleton when
    the server cannot be reached). Returns the root joint, also stored in `settings.character_root`."""
    units = scene_read.read_units()
    try:
        with _client(settings) as client:
            sk = SkeletonDef.from_message(client.skeleton(timeout=CALL_TIMEOUT_S))
    except (RemoteError, UserError):  # no server (or one the token may not go to): the same bundled skeleton
        sk = SkeletonDef.bundled()
    root = character_build.create_skeleton(sk, units, name_prefix)
    settings.character_root = root
    return root


def _terrain(settings, units, limits):
    if not settings.terrain_mesh:
        return None
    points, indices = scene_read.mesh_triangles(settings.terrain_mesh)
    triangles = len(indices) // 3
    if limits.max_mesh_triangles and triangles > limits.max_mesh_triangles:
        raise UserError(
            f"terrain mesh '{settings.terrain_mesh}' has {triangles} triangles, the server takes at "
            f"most {limits.max_mesh_triangles}: reduce it (Mesh > Reduce) or use a proxy"
        )
    if not triangles:
        raise UserError(f"terrain mesh '{settings.terrain_mesh}' has no faces: pick a polygon mesh")
    flat = []
    for p in points:
        flat.extend(units.space.point_to_service(p))
    return request_build.mesh_terrain(pb, flat, indices)


@dataclasses.dataclass
class Character:
    """The rig to animate with its joint map, rest pose and retargeting constants."""

    rig: key_plan.Rig
    joint_map: dict
    preset: str
    rest: dict  # {joint name: [tx, ty, tz, rx, ry, rz]} rest values of the keyed joints
    solver: retarget.Retarget

    def map_json(self) -> str:
        return retarget.map_to_json(self.joint_map, self.preset, rest=self.rest)


def read_character(settings: Settings, sk, units, use_stored: bool = True) -> Character:
    """The rig under the character root with the joint map stored on the root (else, or without
    `use_stored`, the preset's; 'auto': detected from the joint names). The rest pose is the one stored
    with the map, else the current one."""
    rig = scene_read.read_rig(settings.character_root, units)
    root = settings.character_root.split("|")[-1]
    text = scene_read.read_map_attribute(settings.character_root) if use_stored else None
    try:
        stored = retarget.map_from_json(text, f"the joint map on '{root}'") if text else None
        joint_map, preset = retarget.choose_map(
            sk.names, rig.names, settings.rig_preset, stored, f"the skeleton under '{root}'"
        )
        rest = dict(stored.get("rest") or {}) if stored else {}
        solver = retarget.Retarget(sk, key_plan.rig_rest(rig, rest), joint_map, f"the skeleton under '{root}'")
    except ValueError as err:
        raise UserError(str(err)) from None
    missing = [b for b in solver.keyed if rig.joints[b].name not in rest]
    rest.update(key_plan.rest_values(rig, missing))
    return Character(rig, joint_map, preset, rest, solver)


def detect_map(settings: Settings) -> list:
    """Resolve the joint map for the character root (the stored one is replaced by the preset's) and store
    it on the root in one undo step. Returns the window's rows, `joint [*] -> bone`."""
    sk = SkeletonDef.bundled()
    units = scene_read.read_units()
    character = read_character(settings, sk, units, use_stored=False)
    with keys.undo_chunk("PFNN joint map"):
        keys.write_map_attribute(settings.character_root, character.map_json())
    return map_rows(character.joint_map, sk.names)


def set_map_entry(settings: Settings, joint: str, bone: str) -> list:
    """Map network `joint` onto rig joint `bone` (empty: unmap it) in the stored map; one undo step."""
    sk = SkeletonDef.bundled()
    character = read_character(settings, sk, scene_read.read_units())
    joint_map = dict(character.joint_map)
    if joint not in sk.names:
        raise UserError(f"'{joint}' is not a network joint: use one of {', '.join(sk.names)}")
    if bone:
        joint_map[joint] = bone
    else:
        joint_map.pop(joint, None)
    try:
        retarget.check_map(
            joint_map, sk.names, character.rig.names, f"the skeleton under '{settings.character_root.split('|')[-1]}'"
        )
    except ValueError as err:
        raise UserError(str(err)) from None
    with keys.undo_chunk("PFNN joint map"):
        keys.write_map_attribute(
            settings.character_root, retarget.map_to_json(joint_map, "custom", rest=character.rest)
        )
    return map_rows(joint_map, sk.names)


def map_rows(joint_map: dict, joint_names) -> list:
    return [
        f"{j}{' *' if req else ''} -> {b or '(unmapped)'}"
        for j, b, req in retarget.mapping_rows(joint_map, joint_names)
    ]


def build_request(settings: Settings, sk, info, units):
    """Read the scene into an AnimateRequest (`sk`: SkeletonDef, `info`: ServerInfo).
    Returns (request, character, path_length_cm)."""
    character = read_character(settings, sk, units)
    max_points = info.limits.max_path_points or 4096
    points, _ = scene_read.sample_curve(settings.path_curve, PATH_SPACING_CM, max_points)
    path_xz: list[float] = []
    for p in points:
        x, _, z = units.space.point_to_service(p)
        path_xz.extend((x, z))
    length = request_build.polyline_length(path_xz)
    marks = []
    for i, row in enumerate(settings.gait_rows):
        mark = parse_gait_row(row, i)
        if not mark.percent:
            mark.start *= units.linear_cm
            if mark.start > length + 1e-3:
                raise UserError(
                    f"gait row {i + 1} ('{row}') starts at {mark.start / units.linear_cm:g}, past the "
                    f"path's end at {length / units.linear_cm:.4g} (scene units): lower it or use %"
                )
        marks.append(mark)
    allowed_fps = request_build.output_fps(info)
    fps = settings.fps or int(round(units.fps))
    if not settings.fps and (abs(fps - units.fps) > 1e-3 or fps not in allowed_fps):
        raise UserError(
            f"the scene runs at {units.fps:.4g} fps, which the service cannot produce: set Fps to one "
            f"of {', '.join(map(str, allowed_fps))} (keys are spread to fit)"
        )
    try:
        request = request_build.build_animate_request(
            pb,
            path_xz,
            marks,
            character_id=settings.character_root.split("|")[-1],
            output_fps=fps,
            mode=settings.mode,
            foot_ik=settings.foot_ik,
            joint_positions_cm=key_plan.pose_service_cm(sk, character.rig, character.joint_map),
            scale=character.solver.scale,
            terrain=_terrain(settings, units, info.limits),
            allowed_fps=allowed_fps,
        )
    except ValueError as err:
        raise UserError(str(err)) from None
    return request, character, length


def generate(settings: Settings) -> Outcome:
    """Animate the character along the path and key the result (replacing an earlier one) in one undo
    step. UserError on anything that stops it; the scene is then unchanged."""
    validate(settings)
    units = scene_read.read_units()
    start = units.playback_start if settings.start_frame is None else float(settings.start_frame)
    progress = keys.Progress("PFNN locomotion", f"asking {settings.server} ...")
    try:
        with _client(settings) as client:
            try:
                skeleton = client.skeleton(timeout=CALL_TIMEOUT_S)
                sk = SkeletonDef.from_message(skeleton)
                info = client.server_info(timeout=CALL_TIMEOUT_S)
                request, character, length = build_request(settings, sk, info, units)
                if request.terrain.WhichOneof("kind") == "mesh":
                    request.terrain.CopyFrom(client.terrain_reference(request.terrain))
                progress.step(0.0, "generating motion (Esc cancels)")

                def on_progress(p):
                    total = max(p.frames_total, 1)
                    progress.update(
                        0.8 * p.frames_done / total, f"generating frame {p.frames_done}/{total} (Esc cancels)"
                    )

                response = client.animate(
                    request, progress=on_progress, cancel=progress.cancelled, timeout=ANIMATE_TIMEOUT_S
                )
            except RemoteError as err:
                raise UserError(explain(err, settings.server)) from None
        result = response.characters[0]
        try:
            frames = character.solver.solve(result)
        except ValueError as err:
            raise UserError(
                f"the server sent an incomplete result ({err}): run again, and report it if it repeats"
            ) from None
        plan = key_plan.key_plan(character.solver, frames, character.rig, result, start, units.fps, character.rest)
        try:
            with keys.undo_chunk():
                keys.write_map_attribute(settings.character_root, character.map_json())
                n_keys = keys.apply_plan(plan, units, progress)
                bookmarks = keys.place_bookmarks(timing_marks(request.characters[0], result, plan.frames))
        except RuntimeError as err:  # Maya refused a change (a locked or referenced attribute)
            raise UserError(
                f"Maya refused to key the character ({err}); the scene was restored: unlock or "
                f"disconnect the character's translate/rotate attributes and run again"
            ) from None
    finally:
        progress.close()
    keys.set_playback_to_cover(plan.frames[0], plan.frames[-1])
    return Outcome(
        int(result.frame_count),
        plan.frames[0],
        plan.frames[-1],
        n_keys,
        len(plan.channels),
        int(result.fps),
        length,
        list(result.warnings),
        result,
        character.preset,
        frames,
        quality.report_lines(result.quality if result.HasField("quality") else None),
        bookmarks,
    )


def timing_marks(character_request, result, scene_frames) -> list:
    """(name, scene frame) of every moving segment's end, where the result's root reached it."""
    out = []
    progress = list(result.path_distance_cm)
    for k, seg in enumerate(character_request.segments):
        gait = contract.GAIT_BY_VALUE.get(seg.gait, "walk")
        if gait == "stand":
            continue
        f = next((i for i, d in enumerate(progress) if d >= seg.end_cm - 1.0), len(progress) - 1)
        out.append((f"PFNN {k + 1} {gait} end", scene_frames[min(f, len(scene_frames) - 1)]))
    return out
