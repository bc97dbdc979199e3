from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class PhaseMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PHASE_MODE_UNSPECIFIED: _ClassVar[PhaseMode]
    PHASE_MODE_CONSTANT: _ClassVar[PhaseMode]
    PHASE_MODE_LINEAR: _ClassVar[PhaseMode]
    PHASE_MODE_CUBIC: _ClassVar[PhaseMode]

class Gait(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    GAIT_UNSPECIFIED: _ClassVar[Gait]
    GAIT_STAND: _ClassVar[Gait]
    GAIT_WALK: _ClassVar[Gait]
    GAIT_JOG: _ClassVar[Gait]
    GAIT_CROUCH: _ClassVar[Gait]
    GAIT_JUMP: _ClassVar[Gait]

class Facing(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FACING_UNSPECIFIED: _ClassVar[Facing]
    FACING_ALONG_PATH: _ClassVar[Facing]
    FACING_FIXED: _ClassVar[Facing]
    FACING_BACKWARD: _ClassVar[Facing]
    FACING_TARGET: _ClassVar[Facing]

class ConstantRoute(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    CONSTANT_ROUTE_AUTO: _ClassVar[ConstantRoute]
    CONSTANT_ROUTE_BINS: _ClassVar[ConstantRoute]
    CONSTANT_ROUTE_CONTROL_POINTS: _ClassVar[ConstantRoute]
PHASE_MODE_UNSPECIFIED: PhaseMode
PHASE_MODE_CONSTANT: PhaseMode
PHASE_MODE_LINEAR: PhaseMode
PHASE_MODE_CUBIC: PhaseMode
GAIT_UNSPECIFIED: Gait
GAIT_STAND: Gait
GAIT_WALK: Gait
GAIT_JOG: Gait
GAIT_CROUCH: Gait
GAIT_JUMP: Gait
FACING_UNSPECIFIED: Facing
FACING_ALONG_PATH: Facing
FACING_FIXED: Facing
FACING_BACKWARD: Facing
FACING_TARGET: Facing
CONSTANT_ROUTE_AUTO: ConstantRoute
CONSTANT_ROUTE_BINS: ConstantRoute
CONSTANT_ROUTE_CONTROL_POINTS: ConstantRoute

class GroundPoint(_message.Message):
    __slots__ = ("x_cm", "z_cm")
    X_CM_FIELD_NUMBER: _ClassVar[int]
    Z_CM_FIELD_NUMBER: _ClassVar[int]
    x_cm: float
    z_cm: float
    def __init__(self, x_cm: _Optional[float] = ..., z_cm: _Optional[float] = ...) -> None: ...

class EndFacing(_message.Message):
    __slots__ = ("yaw_rad", "target")
    YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    yaw_rad: float
    target: GroundPoint
    def __init__(self, yaw_rad: _Optional[float] = ..., target: _Optional[_Union[GroundPoint, _Mapping]] = ...) -> None: ...

class GetSkeletonRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class Skeleton(_message.Message):
    __slots__ = ("joint_names", "parents", "rest_translation_cm", "rest_rotation", "weak_joints", "hip_height_cm", "foot_joints")
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    PARENTS_FIELD_NUMBER: _ClassVar[int]
    REST_TRANSLATION_CM_FIELD_NUMBER: _ClassVar[int]
    REST_ROTATION_FIELD_NUMBER: _ClassVar[int]
    WEAK_JOINTS_FIELD_NUMBER: _ClassVar[int]
    HIP_HEIGHT_CM_FIELD_NUMBER: _ClassVar[int]
    FOOT_JOINTS_FIELD_NUMBER: _ClassVar[int]
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    parents: _containers.RepeatedScalarFieldContainer[int]
    rest_translation_cm: _containers.RepeatedScalarFieldContainer[float]
    rest_rotation: _containers.RepeatedScalarFieldContainer[float]
    weak_joints: _containers.RepeatedScalarFieldContainer[int]
    hip_height_cm: float
    foot_joints: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, joint_names: _Optional[_Iterable[str]] = ..., parents: _Optional[_Iterable[int]] = ..., rest_translation_cm: _Optional[_Iterable[float]] = ..., rest_rotation: _Optional[_Iterable[float]] = ..., weak_joints: _Optional[_Iterable[int]] = ..., hip_height_cm: _Optional[float] = ..., foot_joints: _Optional[_Iterable[int]] = ...) -> None: ...

class GetServerInfoRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class GaitInfo(_message.Message):
    __slots__ = ("gait", "name", "natural_speed_cm_per_frame", "min_speed_cm_per_frame", "max_speed_cm_per_frame")
    GAIT_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    NATURAL_SPEED_CM_PER_FRAME_FIELD_NUMBER: _ClassVar[int]
    MIN_SPEED_CM_PER_FRAME_FIELD_NUMBER: _ClassVar[int]
    MAX_SPEED_CM_PER_FRAME_FIELD_NUMBER: _ClassVar[int]
    gait: Gait
    name: str
    natural_speed_cm_per_frame: float
    min_speed_cm_per_frame: float
    max_speed_cm_per_frame: float
    def __init__(self, gait: _Optional[_Union[Gait, str]] = ..., name: _Optional[str] = ..., natural_speed_cm_per_frame: _Optional[float] = ..., min_speed_cm_per_frame: _Optional[float] = ..., max_speed_cm_per_frame: _Optional[float] = ...) -> None: ...

class Limits(_message.Message):
    __slots__ = ("max_characters", "max_frames", "max_path_points", "max_mesh_triangles", "max_message_bytes", "max_concurrent_jobs", "max_cached_terrains")
    MAX_CHARACTERS_FIELD_NUMBER: _ClassVar[int]
    MAX_FRAMES_FIELD_NUMBER: _ClassVar[int]
    MAX_PATH_POINTS_FIELD_NUMBER: _ClassVar[int]
    MAX_MESH_TRIANGLES_FIELD_NUMBER: _ClassVar[int]
    MAX_MESSAGE_BYTES_FIELD_NUMBER: _ClassVar[int]
    MAX_CONCURRENT_JOBS_FIELD_NUMBER: _ClassVar[int]
    MAX_CACHED_TERRAINS_FIELD_NUMBER: _ClassVar[int]
    max_characters: int
    max_frames: int
    max_path_points: int
    max_mesh_triangles: int
    max_message_bytes: int
    max_concurrent_jobs: int
    max_cached_terrains: int
    def __init__(self, max_characters: _Optional[int] = ..., max_frames: _Optional[int] = ..., max_path_points: _Optional[int] = ..., max_mesh_triangles: _Optional[int] = ..., max_message_bytes: _Optional[int] = ..., max_concurrent_jobs: _Optional[int] = ..., max_cached_terrains: _Optional[int] = ...) -> None: ...

class ServerInfo(_message.Message):
    __slots__ = ("version", "weights_sha256", "modes", "gaits", "limits", "internal_fps", "output_fps")
    VERSION_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_SHA256_FIELD_NUMBER: _ClassVar[int]
    MODES_FIELD_NUMBER: _ClassVar[int]
    GAITS_FIELD_NUMBER: _ClassVar[int]
    LIMITS_FIELD_NUMBER: _ClassVar[int]
    INTERNAL_FPS_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_FPS_FIELD_NUMBER: _ClassVar[int]
    version: str
    weights_sha256: str
    modes: _containers.RepeatedScalarFieldContainer[PhaseMode]
    gaits: _containers.RepeatedCompositeFieldContainer[GaitInfo]
    limits: Limits
    internal_fps: int
    output_fps: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, version: _Optional[str] = ..., weights_sha256: _Optional[str] = ..., modes: _Optional[_Iterable[_Union[PhaseMode, str]]] = ..., gaits: _Optional[_Iterable[_Union[GaitInfo, _Mapping]]] = ..., limits: _Optional[_Union[Limits, _Mapping]] = ..., internal_fps: _Optional[int] = ..., output_fps: _Optional[_Iterable[int]] = ...) -> None: ...

class Terrain(_message.Message):
    __slots__ = ("flat", "heightfield", "mesh", "terrain_id")
    FLAT_FIELD_NUMBER: _ClassVar[int]
    HEIGHTFIELD_FIELD_NUMBER: _ClassVar[int]
    MESH_FIELD_NUMBER: _ClassVar[int]
    TERRAIN_ID_FIELD_NUMBER: _ClassVar[int]
    flat: FlatTerrain
    heightfield: Heightfield
    mesh: TriangleMesh
    terrain_id: str
    def __init__(self, flat: _Optional[_Union[FlatTerrain, _Mapping]] = ..., heightfield: _Optional[_Union[Heightfield, _Mapping]] = ..., mesh: _Optional[_Union[TriangleMesh, _Mapping]] = ..., terrain_id: _Optional[str] = ...) -> None: ...

class FlatTerrain(_message.Message):
    __slots__ = ("height_cm",)
    HEIGHT_CM_FIELD_NUMBER: _ClassVar[int]
    height_cm: float
    def __init__(self, height_cm: _Optional[float] = ...) -> None: ...

class Heightfield(_message.Message):
    __slots__ = ("origin_x_cm", "origin_z_cm", "cell_size_cm", "rows", "cols", "heights_cm")
    ORIGIN_X_CM_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_Z_CM_FIELD_NUMBER: _ClassVar[int]
    CELL_SIZE_CM_FIELD_NUMBER: _ClassVar[int]
    ROWS_FIELD_NUMBER: _ClassVar[int]
    COLS_FIELD_NUMBER: _ClassVar[int]
    HEIGHTS_CM_FIELD_NUMBER: _ClassVar[int]
    origin_x_cm: float
    origin_z_cm: float
    cell_size_cm: float
    rows: int
    cols: int
    heights_cm: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, origin_x_cm: _Optional[float] = ..., origin_z_cm: _Optional[float] = ..., cell_size_cm: _Optional[float] = ..., rows: _Optional[int] = ..., cols: _Optional[int] = ..., heights_cm: _Optional[_Iterable[float]] = ...) -> None: ...

