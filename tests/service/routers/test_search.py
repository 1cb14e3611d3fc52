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


def test_the_json_bodys_own_body_part_takes_precedence(live: LiveServer) -> None:
    records = kinect_records(live.library / "squat_01.bvh")
    with live.client("search") as client:
        legs = client.post("/v1/search", json={"frames": records, "k": 3, "body": "legs"})
        over = client.post(
            "/v1/search", params={"body": "arms"}, json={"frames": records, "body": "legs"}
        )
        weights = client.post(
            "/v1/search",
            json={"frames": records, "k": 3, "body": {"KneeLeft": 1, "KneeRight": 0.5}},
        )
        whole = client.post(
            "/v1/search", params={"body": "arms"}, json={"frames": records, "body": "whole"}
        )
        plain = client.post("/v1/search", json={"frames": records})
        unset = client.post(
            "/v1/search", params={"body": "arms"}, json={"frames": records, "body": None}
        )
    for response in (legs, over, weights, whole, plain, unset):
        assert response.status_code == 200, response.text
    assert legs.json()["query"]["body"]["name"] == "legs"
    assert legs.json()["results"][0]["label"] == "squat"
    assert over.json()["query"]["body"]["name"] == "legs"
    assert over.json()["results"][:3] == legs.json()["results"]
    assert weights.json()["query"]["body"]["weights"] == {"KneeLeft": 1.0, "KneeRight": 0.5}
    assert "body" not in whole.json()["query"]
    assert whole.json()["results"] == plain.json()["results"]
    assert unset.json()["query"]["body"]["name"] == "arms"  # null: the query parameter's


def test_bad_body_parts_in_the_json_body_are_typed_422s(live: LiveServer) -> None:
    records = kinect_records(live.library / "squat_01.bvh")
    cases: list[tuple[object, str]] = [
        ("torso", "UnknownBodyPart"),
        ({"Tail": 1}, "UnknownJoint"),
        ("Tail=1", "UnknownJoint"),
        ({"HandRight": 2}, "BodyWeight"),
        ({"HandRight": 0}, "EmptyBody"),
        ({}, "EmptyBody"),
        (["arms"], "InvalidRequest"),
        ({"HandRight": "high"}, "InvalidRequest"),
        ("x" * 1001, "InvalidRequest"),
    ]
    with live.client("search") as client:
        for value, kind in cases:
            response = client.post("/v1/search", json={"frames": records, "body": value})
            assert response.status_code == 422, (value, response.text)
            assert response.json()["error"] == kind, value
            assert response.json()["detail"]
        stpm = client.post("/v1/search", json={"frames": records, "body": "arms", "method": "stpm"})
    assert stpm.status_code == 422 and stpm.json()["error"] == "BodyMethod"


def test_similar_clips_by_a_part_of_the_body(live: LiveServer) -> None:
    with live.client("search") as client:
        page = client.get("/v1/clips", params={"label": "wave", "limit": 1}).json()
        clip_id = page["items"][0]["id"]
        arms = client.get(f"/v1/clips/{clip_id}/similar", params={"k": 3, "body": "arms"})
        weights = client.get(
            f"/v1/clips/{clip_id}/similar", params={"k": 3, "body": "HandRight=1,ElbowRight=0.5"}
        )
        whole = client.get(f"/v1/clips/{clip_id}/similar", params={"k": 3, "body": "whole"})
        plain = client.get(f"/v1/clips/{clip_id}/similar", params={"k": 3})
        bad = {
            value: client.get(f"/v1/clips/{clip_id}/similar", params={"body": value})
            for value in ("torso", "Tail=1", "HandRight=2", "HandRight=0")
        }
        stpm = client.get(f"/v1/clips/{clip_id}/similar", params={"body": "arms", "method": "stpm"})
        missing = client.get("/v1/clips/999999/similar", params={"body": "torso"})
    assert arms.status_code == 200, arms.text
    assert arms.json()["query"]["body"]["name"] == "arms"
    assert arms.json()["query"]["id"] == clip_id
    assert clip_id not in {r["id"] for r in arms.json()["results"]}
    assert arms.json()["results"][0]["label"] == "wave"
    assert arms.json()["results"] != plain.json()["results"]
    assert weights.json()["query"]["body"]["weights"] == {"ElbowRight": 0.5, "HandRight": 1.0}
    assert "body" not in whole.json()["query"]
    assert whole.json()["results"] == plain.json()["results"]
    kinds = {value: response.json()["error"] for value, response in bad.items()}
    assert kinds == {
        "torso": "UnknownBodyPart",
        "Tail=1": "UnknownJoint",
        "HandRight=2": "BodyWeight",
        "HandRight=0": "EmptyBody",
    }
    assert all(r.status_code == 422 and r.json()["detail"] for r in bad.values())
    assert stpm.status_code == 422 and stpm.json()["error"] == "BodyMethod"
    assert missing.status_code == 422 and missing.json()["error"] == "UnknownBodyPart"


def test_subsequence_search_says_where_in_each_clip(live: LiveServer) -> None:
    records = kinect_records(live.library / "wave_01.bvh")
    first_third = records[: len(records) // 3]
    with live.client("search") as client:
        by_body = client.post(
            "/v1/search", json={"frames": first_third, "k": 3, "subsequence": True}
        )
        by_param = client.post(
            "/v1/search", params={"subsequence": "true"}, json={"frames": first_third, "k": 3}
        )
        overruled = client.post(
            "/v1/search",
            params={"subsequence": "true"},
            json={"frames": first_third, "k": 3, "subsequence": False},
        )
        whole_method = client.post(
            "/v1/search", json={"frames": first_third, "method": "stpm", "subsequence": True}
        )
        not_a_bool = client.post("/v1/search", json={"frames": first_third, "subsequence": "yes"})
    for response in (by_body, by_param):
        assert response.status_code == 200, response.text
        body = response.json()
        assert body["query"]["subsequence"] is True
        for hit in body["results"]:
            assert 0.0 <= hit["start_s"] < hit["end_s"] <= hit["duration_s"] + 1e-6
    assert by_body.json()["results"] == by_param.json()["results"]
    assert overruled.status_code == 200
    assert all(hit["start_s"] is None is hit["end_s"] for hit in overruled.json()["results"])
    assert "subsequence" not in overruled.json()["query"]
    assert whole_method.status_code == 422
    assert whole_method.json()["error"] == "SubsequenceMethod"
    assert not_a_bool.status_code == 422 and not_a_bool.json()["error"] == "InvalidRequest"


def test_similar_clips_by_subsequence(live: LiveServer) -> None:
    with live.client("search") as client:
        page = client.get("/v1/clips", params={"label": "walk", "limit": 1}).json()
        clip_id = page["items"][0]["id"]
        response = client.get(
            f"/v1/clips/{clip_id}/similar", params={"k": 3, "subsequence": "true"}
        )
        bad = client.get(
            f"/v1/clips/{clip_id}/similar",
            params={"subsequence": "true", "method": "bag-of-codes"},
        )
    assert response.status_code == 200, response.text
    hits = response.json()["results"]
    assert len(hits) == 3 and all(h["id"] != clip_id and "end_s" in h for h in hits)
    assert bad.status_code == 422 and bad.json()["error"] == "SubsequenceMethod"
