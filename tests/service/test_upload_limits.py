"""One frame limit for every route that takes a motion; a refused file leaves nothing on disk."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.servers import LiveServer, serving

MAX_FRAMES = 300


@pytest.fixture(scope="module")
def limited(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    root = Path(tmp_path_factory.mktemp("limited"))
    with serving(sample_library, root, max_query_frames=MAX_FRAMES) as server:
        yield server


def longer(bvh: Path, frames: int) -> bytes:
    """The clip with its motion repeated to ``frames`` frames."""
    head, _, motion = bvh.read_text().partition("MOTION")
    lines = motion.strip().splitlines()
    body = [line for line in lines[2:] if line.strip()]
    repeated = (body * (frames // len(body) + 1))[:frames]
    return f"{head}MOTION\nFrames: {frames}\n{lines[1]}\n" + "\n".join(repeated) + "\n"


def stored(server: LiveServer) -> list[Path]:
    folder = server.settings.data_dir / "library"
    return sorted(p for p in folder.rglob("*") if p.is_file()) if folder.exists() else []


@pytest.mark.parametrize(
    ("path", "scope"),
    [
        ("/v1/search", "search"),
        ("/v1/search/variants", "all"),
        ("/v1/clips", "ingest"),
        ("/v1/uploads", "jobs"),
    ],
)
def test_a_clip_over_the_frame_limit_is_413_everywhere(
    limited: LiveServer, path: str, scope: str
) -> None:
    data = longer(limited.library / "walk_00.bvh", MAX_FRAMES + 100).encode()
    before = stored(limited)
    part = "file" if path.startswith("/v1/search") else "files"
    with limited.client(scope) as client:
        response = client.post(path, files={part: ("long.bvh", data)})
    assert response.status_code == 413, response.text
    body = response.json()
    assert body["error"] == "LimitExceeded" and f"{MAX_FRAMES + 100} frames" in body["detail"]
    assert stored(limited) == before
    assert not (limited.settings.data_dir / "uploads").exists() or not any(
        p.is_file() for p in (limited.settings.data_dir / "uploads").rglob("*")
    )


def test_a_clip_at_the_limit_is_stored(limited: LiveServer) -> None:
    data = longer(limited.library / "wave_00.bvh", MAX_FRAMES).encode()
    with limited.client("ingest") as client:
        response = client.post("/v1/clips", files={"files": ("at_limit.bvh", data)})
    assert response.status_code == 201, response.text
    assert len(response.json()["added"]) == 1


def test_a_skipped_file_leaves_nothing_on_disk(limited: LiveServer) -> None:
    before = stored(limited)
    with limited.client("ingest") as client:
        response = client.post("/v1/clips", files={"files": ("junk.bvh", b"HIERARCHY\nnonsense\n")})
    assert response.status_code == 201, response.text
    assert [s["file"] for s in response.json()["skipped"]] and not response.json()["added"]
    assert stored(limited) == before
