"""The viewer's three.js route reads the node_modules the settings name (the image's layout)."""

from __future__ import annotations

from pathlib import Path

from tests.support.servers import serving


def test_three_comes_from_the_configured_node_modules_or_is_not_ready(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    three = tmp_path / "modules" / "three"
    (three / "build").mkdir(parents=True)
    (three / "package.json").write_text('{"name": "three"}', encoding="utf-8")
    (three / "build" / "three.module.js").write_text("export const REVISION = 't';\n")
    url = "/viewer/vendor/three/build/three.module.js"
    modules = tmp_path / "modules"
    with serving(sample_library, tmp_path / "a", node_modules=modules) as a, a.client() as client:
        got = client.get(url)
        assert got.status_code == 200 and "REVISION = 't'" in got.text
    none = tmp_path / "none"
    with serving(sample_library, tmp_path / "b", node_modules=none) as b, b.client() as client:
        missing = client.get(url)
        assert missing.status_code == 503 and missing.json()["error"] == "NotReady"
        assert "npm ci" in missing.json()["detail"]
