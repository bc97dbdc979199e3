"""The two actions of the PFNN window: "Create PFNN skeleton" and "Generate". They read the scene
(`scene_read`), talk to the service (`LocomotionClient`), plan the keys (`key_plan`) and key them
(`keys`) in one undo step, as the Blender add-on's `workflow` does. Anything an artist can fix comes back as
a UserError whose text says what to do; the scene is changed only after the server's result is complete,
and not at all on an error.
"""

from __future__ import annotations

import dataclasses
import math

from pfnn_locomotion.client import LocomotionClient, RemoteError, contract, quality, request_build, retarget
from pfnn_locomotion.client.errors import explain_error
from pfnn_locomotion.client.skeleton import SkeletonDef
from pfnn_locomotion.client.transport import InsecureTokenError
from pfnn_locomotion.proto import locomotion_pb2 as pb

from . import character as character_build
from . import key_plan, keys, scene_read, timing
from .errors import UserError
from .settings import Settings, parse_row, strip_summary, validate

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
    bookmarks: list = dataclasses.field(default_factory=list)  # (name, scene frame, row) of the timing bookmarks
    layer: str = ""  # the animation layer holding the generated motion


SETTINGS_HINT = "the Server section (address, token, TLS) of the PFNN window"


def explain(err: RemoteError, target: str) -> str:
    """A service error as a sentence that says what to do (the contract's wording, with the request field
    the server named as data)."""
    return explain_error(err, target, SETTINGS_HINT)


def client_for(settings: Settings) -> LocomotionClient:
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
        with client_for(settings) as client:
            sk = SkeletonDef.from_message(client.skeleton(timeout=CALL_TIMEOUT_S))
    except (RemoteError, UserError):  # no server (or one the token may not go to): the same bundled skeleton
        sk = SkeletonDef.bundled()
    root = character_build.create_skeleton(sk, units, name_prefix)
    settings.character_root = root
    return root


def _terrain(settings, units, limits=None):
    if not settings.terrain_mesh:
        return None
    points, indices = scene_read.mesh_triangles(settings.terrain_mesh)
    triangles = len(indices) // 3
    if limits is not None and limits.max_mesh_triangles and triangles > limits.max_mesh_triangles:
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


@dataclasses.dataclass
class Prepared:
    """The scene read into a request (main thread), before any call: what the call and the keying need."""

    request: pb.AnimateRequest
    character: Character
    length_cm: float
    start: float  # the first key's scene frame
    scene_fps: float
    segment_rows: list  # per request segment, the gait row it came from
    root: str


def _scene_to_output(frame: float, start: float, scene_fps: float, fps: int) -> int:
    return int(round((frame - start) * fps / scene_fps))


def _end_facing(settings: Settings, units, path_xz: list):
    if settings.end_facing == "transform":
        x, _, z = units.space.point_to_service(scene_read.world_position_cm(settings.end_facing_target, "End target"))
        return ("target", (x, z))
    if settings.end_facing == "curve end":  # the curve's last direction on the ground
        return ("yaw", math.atan2(path_xz[-2] - path_xz[-4], path_xz[-1] - path_xz[-3]))
    return None


def build_request(settings: Settings, sk, info, units, start: float | None = None) -> Prepared:
    """Read the scene into an AnimateRequest (`sk`: SkeletonDef, `info`: ServerInfo, or None for the
    contract's limits). Segments carry each row's facing (a target's world position) and arrival frame."""
    character = read_character(settings, sk, units)
    start = units.playback_start if start is None else start
    max_points = (info.limits.max_path_points if info is not None else 0) or 4096
    points, _ = scene_read.sample_curve(settings.path_curve, PATH_SPACING_CM, max_points)
    path_xz: list[float] = []
    for p in points:
        x, _, z = units.space.point_to_service(p)
        path_xz.extend((x, z))
    length = request_build.polyline_length(path_xz)
    allowed_fps = request_build.output_fps(info)
    fps = settings.fps or int(round(units.fps))
    if not settings.fps and (abs(fps - units.fps) > 1e-3 or fps not in allowed_fps):
        raise UserError(
            f"the scene runs at {units.fps:.4g} fps, which the service cannot produce: set Fps to one "
            f"of {', '.join(map(str, allowed_fps))} (keys are spread to fit)"
        )
    marks = []
    for i, row in enumerate(settings.gait_rows):
        parsed = parse_row(row, i)
        mark = parsed.mark
        if not mark.percent:
            mark.start *= units.linear_cm
            if mark.start > length + 1e-3:
                raise UserError(
                    f"gait row {i + 1} ('{strip_summary(row)}') starts at {mark.start / units.linear_cm:g}, past "
                    f"the path's end at {length / units.linear_cm:.4g} (scene units): lower it or use %"
                )
        if parsed.target:
            x, _, z = units.space.point_to_service(scene_read.world_position_cm(parsed.target))
            mark.facing_target_cm = (x, z)
        if parsed.arrive:
            mark.arrival_frame = _scene_to_output(parsed.arrive, start, units.fps, fps)
            if mark.arrival_frame < 1:
                raise UserError(f"gait row {i + 1}: arrive={parsed.arrive:g} is not after the start frame {start:g}")
        marks.append(mark)
    rows = [i for i, *_ in request_build.marked_segments(marks, length)]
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
            terrain=_terrain(settings, units, info.limits if info is not None else None),
            allowed_fps=allowed_fps,
            end_facing=_end_facing(settings, units, path_xz),
        )
    except ValueError as err:
        raise UserError(str(err)) from None
    return Prepared(request, character, length, start, units.fps, rows, settings.character_root)


