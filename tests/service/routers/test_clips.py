"""Clips: paging and filters, metadata, original BVH, normalised motion, filmstrip."""

from __future__ import annotations

from motion.formats.bvh import read_bvh
from tests.support.servers import LiveServer


def test_list_pages_and_filters(live: LiveServer) -> None:
    with live.client("search") as client:
        first = client.get("/v1/clips", params={"limit": 5}).json()
        second = client.get("/v1/clips", params={"limit": 5, "offset": 5}).json()
        walks = client.get("/v1/clips", params={"label": "walk"}).json()
        short = client.get("/v1/clips", params={"max_duration": 0.01}).json()
    assert first["total"] >= 32 and len(first["items"]) == 5
    ids = [c["id"] for c in first["items"] + second["items"]]
    assert ids == sorted(ids) and len(set(ids)) == 10
    assert walks["total"] == 4 and {c["label"] for c in walks["items"]} == {"walk"}
    assert short == {"items": [], "total": 0, "offset": 0, "limit": 100}


def test_one_clip_its_bvh_motion_and_filmstrip(live: LiveServer) -> None:
    with live.client("search") as client:
        clip = client.get("/v1/clips", params={"label": "wave", "limit": 1}).json()["items"][0]
        cid = clip["id"]
        meta = client.get(f"/v1/clips/{cid}").json()
        bvh = client.get(f"/v1/clips/{cid}/bvh")
        motion = client.get(f"/v1/clips/{cid}/motion", params={"stride": 2}).json()
        png = client.get(f"/v1/clips/{cid}/filmstrip.png", params={"panels": 4})
        missing = client.get("/v1/clips/987654")
    assert meta == clip
    assert bvh.status_code == 200 and bvh.text.startswith("HIERARCHY")
    assert bvh.content == (live.library / clip["source_path"]).read_bytes()  # shown by name
    parsed = read_bvh(bvh.content, name="x.bvh")
    assert parsed.n_frames == clip["frames"]
    assert len(motion["joints"]) == 20 and len(motion["frames"]) == (clip["frames"] + 1) // 2
    assert len(motion["frames"][0]) == 20 and len(motion["frames"][0][0]) == 3
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert missing.status_code == 404 and missing.json()["error"] == "ClipNotFound"
    assert "/" not in missing.json()["detail"]  # the bundle's path on the server stays there