class TriangleMesh(_message.Message):
    __slots__ = ("vertices_cm", "indices", "off_mesh_height_cm")
    VERTICES_CM_FIELD_NUMBER: _ClassVar[int]
    INDICES_FIELD_NUMBER: _ClassVar[int]
    OFF_MESH_HEIGHT_CM_FIELD_NUMBER: _ClassVar[int]
    vertices_cm: _containers.RepeatedScalarFieldContainer[float]
    indices: _containers.RepeatedScalarFieldContainer[int]
    off_mesh_height_cm: float
    def __init__(self, vertices_cm: _Optional[_Iterable[float]] = ..., indices: _Optional[_Iterable[int]] = ..., off_mesh_height_cm: _Optional[float] = ...) -> None: ...

class TerrainChunk(_message.Message):
    __slots__ = ("data",)
    DATA_FIELD_NUMBER: _ClassVar[int]
    data: bytes
    def __init__(self, data: _Optional[bytes] = ...) -> None: ...

class TerrainRef(_message.Message):
    __slots__ = ("terrain_id", "triangles", "already_cached")
    TERRAIN_ID_FIELD_NUMBER: _ClassVar[int]
    TRIANGLES_FIELD_NUMBER: _ClassVar[int]
    ALREADY_CACHED_FIELD_NUMBER: _ClassVar[int]
    terrain_id: str
    triangles: int
    already_cached: bool
    def __init__(self, terrain_id: _Optional[str] = ..., triangles: _Optional[int] = ..., already_cached: _Optional[bool] = ...) -> None: ...

