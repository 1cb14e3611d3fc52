"""BVH to and from Blender in memory, with Blender's own ``io_anim_bvh`` add-on.

Blender 3.4's importer opens files with mode ``'rU'``, which Python 3.11 refuses (Debian's
Blender 3.4 runs on 3.11). Both directions here hand that add-on an in-memory text buffer in
place of ``open`` (a module global shadows the built-in), so nothing touches the disk and the
``'rU'`` mode is never passed to Python's ``open``.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import bpy
from bpy_extras.io_utils import axis_conversion
from io_anim_bvh import export_bvh, import_bvh


class _Capture(io.StringIO):
    """A text buffer whose contents survive ``close()``."""

    text = ""

    def close(self) -> None:
        self.text = self.getvalue()
        super().close()


@contextmanager
def _open_replaced(module: Any, buffer: io.StringIO) -> Iterator[None]:
    module.open = lambda *args, **kwargs: buffer
    try:
        yield
    finally:
        del module.open


def export_action(context: Any, obj: Any, action: Any | None = None) -> bytes:
    """The BVH of ``obj``'s action (or ``action``) over its frame range, at the scene's rate."""
    action = action or (obj.animation_data.action if obj.animation_data else None)
    if action is None:
        raise ValueError(f"{obj.name} has no action")
    if obj.animation_data is None:
        obj.animation_data_create()
    previous = obj.animation_data.action
    obj.animation_data.action = action
    start, end = (round(f) for f in action.frame_range)
    buffer = _Capture()
    with context.temp_override(object=obj, active_object=obj), _open_replaced(export_bvh, buffer):
        export_bvh.write_armature(bpy.context, "memory.bvh", frame_start=start, frame_end=end)
    obj.animation_data.action = previous
    text = buffer.text if buffer.closed else buffer.getvalue()
    return text.encode("utf-8")


def import_action(context: Any, bvh: bytes, name: str) -> Any:
    """A new armature object animated by ``bvh`` (the active object); its action is ``name``."""
    text = bvh.decode("utf-8", errors="replace")
    with _open_replaced(import_bvh, io.StringIO(text)):
        result = import_bvh.load(
            context,
            f"{name}.bvh",
            # BVH is Y up; the armature object stands in Blender's Z up (the importer's default),
            # and its armature-space data (what the exporter writes) stays the file's.
            global_matrix=axis_conversion(from_forward="-Z", from_up="Y").to_4x4(),
            update_scene_fps=True,
            update_scene_duration=True,
        )
    if "FINISHED" not in result:
        raise ValueError(f"{name}: Blender could not import the BVH")
    obj = context.view_layer.objects.active
    obj.name = name
    if obj.animation_data and obj.animation_data.action:
        obj.animation_data.action.name = name
    return obj
