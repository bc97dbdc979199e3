"""The per-frame array fields of a `CharacterResult` and their values per frame: one definition for the
engine (slicing a result into stream chunks) and the client (joining them). Pure Python."""

FRAME_FIELDS = {"root_position_cm": 3, "root_yaw_rad": 1, "joint_positions_cm": 93, "joint_rotations": 124,
                "contacts": 4, "phase_rad": 1, "path_distance_cm": 1}
