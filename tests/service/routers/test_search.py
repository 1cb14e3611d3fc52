"""POST /v1/search and GET /v1/clips/{id}/similar through a real uvicorn on loopback."""

from __future__ import annotations

from pathlib import Path

import httpx

from tests.support.servers import LiveServer, kinect_records


def _upload(live: LiveServer, path: Path, **params: object) -> httpx.Response:
    with live.client("search") as client, path.open("rb") as fh:
        return client.post("/v1/search", params=params, files={"file": (path.name, fh)})


def test_search_by_bvh_upload_finds_the_clip_and_its_class(live: LiveServer) -> None:
    response = _upload(live, live.library / "kick_02.bvh", k=4)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["method"] == "embed+band-dtw" and body["k"] == 4
    results = body["results"]
    assert [r["rank"] for r in results] == [1, 2, 3, 4]
    assert results[0]["source_path"].endswith("kick_02.bvh")
    assert results[0]["score"] <= results[1]["score"]
    assert results[0]["label"] == "kick"
    assert body["query"]["name"] == "kick_02.bvh" and body["query"]["frames"] > 0
    assert {"read_ms", "encode_ms", "total_ms"} <= set(body["timings_ms"])


def test_search_with_filters_and_method(live: LiveServer) -> None:
    response = _upload(live, live.library / "walk_01.bvh", k=10, label="run", method="stpm")
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["method"] == "stpm"
    assert body["results"] and {r["label"] for r in body["results"]} == {"run"}
    bad = _upload(live, live.library / "walk_01.bvh", method="nope")
    assert bad.status_code == 422 and bad.json()["error"] == "InvalidRequest"
    assert "embed+band-dtw" in str(bad.json()["detail"])


def test_search_by_kinect_frames_as_json(live: LiveServer) -> None:
    records = kinect_records(live.library / "squat_01.bvh")
    with live.client("search") as client:
        response = client.post("/v1/search", json={"frames": records, "k": 3})
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["k"] == 3 and len(body["results"]) == 3
    assert body["results"][0]["label"] == "squat"
    assert body["query"]["frames"] == len(records)


def test_search_by_id_excludes_the_clip_itself(live: LiveServer) -> None:
    with live.client("search") as client:
        page = client.get("/v1/clips", params={"label": "jump", "limit": 1}).json()
        clip_id = page["items"][0]["id"]
        response = client.get(f"/v1/clips/{clip_id}/similar", params={"k": 3})
        missing = client.get("/v1/clips/999999/similar")
    assert response.status_code == 200, response.text
    results = response.json()["results"]
    assert clip_id not in {r["id"] for r in results}
    assert results[0]["label"] == "jump"
    assert missing.status_code == 404 and missing.json()["error"] == "ClipNotFound"


def test_unsupported_content_type_is_415(live: LiveServer) -> None:
    with live.client("search") as client:
        response = client.post(
            "/v1/search", content=b"hello", headers={"content-type": "text/plain"}
        )
    assert response.status_code == 415
    assert response.json()["error"] == "UnsupportedMediaType"


def test_search_by_a_part_of_the_body(live: LiveServer) -> None:
    response = _upload(live, live.library / "clap_01.bvh", k=3, body="arms")
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["query"]["body"]["name"] == "arms"
    assert set(body["query"]["body"]["weights"]) == {
        f"{j}{s}" for j in ("Elbow", "Wrist", "Hand") for s in ("Left", "Right")
    }
    assert body["results"][0]["source_path"].endswith("clap_01.bvh")
    weights = _upload(live, live.library / "clap_01.bvh", k=3, body="HandRight=1,HandLeft=0.5")
    assert weights.status_code == 200, weights.text
    assert weights.json()["query"]["body"]["weights"] == {"HandLeft": 0.5, "HandRight": 1.0}
    whole = _upload(live, live.library / "clap_01.bvh", k=3, body="whole").json()
    plain = _upload(live, live.library / "clap_01.bvh", k=3).json()
    assert "body" not in whole["query"]
    assert [(r["id"], r["score"]) for r in whole["results"]] == [
        (r["id"], r["score"]) for r in plain["results"]
    ]
    records = kinect_records(live.library / "squat_01.bvh")
    with live.client("search") as client:
        frames = client.post("/v1/search", params={"body": "legs"}, json={"frames": records})
    assert frames.status_code == 200, frames.text
    assert frames.json()["query"]["body"]["name"] == "legs"
    assert frames.json()["results"][0]["label"] == "squat"


def test_bad_body_parts_are_typed_422s(live: LiveServer) -> None:
    cases = {
        "torso": "UnknownBodyPart",
        "Tail=1": "UnknownJoint",
        "HandRight=2": "BodyWeight",
        "HandRight=0": "EmptyBody",
    }
    for value, kind in cases.items():
        response = _upload(live, live.library / "clap_01.bvh", body=value)
        assert response.status_code == 422, response.text
        assert response.json()["error"] == kind
        assert response.json()["detail"]
    stpm = _upload(live, live.library / "clap_01.bvh", body="arms", method="stpm")
    assert stpm.status_code == 422 and stpm.json()["error"] == "BodyMethod"
    with live.client("search") as client:
        frames = client.post(
            "/v1/search",
            params={"body": "wings"},
            json={"frames": kinect_records(live.library / "squat_01.bvh")},
        )
    assert frames.status_code == 422 and frames.json()["error"] == "UnknownBodyPart"
