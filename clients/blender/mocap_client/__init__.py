"""mocap-service client for Blender: find similar motions, import them, make variants.

Install the zip that ``clients/blender/build_zip.py`` writes (Edit → Preferences → Add-ons →
Install…), then open the 3D view's sidebar (N), tab "Mocap" (docs/blender.md).
"""

from __future__ import annotations

import bpy

from . import operators, panel

bl_info = {
    "name": "mocap-service client",
    "author": "mocap-service",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D View > Sidebar > Mocap",
    "description": "Find similar clips in a mocap-service library, import them, make variants",
    "category": "Animation",
}

_CLASSES = (*panel.CLASSES, *operators.CLASSES)


def register() -> None:
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.mocap = bpy.props.PointerProperty(type=panel.MocapSettings)


def unregister() -> None:
    del bpy.types.Scene.mocap
    for cls in reversed(_CLASSES):
        bpy.utils.unregister_class(cls)
