"""Library admin: uploads and removals are visible in later searches; reloads drop nothing."""

from __future__ import annotations

import threading
from pathlib import Path

import httpx

from motion.sample_data import generate_library
from tests.support.servers import LiveServer


def _search(client: httpx.Client, path: Path, **params: object) -> dict[str, object]:
    with path.open("rb") as fh:
        response = client.post("/v1/search", params=params, files={"file": (path.name, fh)})
    assert response.status_code == 200, response.text
    body: dict[str, object] = response.json()
    return body


def test_added_clips_are_found_and_removed_ones_are_not(live: LiveServer, tmp_path: Path) -> None:
    generate_library(tmp_path / "new", clips_per_class=1, seed=99)
    new_clip = tmp_path / "new" / "punch_00.bvh"
    with live.client("all") as client:
        before = client.get("/v1/index").json()["clips"]
        with new_clip.open("rb") as a, (tmp_path / "new" / "jump_00.bvh").open("rb") as b:
            added = client.post(
                "/v1/clips",
                params={"label": "punch-new", "tag": ["uploaded"]},
                files=[("files", ("punch_00.bvh", a)), ("files", ("jump_00.bvh", b))],
            )
        assert added.status_code == 201, added.text
        body = added.json()
        assert len(body["added"]) == 2 and body["duplicates"] == [] and body["skipped"] == []
        new_ids = [c["id"] for c in body["added"]]
        assert {c["label"] for c in body["added"]} == {"punch-new"}
        assert all(c["tags"] == ["uploaded"] for c in body["added"])
        shown = body["added"][0]["source_path"]  # relative to the data folder
        assert shown.startswith("library/") and (live.settings.data_dir / shown).is_file()
        info = client.get("/v1/index").json()
        assert info["clips"] == before + 2

        found = _search(client, new_clip, k=1)
        assert found["results"][0]["id"] in new_ids  # type: ignore[index]

        with new_clip.open("rb") as copy:
            dup = client.post("/v1/clips", files=[("files", ("copy.bvh", copy))]).json()
        assert dup["added"] == [] and dup["duplicates"][0]["existing_id"] in new_ids

        removed = client.post("/v1/clips/remove", json={"ids": new_ids[1:]})
        assert removed.status_code == 200 and removed.json()["removed"] == new_ids[1:]
        gone = client.delete(f"/v1/clips/{new_ids[0]}")
        assert gone.status_code == 200 and gone.json()["clips"] == before
        after = _search(client, new_clip, k=5)
        assert not set(new_ids) & {r["id"] for r in after["results"]}  # type: ignore[union-attr]
        again = client.delete(f"/v1/clips/{new_ids[0]}")
        assert again.status_code == 404 and again.json()["error"] == "ClipNotFound"


def test_bad_uploads_are_refused_without_touching_the_index(live: LiveServer) -> None:
    with live.client("all") as client:
        before = client.get("/v1/index").json()
        bad_name = client.post("/v1/clips", files=[("files", ("x.exe", b"MZ"))])
        junk = client.post("/v1/clips", files=[("files", ("junk.bvh", b"not a bvh"))])
        none = client.post("/v1/clips", data={"other": "1"}, files=[("x", ("a.bvh", b""))])
        after = client.get("/v1/index").json()
    assert bad_name.status_code == 400 and "unsupported extension" in bad_name.json()["detail"]
    assert junk.status_code == 201 and junk.json()["added"] == []
    assert "junk.bvh" in junk.json()["skipped"][0]["file"]
    assert none.status_code == 400
    assert after["clips"] == before["clips"]


def test_reload_while_searching_drops_no_request(live: LiveServer) -> None:
    query = live.library / "run_01.bvh"
    errors: list[str] = []
    done = threading.Event()

    def searcher() -> None:
        with live.client("search") as client:
            while not done.is_set():
                with query.open("rb") as fh:
                    r = client.post("/v1/search", params={"k": 3}, files={"file": ("q.bvh", fh)})
                if r.status_code != 200:
                    errors.append(r.text)

    threads = [threading.Thread(target=searcher) for _ in range(3)]
    for t in threads:
        t.start()
    with live.client("admin") as client:
        generations = [client.post("/v1/index/reload").json()["generation"] for _ in range(8)]
    done.set()
    for t in threads:
        t.join()
    assert errors == []
    assert generations == sorted(generations) and len(set(generations)) == 8
