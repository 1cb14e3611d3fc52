"""No response shows an absolute server path: paths are relative to the data folder or library."""

from __future__ import annotations

from pathlib import Path

import pytest

from service.paths import public_path, public_text
from tests.support.servers import LiveServer


def test_public_path_rules(tmp_path: Path) -> None:
    data, library = tmp_path / "data", tmp_path / "lib"
    roots = (data, library)
    assert public_path(data / "library" / "ab" / "x.bvh", roots=roots) == "library/ab/x.bvh"
    assert public_path(library / "walk" / "w.bvh", roots=roots) == "walk/w.bvh"
    assert public_path("/elsewhere/deep/clip.bvh", roots=roots) == "clip.bvh"
    assert public_path("var/sample/wave_03.bvh", roots=roots) == "var/sample/wave_03.bvh"
    message = f"{data}/library/ab/x.bvh:3: expected 'ROOT'"
    assert public_text(message, path=data / "library/ab/x.bvh", roots=roots) == (
        "library/ab/x.bvh:3: expected 'ROOT'"
    )


@pytest.fixture
def server_root(live: LiveServer) -> str:
    return str(live.settings.data_dir.parent)


def test_responses_hold_no_server_path(live: LiveServer, server_root: str) -> None:
    clip = (live.library / "jump_01.bvh").read_bytes()
    with live.client() as client:
        texts = [client.get("/v1/index").text]
        added = client.post("/v1/clips", files={"files": ("mine.bvh", clip + b"\n")})
        assert added.status_code == 201, added.text
        (record,) = added.json()["added"]
        assert record["source_path"].startswith("library/") and record["source_path"].endswith(
            "/mine.bvh"
        )
        junk = client.post("/v1/clips", files={"files": ("junk.bvh", b"HIERARCHY\nnonsense\n")})
        texts += [added.text, junk.text]
        texts.append(client.get("/v1/clips", params={"limit": 1000}).text)
        texts.append(client.get(f"/v1/clips/{record['id']}").text)
        texts.append(client.get(f"/v1/clips/{record['id']}/similar").text)
        texts.append(client.post("/v1/search", files={"file": ("q.bvh", clip)}).text)
        client.delete(f"/v1/clips/{record['id']}")
    assert junk.json()["skipped"][0]["file"].startswith("library/")
    for text in texts:
        assert server_root not in text and str(live.library) not in text, text[:400]
