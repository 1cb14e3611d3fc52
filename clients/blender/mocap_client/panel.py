"""The settings stored on the scene, and the panel in the 3D view's sidebar (tab "Mocap")."""

from __future__ import annotations

from typing import Any

import bpy


class MocapResult(bpy.types.PropertyGroup):
    clip_id: bpy.props.IntProperty()  # type: ignore[valid-type]
    label: bpy.props.StringProperty()  # type: ignore[valid-type]
    score: bpy.props.FloatProperty()  # type: ignore[valid-type]
    source: bpy.props.StringProperty()  # type: ignore[valid-type]


class MocapSettings(bpy.types.PropertyGroup):
    server_url: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Server", default="http://127.0.0.1:8000"
    )
    api_key: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="API key", subtype="PASSWORD", options={"SKIP_SAVE"}
    )
    k: bpy.props.IntProperty(name="Results", default=10, min=1, max=100)  # type: ignore[valid-type]
    variants: bpy.props.IntProperty(name="Variants", default=3, min=1, max=50)  # type: ignore[valid-type]
    seconds: bpy.props.FloatProperty(name="Seconds", default=3.0, min=0.5, max=60.0)  # type: ignore[valid-type]
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0)  # type: ignore[valid-type]
    results: bpy.props.CollectionProperty(type=MocapResult)  # type: ignore[valid-type]
    job_state: bpy.props.StringProperty()  # type: ignore[valid-type]


class MOCAP_PT_panel(bpy.types.Panel):  # noqa: N801 (Blender's naming)
    bl_label = "Motion library"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Mocap"

    def draw(self, context: Any) -> None:
        settings = context.scene.mocap
        layout = self.layout
        layout.prop(settings, "server_url")
        layout.prop(settings, "api_key")
        row = layout.row()
        row.prop(settings, "k")
        row.operator("mocap.find_similar")
        for result in settings.results:
            row = layout.row()
            row.label(text=f"{result.label or '?'} #{result.clip_id}  {result.score:.2f}")
            row.operator("mocap.import_result").clip_id = result.clip_id
        box = layout.box()
        box.prop(settings, "variants")
        box.prop(settings, "seconds")
        box.prop(settings, "seed")
        box.operator("mocap.make_variants")
        if settings.job_state:
            box.label(text=settings.job_state)


CLASSES = (MocapResult, MocapSettings, MOCAP_PT_panel)
