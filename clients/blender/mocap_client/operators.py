"""The panel's operators: find similar, import a result, make variants."""

from __future__ import annotations

from typing import Any, ClassVar

import bpy

from . import bvh_io
from .api import ApiError, Client


def _client(context: Any) -> Client:
    settings = context.scene.mocap
    return Client(settings.server_url, settings.api_key)


def _armature_with_action(obj: Any) -> bool:
    return bool(
        obj is not None
        and obj.type == "ARMATURE"
        and obj.animation_data is not None
        and obj.animation_data.action is not None
    )


class MOCAP_OT_find_similar(bpy.types.Operator):  # noqa: N801 (Blender's naming)
    """Send the active armature's action (as BVH) to /v1/search and list the results"""

    bl_idname = "mocap.find_similar"
    bl_label = "Find similar"

    @classmethod
    def poll(cls, context: Any) -> bool:
        return _armature_with_action(context.active_object)

    def execute(self, context: Any) -> set[str]:
        settings = context.scene.mocap
        obj = context.active_object
        try:
            bvh = bvh_io.export_action(context, obj)
            body = _client(context).search(bvh, name=f"{obj.name}.bvh", k=settings.k)
        except (ApiError, ValueError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        settings.results.clear()
        for hit in body["results"]:
            item = settings.results.add()
            item.clip_id = int(hit["id"])
            item.label = hit.get("label") or ""
            item.score = float(hit["score"])
            item.source = hit.get("source_path") or ""
        self.report({"INFO"}, f"{len(body['results'])} clips like {obj.name}")
        return {"FINISHED"}


class MOCAP_OT_import_result(bpy.types.Operator):  # noqa: N801 (Blender's naming)
    """Import a library clip (a search result) as an armature with its action"""

    bl_idname = "mocap.import_result"
    bl_label = "Import"
    bl_options: ClassVar[set[str]] = {"REGISTER", "UNDO"}

    clip_id: bpy.props.IntProperty(name="Clip", min=0)  # type: ignore[valid-type]

    def execute(self, context: Any) -> set[str]:
        try:
            bvh = _client(context).clip_bvh(self.clip_id)
            obj = bvh_io.import_action(context, bvh, f"mocap_clip_{self.clip_id}")
        except (ApiError, ValueError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"imported clip {self.clip_id} as {obj.name}")
        return {"FINISHED"}


class MOCAP_OT_make_variants(bpy.types.Operator):  # noqa: N801 (Blender's naming)
    """Submit a synthesis job from the selected armatures' actions and import the variants"""

    bl_idname = "mocap.make_variants"
    bl_label = "Make variants"
    bl_options: ClassVar[set[str]] = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context: Any) -> bool:
        return sum(_armature_with_action(o) for o in context.selected_objects) >= 2

    def execute(self, context: Any) -> set[str]:
        settings = context.scene.mocap
        sources = [o for o in context.selected_objects if _armature_with_action(o)]
        client = _client(context)
        try:
            files = [(f"{o.name}.bvh", bvh_io.export_action(context, o)) for o in sources]
            uploads = client.upload(files)
            job = client.submit_synthesis(
                uploads, variants=settings.variants, seconds=settings.seconds, seed=settings.seed
            )
            settings.job_state = f"job {job['id'][:8]}: {job['status']}"
            done = client.wait(job["id"])
            settings.job_state = f"job {job['id'][:8]}: {done['status']}"
            if done["status"] != "succeeded":
                raise ApiError(0, "JobFailed", done.get("error") or done["status"])
            names = sorted(n for n in done["result_files"] if n.endswith(".bvh"))
            for name in names:
                data = client.result_file(job["id"], name)
                bvh_io.import_action(context, data, f"mocap_{name[: -len('.bvh')]}")
        except (ApiError, ValueError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"imported {len(names)} variants")
        return {"FINISHED"}


CLASSES = (MOCAP_OT_find_similar, MOCAP_OT_import_result, MOCAP_OT_make_variants)
