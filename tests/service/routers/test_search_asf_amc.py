"""POST /v1/search with an AMC file and its ASF skeleton, through a real uvicorn on loopback."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from motion.formats.asf_amc import DEFAULT_FPS, write_asf_amc
from motion.formats.bvh import read_bvh
from tests.support.asf_amc import at_rate
from tests.support.servers import LiveServer


@pytest.fixture(scope="module")
def kick_amc(live: LiveServer, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """``kick_02.bvh`` of the sample library as ``kick.asf`` and ``kick_02.amc`` at 120 fps."""
    folder = tmp_path_factory.mktemp("asf-amc")
    clip = at_rate(read_bvh(live.library / "kick_02.bvh"), DEFAULT_FPS)
    return write_asf_amc(clip, folder / "kick.asf", folder / "kick_02.amc")


def _search(
    live: LiveServer, files: dict[str, tuple[str, bytes]], **params: object
) -> httpx.Response:
    with live.client("search") as client:
        return client.post("/v1/search", params=params, files=files)


def test_an_amc_upload_with_its_skeleton_finds_its_clip(
    live: LiveServer, kick_amc: tuple[Path, Path]
) -> None:
    asf, amc = kick_amc
    files = {"file": (amc.name, amc.read_bytes()), "skeleton": (asf.name, asf.read_bytes())}
    response = _search(live, files, k=4)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["results"][0]["source_path"].endswith("kick_02.bvh")
    assert body["results"][0]["label"] == "kick"
    assert body["query"]["name"] == "kick_02.amc" and body["query"]["skeleton"] == "kick.asf"
    assert body["query"]["fps"] == DEFAULT_FPS


def test_an_amc_upload_without_its_skeleton_is_a_422_naming_the_missing_part(
    live: LiveServer, kick_amc: tuple[Path, Path]
) -> None:
    _, amc = kick_amc
    response = _search(live, {"file": (amc.name, amc.read_bytes())})
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["error"] == "MotionFormat"
    assert body["detail"].startswith("kick_02.amc: ")
    assert "ASF skeleton" in body["detail"] and "'skeleton'" in body["detail"]


def test_a_broken_skeleton_is_a_422_with_its_name_and_line(
    live: LiveServer, kick_amc: tuple[Path, Path]
) -> None:
    asf, amc = kick_amc
    broken = asf.read_text().replace("    dof ", "    dof rq ", 1).encode()
    response = _search(live, {"file": (amc.name, amc.read_bytes()), "skeleton": ("k.asf", broken)})
    assert response.status_code == 422, response.text
    body = response.json()
    line = next(i for i, t in enumerate(broken.decode().splitlines(), 1) if "dof rq" in t)
    assert body["error"] == "MotionFormat" and body["detail"].startswith(f"k.asf:{line}: ")


def test_a_skeleton_part_beside_another_format_is_ignored(live: LiveServer) -> None:
    bvh = live.library / "walk_01.bvh"
    files = {"file": (bvh.name, bvh.read_bytes()), "skeleton": ("x.asf", b"not a skeleton")}
    response = _search(live, files, k=2)
    assert response.status_code == 200, response.text
    assert "skeleton" not in response.json()["query"]


def test_the_skeleton_part_is_documented(live: LiveServer) -> None:
    with live.client() as client:
        schema = client.get("/openapi.json").json()
    body = schema["paths"]["/v1/search"]["post"]["requestBody"]["content"]
    properties = body["multipart/form-data"]["schema"]["properties"]
    assert set(properties) == {"file", "skeleton"}
    assert (
        properties["skeleton"]["format"] == "binary" and "AMC" in properties["file"]["description"]
    )