def call_server(client, prepared: Prepared, progress=None, cancel=None, server: str = ""):
    """Upload the terrain (a mesh) and animate; UserError (explained) on a server error. Any thread."""
    request = prepared.request
    try:
        if request.terrain.WhichOneof("kind") == "mesh":
            request.terrain.CopyFrom(client.terrain_reference(request.terrain))
        return client.animate(request, progress=progress, cancel=cancel, timeout=ANIMATE_TIMEOUT_S)
    except RemoteError as err:
        if err.code == "INVALID_ARGUMENT" and (err.field or "").endswith("arrival_frame"):
            raise UserError(timing.explain_arrival(client, prepared, err, CALL_TIMEOUT_S)) from None
        raise UserError(explain(err, server)) from None


def apply_result(settings: Settings, prepared: Prepared, response, progress=None) -> Outcome:
    """Key the response's character on its generated layer, store the joint map and place the timing
    bookmarks, in one undo chunk; UserError (the scene as it was) when Maya refuses a change."""
    result = response.characters[0]
    character = prepared.character
    units = scene_read.read_units()
    try:
        frames = character.solver.solve(result)
    except ValueError as err:
        raise UserError(
            f"the server sent an incomplete result ({err}): run again, and report it if it repeats"
        ) from None
    plan = key_plan.key_plan(character.solver, frames, character.rig, result, prepared.start, units.fps, character.rest)
    try:
        with keys.undo_chunk():
            keys.write_map_attribute(prepared.root, character.map_json())
            layer = keys.ensure_layer(keys.layer_name(prepared.root))
            n_keys = keys.apply_plan(plan, units, layer, progress)
            bookmarks = keys.place_bookmarks(timing.timing_marks(prepared, result, plan.frames))
    except RuntimeError as err:  # Maya refused a change (a locked or referenced attribute)
        raise UserError(
            f"Maya refused to key the character ({err}); the scene was restored: unlock or "
            f"disconnect the character's translate/rotate attributes and run again"
        ) from None
    keys.set_playback_to_cover(plan.frames[0], plan.frames[-1])
    return Outcome(
        int(result.frame_count),
        plan.frames[0],
        plan.frames[-1],
        n_keys,
        len(plan.channels),
        int(result.fps),
        prepared.length_cm,
        list(result.warnings),
        result,
        character.preset,
        frames,
        quality.report_lines(result.quality if result.HasField("quality") else None),
        bookmarks,
        layer,
    )


SERVER_INFO: dict = {}  # server address -> its ServerInfo, from the last run (live updates read it)


def generate(settings: Settings) -> Outcome:
    """Animate the character along the path and key the result on its generated layer (replacing an earlier
    one) in one undo step. UserError on anything that stops it; the scene is then unchanged."""
    validate(settings)
    units = scene_read.read_units()
    start = units.playback_start if settings.start_frame is None else float(settings.start_frame)
    progress = keys.Progress("PFNN locomotion", f"asking {settings.server} ...")
    try:
        with client_for(settings) as client:
            try:
                sk = SkeletonDef.from_message(client.skeleton(timeout=CALL_TIMEOUT_S))
                info = client.server_info(timeout=CALL_TIMEOUT_S)
            except RemoteError as err:
                raise UserError(explain(err, settings.server)) from None
            SERVER_INFO[settings.server] = info
            prepared = build_request(settings, sk, info, units, start)
            progress.step(0.0, "generating motion (Esc cancels)")

            def on_progress(p):
                fraction, text = contract.progress_line(p)
                progress.update(0.8 * fraction, f"{text} (Esc cancels)")

            response = call_server(client, prepared, on_progress, progress.cancelled, settings.server)
        return apply_result(settings, prepared, response, progress)
    finally:
        progress.close()
