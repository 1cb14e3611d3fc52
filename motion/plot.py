"""Filmstrips of the 20-joint common skeleton, for looking at motions (Agg, no pyplot state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from motion.clip import FloatArray
from motion.skeleton import BONES, INDEX, LEFT, N_JOINTS, RIGHT

LEFT_COLOUR = "#1f6fd1"
RIGHT_COLOUR = "#d62d20"
TORSO_COLOUR = "#333333"
FLOOR_COLOUR = "#8c7b63"
MAX_PANELS = 32
MAX_FRAMES_FOR_LIMITS = 10_000
"""Frames looked at to fix the panel limits; longer inputs are subsampled."""
MARGIN_CM = 15.0
FOLLOW_FRACTION = 0.5
"""Travel (as a fraction of the figure's height) beyond which the horizontal window follows the
pelvis instead of spanning the whole path."""
FLOOR_TICK_CM = 50.0
MAX_FLOOR_TICKS = 200
PANEL_HEIGHT_IN = 2.6
MAX_WIDTH_IN = 40.0
DPI = 100
_FEET = tuple(INDEX[n] for n in ("AnkleLeft", "FootLeft", "AnkleRight", "FootRight"))
_HIP = INDEX["HipCenter"]
_HEAD = INDEX["Head"]
_X, _Y, _Z = 0, 1, 2


def _bone_colour(child: int) -> str:
    if child in LEFT:
        return LEFT_COLOUR
    if child in RIGHT:
        return RIGHT_COLOUR
    return TORSO_COLOUR


def _check(positions: FloatArray, fps: float, n_panels: int) -> FloatArray:
    """The positions as a float64 array, after checking the shape and the settings."""
    array = np.asarray(positions, dtype=np.float64)
    if array.ndim != 3 or array.shape[1:] != (N_JOINTS, 3) or array.shape[0] == 0:
        raise ValueError(f"positions must have shape (F, {N_JOINTS}, 3), got {array.shape}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps}")
    if not 1 <= n_panels <= MAX_PANELS:
        raise ValueError(f"n_panels must be between 1 and {MAX_PANELS}, got {n_panels}")
    return array


def _panel_frames(finite: np.ndarray, n_panels: int) -> np.ndarray:
    """Indices of ``n_panels`` (or fewer) evenly spaced finite frames."""
    picks = np.linspace(0, len(finite) - 1, min(n_panels, len(finite)))
    return np.asarray(finite[np.round(picks).astype(int)])


class _Window:
    """Axis limits along one horizontal axis: the whole path, or a window following the pelvis.

    Parameters
    ----------
    coords : ndarray of shape (F, 20)
        The axis coordinate of every joint in the frames used for the limits.
    body_height : float
    """

    def __init__(self, coords: FloatArray, body_height: float):
        hips = coords[:, _HIP]
        self.follow = float(np.ptp(hips)) > FOLLOW_FRACTION * body_height
        if self.follow:
            half = float(np.max(np.abs(coords - hips[:, None]))) + MARGIN_CM
            self.half = max(half, 0.3 * body_height)
            self.low, self.high = -self.half, self.half
        else:
            self.low = float(coords.min()) - MARGIN_CM
            self.high = float(coords.max()) + MARGIN_CM

    def limits(self, hip: float) -> tuple[float, float]:
        if self.follow:
            return hip - self.half, hip + self.half
        return self.low, self.high

    @property
    def width(self) -> float:
        return self.high - self.low


def _draw_figure(ax: Axes, pose: FloatArray, horizontal: int, towards_viewer: FloatArray) -> None:
    """Stick figure of one pose (20, 3) projected on (``horizontal``, Y), far bones first."""
    depth = pose @ towards_viewer
    order = sorted(BONES, key=lambda b: float(depth[b[0]] + depth[b[1]]))
    for z, (parent, child) in enumerate(order):
        ax.plot(
            pose[[parent, child], horizontal],
            pose[[parent, child], _Y],
            color=_bone_colour(child),
            lw=2.4,
            solid_capstyle="round",
            zorder=2 + z,
        )
    ax.scatter(pose[:, horizontal], pose[:, _Y], s=6, color=TORSO_COLOUR, zorder=2 + len(order))
    ax.scatter(
        pose[_HEAD, horizontal],
        pose[_HEAD, _Y],
        s=110,
        facecolor="white",
        edgecolor=TORSO_COLOUR,
        lw=1.5,
        zorder=3 + len(order),
    )


def _draw_floor(ax: Axes, floor: float, low: float, high: float) -> None:
    ax.axhline(floor, color=FLOOR_COLOUR, lw=1.5, zorder=0)
    ticks = np.arange(np.ceil(low / FLOOR_TICK_CM), np.floor(high / FLOOR_TICK_CM) + 1)
    if len(ticks) > MAX_FLOOR_TICKS:
        return
    for tick in ticks * FLOOR_TICK_CM:
        ax.plot([tick, tick], [floor - 4.0, floor], color=FLOOR_COLOUR, lw=1.0, zorder=0)


def _draw_panel(
    ax: Axes,
    pose: FloatArray,
    horizontal: int,
    towards_viewer: FloatArray,
    xlim: tuple[float, float],
    floor_top: tuple[float, float],
) -> None:
    """One view of one pose (20, 3): floor, figure, limits, no ticks or frame."""
    floor, top = floor_top
    _draw_floor(ax, floor, *xlim)
    _draw_figure(ax, pose, horizontal, towards_viewer)
    ax.set_xlim(*xlim)
    ax.set_ylim(floor - MARGIN_CM, top)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])
    for spine in ax.spines.values():
        spine.set_visible(False)


def plot_filmstrip(
    positions: FloatArray, out: Path, *, fps: float, title: str = "", n_panels: int = 8
) -> Path:
    """Write a PNG filmstrip of stick figures of the 20-joint common skeleton.

    Top row: side views (Z = forward to the right, Y up, seen from the body's right); bottom row:
    front views (X to the right, the body facing the viewer). Panels are evenly spaced in time,
    share the vertical limits and the scale, and show a floor line at the lowest foot height.
    Horizontally each panel spans the whole path, unless the pelvis travels more than half the
    body's height, in which case every panel is a window of the same width centred on the pelvis
    (the floor ticks, every 50 cm, then show the travel).

    Parameters
    ----------
    positions : ndarray of shape (F, 20, 3)
        Common-space joints (cm, Y up, facing +Z) in ``motion.skeleton.JOINTS`` order. Frames
        with a non-finite value are skipped.
    out : Path
        The PNG to write (its directory must exist).
    fps : float
        Frame rate, for the times under the panels.
    title : str
    n_panels : int
        1 to 32; fewer when there are fewer finite frames.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValueError
        Wrong shape, no finite frame, bad ``fps`` or ``n_panels``.
    """
    array = _check(positions, fps, n_panels)
    finite = np.flatnonzero(np.isfinite(array).all(axis=(1, 2)))
    if len(finite) == 0:
        raise ValueError("positions has no frame with all joints finite")
    sample = finite[:: max(1, len(finite) // MAX_FRAMES_FOR_LIMITS)]
    used = array[sample]
    floor = float(used[:, _FEET, _Y].min())
    top = float(used[:, :, _Y].max()) + MARGIN_CM
    height = top - floor
    windows = {axis: _Window(used[:, :, axis], height) for axis in (_Z, _X)}
    frames = _panel_frames(finite, n_panels)

    # Side: seen from the body's right (-X); front: seen from ahead (+Z).
    rows = ((_Z, "side", np.array([-1.0, 0.0, 0.0])), (_X, "front", np.array([0.0, 0.0, 1.0])))
    panel_width = max(w.width for w in windows.values()) / (height + MARGIN_CM) * PANEL_HEIGHT_IN
    width = min(MAX_WIDTH_IN, len(frames) * max(panel_width, 1.2) + 0.6)
    fig = Figure(figsize=(width, 2 * PANEL_HEIGHT_IN + 0.8), dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(frames), squeeze=False)
    for r, (axis, name, viewer) in enumerate(rows):
        for c, frame in enumerate(frames):
            pose = array[frame]
            low, high = windows[axis].limits(float(pose[_HIP, axis]))
            _draw_panel(axes[r, c], pose, axis, viewer, (low, high), (floor, top))
            axes[r, c].set_xlabel(f"{frame / fps:.2f} s")
        axes[r, 0].set_ylabel(name)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, format="png")
    return out
