"""Run inside Blender (``blender -b --factory-startup --python drive_addon.py -- ARGS``).

Installs the add-on from its zip, then, against a live server: imports a library clip and
"Find similar"s it, "Import"s the best result, and "Make variants" from two selected actions.
Writes what it saw as JSON to REPORT; exits 1 (with the traceback) when a step fails.
ARGS: ZIP URL KEY QUERY.bvh TRAIN1.bvh TRAIN2.bvh REPORT.json
"""

import json
import sys
import traceback
from pathlib import Path

import addon_utils
import bpy


def main(argv: list[str]) -> dict:
    zip_path, url, key, query, train_a, train_b = argv[:6]
    bpy.ops.preferences.addon_install(filepath=zip_path)
    addon_utils.enable("mocap_client", default_set=True, handle_error=None)
    from mocap_client import bvh_io

    scene = bpy.context.scene
    scene.mocap.server_url = url
    scene.mocap.api_key = key
    scene.mocap.k = 3
    report: dict = {}

    # Find similar: the active armature's action, exported in memory, to /v1/search.
    obj = bvh_io.import_action(bpy.context, Path(query).read_bytes(), "query")
    bpy.context.view_layer.objects.active = obj
    report["find"] = list(bpy.ops.mocap.find_similar())
    report["results"] = [
        {"clip_id": r.clip_id, "label": r.label, "score": r.score} for r in scene.mocap.results
    ]

    # Import: the best result as a new armature with its action.
    best = scene.mocap.results[0].clip_id
    report["import"] = list(bpy.ops.mocap.import_result(clip_id=best))
    imported = bpy.data.objects[f"mocap_clip_{best}"]
    action = imported.animation_data.action
    report["imported"] = {
        "name": imported.name,
        "action": action.name,
        "frames": list(action.frame_range),
        "fcurves": len(action.fcurves),
    }

    # Make variants: two selected actions on one skeleton → a synthesis job → imported variants.
    sources = [
        bvh_io.import_action(bpy.context, Path(p).read_bytes(), Path(p).stem)
        for p in (train_a, train_b)
    ]
    for o in bpy.context.view_layer.objects:
        o.select_set(o in sources)
    bpy.context.view_layer.objects.active = sources[0]
    scene.mocap.variants = 2
    scene.mocap.seconds = 1.0
    report["variants_op"] = list(bpy.ops.mocap.make_variants())
    report["job_state"] = scene.mocap.job_state
    report["variants"] = sorted(
        {"name": o.name, "fcurves": len(o.animation_data.action.fcurves)}["name"]
        for o in bpy.data.objects
        if o.name.startswith("mocap_variant_")
    )
    return report


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :]
    try:
        out = main(args)
        code = 0
    except Exception:
        out = {"error": traceback.format_exc()}
        code = 1
    Path(args[6]).write_text(json.dumps(out, indent=1))
    sys.exit(code)
