"""The quality report of a result (`CharacterResult.quality`) as lines for people: the one-line verdict
first, then the numbers. Shared by the CLI and both DCC clients (plain Python, no numpy)."""

from __future__ import annotations


def report_lines(quality) -> list[str]:
    """`pb.QualityReport` -> lines: verdict, path, feet, arrivals, facing, warnings (empty: no report)."""
    if quality is None or not quality.verdict:
        return []
    q = quality
    lines = [
        q.verdict,
        f"path deviation {q.path_deviation_mean_cm:.1f} cm mean, {q.path_deviation_max_cm:.1f} cm max",
        f"foot skate heel {q.skate_heel_cm:.2f} / toe {q.skate_toe_cm:.2f} cm per frame, "
        f"deepest penetration {q.penetration_max_cm:.2f} cm",
    ]
    for a in q.arrivals:
        reached = "never reached" if a.reached_frame < 0 else f"reached at {a.reached_frame:.1f}"
        lines.append(
            f"segment {a.segment + 1} arrival: asked frame {a.wanted_frame}, {reached} ({a.error_frames:.1f} off)"
        )
    if q.HasField("facing_error_mean_deg"):
        lines.append(f"facing error {q.facing_error_mean_deg:.1f} deg mean, {q.facing_error_max_deg:.1f} deg max")
    lines.extend(f"warning: {w}" for w in q.warnings)
    return lines