class GaitSegment(_message.Message):
    __slots__ = ("gait", "start_cm", "end_cm", "speed_scale", "stand_seconds", "arrival_frame", "facing", "facing_yaw_rad", "facing_target", "jump_height_cm")
    GAIT_FIELD_NUMBER: _ClassVar[int]
    START_CM_FIELD_NUMBER: _ClassVar[int]
    END_CM_FIELD_NUMBER: _ClassVar[int]
    SPEED_SCALE_FIELD_NUMBER: _ClassVar[int]
    STAND_SECONDS_FIELD_NUMBER: _ClassVar[int]
    ARRIVAL_FRAME_FIELD_NUMBER: _ClassVar[int]
    FACING_FIELD_NUMBER: _ClassVar[int]
    FACING_YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    FACING_TARGET_FIELD_NUMBER: _ClassVar[int]
    JUMP_HEIGHT_CM_FIELD_NUMBER: _ClassVar[int]
    gait: Gait
    start_cm: float
    end_cm: float
    speed_scale: float
    stand_seconds: float
    arrival_frame: int
    facing: Facing
    facing_yaw_rad: float
    facing_target: GroundPoint
    jump_height_cm: float
    def __init__(self, gait: _Optional[_Union[Gait, str]] = ..., start_cm: _Optional[float] = ..., end_cm: _Optional[float] = ..., speed_scale: _Optional[float] = ..., stand_seconds: _Optional[float] = ..., arrival_frame: _Optional[int] = ..., facing: _Optional[_Union[Facing, str]] = ..., facing_yaw_rad: _Optional[float] = ..., facing_target: _Optional[_Union[GroundPoint, _Mapping]] = ..., jump_height_cm: _Optional[float] = ...) -> None: ...

