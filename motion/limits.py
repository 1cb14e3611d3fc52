"""Bounds applied by every reader, so a hostile file fails fast instead of exhausting memory."""

from __future__ import annotations

from dataclasses import dataclass

# Frame rates a motion may have, whatever declares it (a BVH frame time, a TRC DataRate, Kinect
# timestamps, an API field). Below one frame a second nothing moves like a body; fast optical
# systems record at 1-2 kHz. Outside, durations and resampling lose meaning (5e-324 fps is an
# infinite duration).
MIN_FPS = 1.0
MAX_FPS = 2000.0


@dataclass(frozen=True)
class ReadLimits:
    """Upper bounds on what a reader accepts.

    The defaults admit every real clip we know of (a 10-minute 120 fps take is 72,000 frames).
    Peak memory stays within a few times ``max_bytes``: the line count is bounded before a
    text is split into lines, and arrays are never allocated beyond what the text can fill.
    """

    max_bytes: int = 128 * 1024 * 1024
    max_joints: int = 512
    max_channels_per_joint: int = 6
    max_frames: int = 200_000
    max_values: int = 50_000_000
    max_depth: int = 64
    max_line_chars: int = 1_000_000
    max_markers: int = 512
    max_lines: int = 1_000_000

    def __post_init__(self) -> None:
        # The BVH parser recurses once per level; deeper than this would exhaust the stack.
        if not 1 <= self.max_depth <= 256:
            raise ValueError(f"max_depth must be within 1..256, not {self.max_depth}")

    def check_frames(self, frames: int, values_per_frame: int) -> str | None:
        """Return the reason a declared size is refused, or ``None`` when it is acceptable."""
        if frames > self.max_frames:
            return f"{frames} frames declared, the limit is {self.max_frames}"
        if frames * max(values_per_frame, 1) > self.max_values:
            return (
                f"{frames} frames x {values_per_frame} values exceeds the limit of "
                f"{self.max_values} values"
            )
        return None


DEFAULT_LIMITS = ReadLimits()
