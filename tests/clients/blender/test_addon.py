"""The Blender add-on, installed from its zip into Debian's Blender (headless), on a live server:
find similar, import a result, make variants. Needs ``blender`` (``.ci/run`` installs it)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from tests.support.servers import LiveServer
from tests.viewer.shared import training_clips

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(ROOT / "clients" / "blender"))
from build_zip import build  # noqa: E402


def blender() -> str:
    found = shutil.which("blender")
    assert found, "the add-on test needs Debian's blender: apt-get install blender (.ci/run does)"
    return found


def test_zip_holds_the_add_on(tmp_path: Path) -> None:
    import zipfile

    names = zipfile.ZipFile(build(tmp_path / "addon.zip")).namelist()
    assert "mocap_client/__init__.py" in names and "mocap_client/bvh_io.py" in names


def test_find_import_and_make_variants_in_blender(
    viewer_server: LiveServer, tmp_path: Path
) -> None:
    addon = build(tmp_path / "mocap_client.zip")
    train = training_clips(tmp_path / "train")
    report = tmp_path / "report.json"
    env = {**os.environ, "BLENDER_USER_SCRIPTS": str(tmp_path / "scripts")}
    run = subprocess.run(
        [
            blender(), "-b", "--factory-startup", "--python", str(HERE / "drive_addon.py"), "--",
            str(addon), viewer_server.url, viewer_server.keys["all"],
            str(viewer_server.library / "kick_00.bvh"), str(train[0]), str(train[1]), str(report),
        ],
        capture_output=True, text=True, timeout=600, env=env,
    )  # fmt: skip
    assert report.exists(), run.stdout[-3000:] + run.stderr[-3000:]
    seen = json.loads(report.read_text())
    assert run.returncode == 0 and "error" not in seen, seen.get("error") or run.stderr[-3000:]
    assert seen["find"] == ["FINISHED"] and len(seen["results"]) == 3
    assert seen["results"][0]["label"] == "kick", seen["results"]
    assert seen["import"] == ["FINISHED"] and seen["imported"]["fcurves"] > 0
    assert seen["variants_op"] == ["FINISHED"] and "succeeded" in seen["job_state"]
    assert seen["variants"] == ["mocap_variant_000", "mocap_variant_001"]