class CharacterOptions(_message.Message):
    __slots__ = ("mode", "output_fps", "foot_ik", "corner_radius_cm", "settle_seconds", "turn_in_place_deg")
    MODE_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_FPS_FIELD_NUMBER: _ClassVar[int]
    FOOT_IK_FIELD_NUMBER: _ClassVar[int]
    CORNER_RADIUS_CM_FIELD_NUMBER: _ClassVar[int]
    SETTLE_SECONDS_FIELD_NUMBER: _ClassVar[int]
    TURN_IN_PLACE_DEG_FIELD_NUMBER: _ClassVar[int]
    mode: PhaseMode
    output_fps: int
    foot_ik: bool
    corner_radius_cm: float
    settle_seconds: float
    turn_in_place_deg: float
    def __init__(self, mode: _Optional[_Union[PhaseMode, str]] = ..., output_fps: _Optional[int] = ..., foot_ik: _Optional[bool] = ..., corner_radius_cm: _Optional[float] = ..., settle_seconds: _Optional[float] = ..., turn_in_place_deg: _Optional[float] = ...) -> None: ...

class CharacterRequest(_message.Message):
    __slots__ = ("id", "joint_positions_cm", "previous_joint_positions_cm", "path_xz_cm", "segments", "options", "scale", "end_facing", "avoid_priority", "avoid_radius_cm")
    ID_FIELD_NUMBER: _ClassVar[int]
    JOINT_POSITIONS_CM_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_JOINT_POSITIONS_CM_FIELD_NUMBER: _ClassVar[int]
    PATH_XZ_CM_FIELD_NUMBER: _ClassVar[int]
    SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    END_FACING_FIELD_NUMBER: _ClassVar[int]
    AVOID_PRIORITY_FIELD_NUMBER: _ClassVar[int]
    AVOID_RADIUS_CM_FIELD_NUMBER: _ClassVar[int]
    id: str
    joint_positions_cm: _containers.RepeatedScalarFieldContainer[float]
    previous_joint_positions_cm: _containers.RepeatedScalarFieldContainer[float]
    path_xz_cm: _containers.RepeatedScalarFieldContainer[float]
    segments: _containers.RepeatedCompositeFieldContainer[GaitSegment]
    options: CharacterOptions
    scale: float
    end_facing: EndFacing
    avoid_priority: int
    avoid_radius_cm: float
    def __init__(self, id: _Optional[str] = ..., joint_positions_cm: _Optional[_Iterable[float]] = ..., previous_joint_positions_cm: _Optional[_Iterable[float]] = ..., path_xz_cm: _Optional[_Iterable[float]] = ..., segments: _Optional[_Iterable[_Union[GaitSegment, _Mapping]]] = ..., options: _Optional[_Union[CharacterOptions, _Mapping]] = ..., scale: _Optional[float] = ..., end_facing: _Optional[_Union[EndFacing, _Mapping]] = ..., avoid_priority: _Optional[int] = ..., avoid_radius_cm: _Optional[float] = ...) -> None: ...

class AvoidanceOptions(_message.Message):
    __slots__ = ("enabled", "radius_cm", "avoid_corridor_cm", "max_yield_seconds")
    ENABLED_FIELD_NUMBER: _ClassVar[int]
    RADIUS_CM_FIELD_NUMBER: _ClassVar[int]
    AVOID_CORRIDOR_CM_FIELD_NUMBER: _ClassVar[int]
    MAX_YIELD_SECONDS_FIELD_NUMBER: _ClassVar[int]
    enabled: bool
    radius_cm: float
    avoid_corridor_cm: float
    max_yield_seconds: float
    def __init__(self, enabled: _Optional[bool] = ..., radius_cm: _Optional[float] = ..., avoid_corridor_cm: _Optional[float] = ..., max_yield_seconds: _Optional[float] = ...) -> None: ...

