"""What the engine takes and gives: typed specs and results of plain numpy arrays, never protobuf.

The codec (`pfnn_locomotion.codec`) builds `AnimateSpec` from a request (validating every field once) and
turns `AnimateResult` back into messages. Specs are in world units (centimetres, Y up, the character at its
own `scale`); `engine/units.py` is the one place where they become network units and back.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from .avoid import Report as AvoidanceReport
    from .report import QualityReport


@dataclasses.dataclass(frozen=True)
class Limits:
    """What one request may ask for; the codec rejects more before any work."""

    max_characters: int = 256
    max_frames: int = 36_000  # per character at 60 fps (10 minutes)
    max_path_points: int = 200_000
    max_mesh_triangles: int = 2_000_000
    max_mesh_vertices: int = 6_000_000  # 3 x max_mesh_triangles: an unshared triangle list
    max_message_bytes: int = 256 * 1024 * 1024
    max_concurrent_jobs: int = 4
    max_cached_terrains: int = 16
    max_terrain_cache_bytes: int = 1 << 30  # uploaded terrains and their samplers, all entries
    max_character_frames: int = 2_000_000  # per request, bounds memory


@dataclasses.dataclass(frozen=True)
class SegmentSpec:
    """One gait segment along the artist's path (world cm along the path as drawn)."""

    gait: str  # a name of contract.GAITS
    start_cm: float
    end_cm: float
    speed_scale: float  # multiple of the gait's natural speed
    stand_seconds: float  # stand segments only, else 0
    arrival_frame: int  # output frame at which end_cm is reached, 0 = none
    index: int  # position in the request, for error messages
    facing: str = "path"  # a name of contract.FACINGS
    facing_yaw_rad: float = 0.0  # "fixed": world yaw, atan2(dir.x, dir.z)
    facing_target_cm: tuple[float, float] | None = None  # "target": world (x, z) cm
    jump_height_cm: float = 0.0  # "jump": virtual obstacle height (world cm), 0 = the default


@dataclasses.dataclass(frozen=True)
class CharacterSpec:
    """One validated character, world units."""

    index: int  # position in the request
    id: str
    path_xz_cm: np.ndarray  # [N,2] world cm, consecutive duplicates removed
    segments: tuple[SegmentSpec, ...]
    mode: str  # a name of contract.MODES
    output_fps: int
    foot_ik: bool
    corner_radius_cm: float  # 0 = automatic
    settle_seconds: float
    scale: float  # character size / network size (leg-length ratio)
    pose_cm: np.ndarray | None  # [31,3] joint world positions to start from
    previous_pose_cm: np.ndarray | None  # [31,3] the frame before, for velocities
    turn_in_place_deg: float = 45.0  # turn on the spot first when the path starts this far off the facing
    end_yaw_rad: float | None = None  # turn in place after arriving to face this world yaw
    end_target_cm: tuple[float, float] | None = None  # ... or toward this world point (x, z) cm
    avoid_priority: int = 0  # avoidance: the higher keeps its way (ties: the later in the request yields)
    avoid_radius_cm: float = 0.0  # body radius for avoidance, world cm; 0 = AvoidanceSpec.radius_cm x scale

    @property
    def field(self) -> str:
        """The request field path of this character, for errors."""
        return f"characters[{self.index}]"


class Terrain(Protocol):
    """A height sampler in world cm: `heights(xz[..., 2]) -> [...]`."""

    def heights(self, xz: np.ndarray) -> np.ndarray: ...


class GridTerrain(Terrain, Protocol):
    """A terrain that also samples separate x and z arrays, `heights_xz(x, z) -> heights` (flat ground, a
    heightfield): what the frame loop reads (a mesh is rasterised to a heightfield for it first)."""

    def heights_xz(self, x: np.ndarray, z: np.ndarray) -> np.ndarray: ...


@dataclasses.dataclass(frozen=True)
class AvoidanceSpec:
    """How the characters of a job give way to each other (engine/avoid.py); lengths in world cm."""

    enabled: bool = True
    radius_cm: float = 30.0  # body radius at scale 1 (x the character's scale)
    corridor_cm: float = 0.0  # sideways give for head-on meetings on one path; 0 = none
    max_yield_seconds: float = 10.0  # the most one character may be delayed in all


@dataclasses.dataclass(frozen=True)
class AnimateSpec:
    """A whole job: every character steps in one batch per phase mode over one terrain."""

    characters: tuple[CharacterSpec, ...]
    terrain: Terrain
    avoidance: AvoidanceSpec | None = None  # None: off (the codec turns it on for two or more characters)
    constant_route: str = "auto"  # constant mode's route through the network: "auto" or one of routes.ROUTES


@dataclasses.dataclass(frozen=True)
class Progress:
    """How far a job has come (frames at 60 fps), and its avoidance planning before the first frame: `planned`
    of `planning_total` characters (0 of 0 when nothing is planned; equal once planning is done)."""

    frames_done: int
    frames_total: int
    characters_done: int
    characters_total: int
    planned: int = 0
    planning_total: int = 0


@dataclasses.dataclass
class CharacterMotion:
    """One character's animation at its output frame rate, world units. Arrays are float32 and frame-major
    (the layouts of `CharacterResult`)."""

    id: str
    fps: int
    root_position_cm: np.ndarray  # [F,3] ground point under the hips
    root_yaw_rad: np.ndarray  # [F] facing about +Y, in [-pi, pi)
    joint_positions_cm: np.ndarray  # [F,31,3] world
    joint_rotations: np.ndarray  # [F,31,4] local (w,x,y,z), hemisphere-continuous
    contacts: np.ndarray  # [F,4] heel/toe contact weights in [0,1]
    phase_rad: np.ndarray  # [F] in [0, 2pi)
    path_distance_cm: np.ndarray  # [F] along the artist's path
    bone_offsets_cm: np.ndarray  # [31,3] local offsets at the character's scale
    warnings: list[str]
    quality: QualityReport | None = None  # engine/report.py: how well it did what was asked

    @property
    def frame_count(self) -> int:
        return len(self.root_yaw_rad)


@dataclasses.dataclass
class AnimateResult:
    """Every character's motion in request order, and what the job cost."""

    characters: list[CharacterMotion]
    character_frames: int  # frames stepped at 60 fps, all characters
    seconds: float
    network_seconds: float
    weights_sha256: str
    loop_seconds: float = 0.0  # the frame loop (network calls included), both passes
    avoidance: AvoidanceReport | None = None  # what avoidance did to this job (None: not planned)
    # Per character, `(drawn, animated)` `prepare.Prepared` when avoidance changed its plan, else None (None
    # throughout when it did not run): the path and speed it was really animated along (`benchmarks/quality.py`
    # measures path deviation and steady gaits against them, the animated check's replans included).
    avoided: list | None = None