class AnimateRequest(_message.Message):
    __slots__ = ("characters", "terrain", "avoidance", "constant_route")
    CHARACTERS_FIELD_NUMBER: _ClassVar[int]
    TERRAIN_FIELD_NUMBER: _ClassVar[int]
    AVOIDANCE_FIELD_NUMBER: _ClassVar[int]
    CONSTANT_ROUTE_FIELD_NUMBER: _ClassVar[int]
    characters: _containers.RepeatedCompositeFieldContainer[CharacterRequest]
    terrain: Terrain
    avoidance: AvoidanceOptions
    constant_route: ConstantRoute
    def __init__(self, characters: _Optional[_Iterable[_Union[CharacterRequest, _Mapping]]] = ..., terrain: _Optional[_Union[Terrain, _Mapping]] = ..., avoidance: _Optional[_Union[AvoidanceOptions, _Mapping]] = ..., constant_route: _Optional[_Union[ConstantRoute, str]] = ...) -> None: ...

class CharacterResult(_message.Message):
    __slots__ = ("id", "fps", "frame_count", "root_position_cm", "root_yaw_rad", "joint_positions_cm", "joint_rotations", "contacts", "phase_rad", "path_distance_cm", "warnings", "bone_offsets_cm", "quality")
    ID_FIELD_NUMBER: _ClassVar[int]
    FPS_FIELD_NUMBER: _ClassVar[int]
    FRAME_COUNT_FIELD_NUMBER: _ClassVar[int]
    ROOT_POSITION_CM_FIELD_NUMBER: _ClassVar[int]
    ROOT_YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    JOINT_POSITIONS_CM_FIELD_NUMBER: _ClassVar[int]
    JOINT_ROTATIONS_FIELD_NUMBER: _ClassVar[int]
    CONTACTS_FIELD_NUMBER: _ClassVar[int]
    PHASE_RAD_FIELD_NUMBER: _ClassVar[int]
    PATH_DISTANCE_CM_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    BONE_OFFSETS_CM_FIELD_NUMBER: _ClassVar[int]
    QUALITY_FIELD_NUMBER: _ClassVar[int]
    id: str
    fps: int
    frame_count: int
    root_position_cm: _containers.RepeatedScalarFieldContainer[float]
    root_yaw_rad: _containers.RepeatedScalarFieldContainer[float]
    joint_positions_cm: _containers.RepeatedScalarFieldContainer[float]
    joint_rotations: _containers.RepeatedScalarFieldContainer[float]
    contacts: _containers.RepeatedScalarFieldContainer[float]
    phase_rad: _containers.RepeatedScalarFieldContainer[float]
    path_distance_cm: _containers.RepeatedScalarFieldContainer[float]
    warnings: _containers.RepeatedScalarFieldContainer[str]
    bone_offsets_cm: _containers.RepeatedScalarFieldContainer[float]
    quality: QualityReport
    def __init__(self, id: _Optional[str] = ..., fps: _Optional[int] = ..., frame_count: _Optional[int] = ..., root_position_cm: _Optional[_Iterable[float]] = ..., root_yaw_rad: _Optional[_Iterable[float]] = ..., joint_positions_cm: _Optional[_Iterable[float]] = ..., joint_rotations: _Optional[_Iterable[float]] = ..., contacts: _Optional[_Iterable[float]] = ..., phase_rad: _Optional[_Iterable[float]] = ..., path_distance_cm: _Optional[_Iterable[float]] = ..., warnings: _Optional[_Iterable[str]] = ..., bone_offsets_cm: _Optional[_Iterable[float]] = ..., quality: _Optional[_Union[QualityReport, _Mapping]] = ...) -> None: ...

class ArrivalReport(_message.Message):
    __slots__ = ("segment", "wanted_frame", "reached_frame", "error_frames")
    SEGMENT_FIELD_NUMBER: _ClassVar[int]
    WANTED_FRAME_FIELD_NUMBER: _ClassVar[int]
    REACHED_FRAME_FIELD_NUMBER: _ClassVar[int]
    ERROR_FRAMES_FIELD_NUMBER: _ClassVar[int]
    segment: int
    wanted_frame: int
    reached_frame: float
    error_frames: float
    def __init__(self, segment: _Optional[int] = ..., wanted_frame: _Optional[int] = ..., reached_frame: _Optional[float] = ..., error_frames: _Optional[float] = ...) -> None: ...

class QualityReport(_message.Message):
    __slots__ = ("path_deviation_mean_cm", "path_deviation_max_cm", "skate_heel_cm", "skate_toe_cm", "penetration_max_cm", "arrivals", "facing_error_mean_deg", "facing_error_max_deg", "warnings", "verdict", "yield_delay_seconds")
    PATH_DEVIATION_MEAN_CM_FIELD_NUMBER: _ClassVar[int]
    PATH_DEVIATION_MAX_CM_FIELD_NUMBER: _ClassVar[int]
    SKATE_HEEL_CM_FIELD_NUMBER: _ClassVar[int]
    SKATE_TOE_CM_FIELD_NUMBER: _ClassVar[int]
    PENETRATION_MAX_CM_FIELD_NUMBER: _ClassVar[int]
    ARRIVALS_FIELD_NUMBER: _ClassVar[int]
    FACING_ERROR_MEAN_DEG_FIELD_NUMBER: _ClassVar[int]
    FACING_ERROR_MAX_DEG_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    VERDICT_FIELD_NUMBER: _ClassVar[int]
    YIELD_DELAY_SECONDS_FIELD_NUMBER: _ClassVar[int]
    path_deviation_mean_cm: float
    path_deviation_max_cm: float
    skate_heel_cm: float
    skate_toe_cm: float
    penetration_max_cm: float
    arrivals: _containers.RepeatedCompositeFieldContainer[ArrivalReport]
    facing_error_mean_deg: float
    facing_error_max_deg: float
    warnings: _containers.RepeatedScalarFieldContainer[str]
    verdict: str
    yield_delay_seconds: float
    def __init__(self, path_deviation_mean_cm: _Optional[float] = ..., path_deviation_max_cm: _Optional[float] = ..., skate_heel_cm: _Optional[float] = ..., skate_toe_cm: _Optional[float] = ..., penetration_max_cm: _Optional[float] = ..., arrivals: _Optional[_Iterable[_Union[ArrivalReport, _Mapping]]] = ..., facing_error_mean_deg: _Optional[float] = ..., facing_error_max_deg: _Optional[float] = ..., warnings: _Optional[_Iterable[str]] = ..., verdict: _Optional[str] = ..., yield_delay_seconds: _Optional[float] = ...) -> None: ...

class SegmentPlan(_message.Message):
    __slots__ = ("segment", "start_frame", "end_frame", "earliest_end_frame", "latest_end_frame")
    SEGMENT_FIELD_NUMBER: _ClassVar[int]
    START_FRAME_FIELD_NUMBER: _ClassVar[int]
    END_FRAME_FIELD_NUMBER: _ClassVar[int]
    EARLIEST_END_FRAME_FIELD_NUMBER: _ClassVar[int]
    LATEST_END_FRAME_FIELD_NUMBER: _ClassVar[int]
    segment: int
    start_frame: float
    end_frame: float
    earliest_end_frame: float
    latest_end_frame: float
    def __init__(self, segment: _Optional[int] = ..., start_frame: _Optional[float] = ..., end_frame: _Optional[float] = ..., earliest_end_frame: _Optional[float] = ..., latest_end_frame: _Optional[float] = ...) -> None: ...

class CharacterPlan(_message.Message):
    __slots__ = ("id", "fps", "frame_count", "frame_tolerance", "segments")
    ID_FIELD_NUMBER: _ClassVar[int]
    FPS_FIELD_NUMBER: _ClassVar[int]
    FRAME_COUNT_FIELD_NUMBER: _ClassVar[int]
    FRAME_TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    id: str
    fps: int
    frame_count: int
    frame_tolerance: int
    segments: _containers.RepeatedCompositeFieldContainer[SegmentPlan]
    def __init__(self, id: _Optional[str] = ..., fps: _Optional[int] = ..., frame_count: _Optional[int] = ..., frame_tolerance: _Optional[int] = ..., segments: _Optional[_Iterable[_Union[SegmentPlan, _Mapping]]] = ...) -> None: ...

class PlanResponse(_message.Message):
    __slots__ = ("characters",)
    CHARACTERS_FIELD_NUMBER: _ClassVar[int]
    characters: _containers.RepeatedCompositeFieldContainer[CharacterPlan]
    def __init__(self, characters: _Optional[_Iterable[_Union[CharacterPlan, _Mapping]]] = ...) -> None: ...

class GetDemoMeshRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class DemoMesh(_message.Message):
    __slots__ = ("vertices_cm", "normals", "triangles", "joint_indices", "joint_weights")
    VERTICES_CM_FIELD_NUMBER: _ClassVar[int]
    NORMALS_FIELD_NUMBER: _ClassVar[int]
    TRIANGLES_FIELD_NUMBER: _ClassVar[int]
    JOINT_INDICES_FIELD_NUMBER: _ClassVar[int]
    JOINT_WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    vertices_cm: _containers.RepeatedScalarFieldContainer[float]
    normals: _containers.RepeatedScalarFieldContainer[float]
    triangles: _containers.RepeatedScalarFieldContainer[int]
    joint_indices: _containers.RepeatedScalarFieldContainer[int]
    joint_weights: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, vertices_cm: _Optional[_Iterable[float]] = ..., normals: _Optional[_Iterable[float]] = ..., triangles: _Optional[_Iterable[int]] = ..., joint_indices: _Optional[_Iterable[int]] = ..., joint_weights: _Optional[_Iterable[float]] = ...) -> None: ...

class AnimateResponse(_message.Message):
    __slots__ = ("characters", "stats")
    CHARACTERS_FIELD_NUMBER: _ClassVar[int]
    STATS_FIELD_NUMBER: _ClassVar[int]
    characters: _containers.RepeatedCompositeFieldContainer[CharacterResult]
    stats: AnimateStats
    def __init__(self, characters: _Optional[_Iterable[_Union[CharacterResult, _Mapping]]] = ..., stats: _Optional[_Union[AnimateStats, _Mapping]] = ...) -> None: ...

class AnimateStats(_message.Message):
    __slots__ = ("character_frames", "seconds", "network_seconds", "weights_sha256")
    CHARACTER_FRAMES_FIELD_NUMBER: _ClassVar[int]
    SECONDS_FIELD_NUMBER: _ClassVar[int]
    NETWORK_SECONDS_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_SHA256_FIELD_NUMBER: _ClassVar[int]
    character_frames: int
    seconds: float
    network_seconds: float
    weights_sha256: str
    def __init__(self, character_frames: _Optional[int] = ..., seconds: _Optional[float] = ..., network_seconds: _Optional[float] = ..., weights_sha256: _Optional[str] = ...) -> None: ...

class Progress(_message.Message):
    __slots__ = ("frames_done", "frames_total", "characters_done", "characters_total", "planned", "planning_total")
    FRAMES_DONE_FIELD_NUMBER: _ClassVar[int]
    FRAMES_TOTAL_FIELD_NUMBER: _ClassVar[int]
    CHARACTERS_DONE_FIELD_NUMBER: _ClassVar[int]
    CHARACTERS_TOTAL_FIELD_NUMBER: _ClassVar[int]
    PLANNED_FIELD_NUMBER: _ClassVar[int]
    PLANNING_TOTAL_FIELD_NUMBER: _ClassVar[int]
    frames_done: int
    frames_total: int
    characters_done: int
    characters_total: int
    planned: int
    planning_total: int
    def __init__(self, frames_done: _Optional[int] = ..., frames_total: _Optional[int] = ..., characters_done: _Optional[int] = ..., characters_total: _Optional[int] = ..., planned: _Optional[int] = ..., planning_total: _Optional[int] = ...) -> None: ...

class FrameChunk(_message.Message):
    __slots__ = ("character_index", "first_frame", "frames")
    CHARACTER_INDEX_FIELD_NUMBER: _ClassVar[int]
    FIRST_FRAME_FIELD_NUMBER: _ClassVar[int]
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    character_index: int
    first_frame: int
    frames: CharacterResult
    def __init__(self, character_index: _Optional[int] = ..., first_frame: _Optional[int] = ..., frames: _Optional[_Union[CharacterResult, _Mapping]] = ...) -> None: ...

class AnimateEvent(_message.Message):
    __slots__ = ("progress", "chunk", "done")
    PROGRESS_FIELD_NUMBER: _ClassVar[int]
    CHUNK_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    progress: Progress
    chunk: FrameChunk
    done: AnimateStats
    def __init__(self, progress: _Optional[_Union[Progress, _Mapping]] = ..., chunk: _Optional[_Union[FrameChunk, _Mapping]] = ..., done: _Optional[_Union[AnimateStats, _Mapping]] = ...) -> None: ...
