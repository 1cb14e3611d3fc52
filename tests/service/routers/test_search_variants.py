"""POST /v1/search/variants ("more like this") through a real uvicorn on loopback, with its
embedded worker, over the generated library plus six walks of one performer (as `make demo`)."""

from __future__ import annotations

import io
import json
import secrets
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from typer.testing import CliRunner

from indexer.library_build import add_to_index, build_index
from indexer.library_index import read_labels
from mocap_cli.app import app as cli
from motion.formats.bvh import read_bvh
from motion.sample_data import generate_library
from service.errors import TooFewExamplesError
from service.search_variants import VariantsOptions, select_examples
from tests.support.servers import LiveServer, kinect_records, serving, wait_for_jobs
from worker.synthesis.sample_set import write_sample_set

# Small and quick to train and sample: the job's own defaults are k = 10, 5 variants of 5 s.
QUICK = {"k": 4, "variants": 2, "seconds": 1.5}


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[Path]]:
    """The service tests' generated library (one performer per clip) and six walks of one
    performer tagged ``one-performer``; (library folder, index, the six walks)."""
    root = Path(tmp_path_factory.mktemp("variants-lib"))
    generate_library(root / "lib", clips_per_class=4, seed=11)
    labels = read_labels(root / "lib" / "labels.csv", "label")
    build_index([root / "lib"], root / "index", labels=labels, progress=False)
    walks = write_sample_set(root / "walks", label="walk", n=6, seed=7)
    add_to_index(
        walks,
        root / "index",
        labels=dict.fromkeys(walks, "walk"),
        tags=["one-performer"],
        progress=False,
    )
    return root / "lib", root / "index", walks


@pytest.fixture(scope="module")
def live(
    library: tuple[Path, Path, list[Path]], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    lib, index, _ = library
    root = Path(tmp_path_factory.mktemp("variants-server"))
    with serving((lib, index), root, local_worker=True) as server:
        yield server


def _walk_ids(live: LiveServer) -> list[int]:
    with live.client("search") as client:
        page = client.get("/v1/clips", params={"tag": "one-performer", "limit": 50}).json()
    return sorted(item["id"] for item in page["items"])


def _post(
    live: LiveServer, scope: str = "all", *, params: dict[str, Any] | None = None, **kwargs: Any
) -> httpx.Response:
    with live.client(scope) as client:
        return client.post("/v1/search/variants", params=params, **kwargs)


@pytest.mark.slow
def test_a_clip_id_trains_a_job_on_its_closest_clips_of_one_skeleton(live: LiveServer) -> None:
    walks = _walk_ids(live)
    response = _post(live, json={"clip_id": walks[1], **QUICK, "seed": 3})
    assert response.status_code == 202, response.text
    body = response.json()
    job = body["job"]
    assert body["created"] is True and job["kind"] == "synthesis"
    assert body["status_url"] == f"/v1/jobs/{job['id']}"
    assert response.headers["location"] == body["status_url"]
    assert body["result_url"] == f"/v1/jobs/{job['id']}/result"
    examples = body["examples"]
    # the query clip is its own best match; the rest are the same performer's walks
    assert examples[0]["id"] == walks[1] and examples[0]["rank"] == 1
    assert examples[0]["score"] == pytest.approx(0.0, abs=1e-6)
    assert len(examples) == 4 and {e["id"] for e in examples} <= set(walks)
    assert [e["rank"] for e in examples] == sorted(e["rank"] for e in examples)
    assert all(e["label"] == "walk" for e in examples)
    assert body["parameters"]["clip_ids"] == [e["id"] for e in examples]
    assert body["parameters"] | {"clip_ids": None} == {
        "clip_ids": None,
        "uploads": [],
        "variants": 2,
        "seconds": 1.5,
        "seed": 3,
        "loop": False,
    }
    assert body["k"] == 4 and body["candidates"] == 16 and body["group"] == "largest"
    chosen = [g for g in body["skeletons"] if g["chosen"]]
    assert chosen == [body["skeletons"][0]] and chosen[0]["reference"] == walks[1]
    reasons = {p["id"]: p["reason"] for p in body["passed_over"]}
    assert not reasons.keys() & {e["id"] for e in examples}
    assert any(r.startswith("another skeleton") for r in reasons.values())
    assert {"encode_ms", "total_ms", "group_ms"} <= set(body["timings_ms"])

    with live.client() as client:
        [done] = wait_for_jobs(client, [job["id"]], timeout=300)
        assert done["status"] == "succeeded", done
        assert done["result_summary"] == {"variants": 2}
        report = client.get(f"{body['result_url']}", params={"file": "report.json"}).json()
        archive = client.get(body["result_url"])
    assert report["variants"] == ["variant_000.bvh", "variant_001.bvh"]
    assert [Path(p).name for p in report["examples"]] == [
        Path(e["source_path"]).name for e in examples
    ]
    with zipfile.ZipFile(io.BytesIO(archive.content)) as zipped:
        variant = zipped.read("variant_000.bvh")
    clip = read_bvh(variant, name="variant_000.bvh")
    assert clip.n_frames == round(1.5 / clip.frame_time)


def test_an_upload_searches_like_post_search_with_query_parameters(
    live: LiveServer, library: tuple[Path, Path, list[Path]]
) -> None:
    walk = library[2][0]
    with walk.open("rb") as fh:
        response = _post(
            live,
            params={"k": 3, "candidates": 20, "variants": 1, "seconds": 2, "loop": "true"},
            files={"file": (walk.name, fh)},
        )
    assert response.status_code == 202, response.text
    body = response.json()
    assert body["query"]["name"] == walk.name and body["query"]["bytes"] > 0
    assert body["candidates"] == 20 and len(body["examples"]) == 3
    assert {e["id"] for e in body["examples"]} <= set(_walk_ids(live))
    assert body["parameters"]["loop"] is True and body["parameters"]["variants"] == 1
    assert any("beyond k = 3" in p["reason"] for p in body["passed_over"])
    # not run to the end here: the first test does; cancel it so the worker is free
    with live.client() as client:
        assert client.delete(body["status_url"]).status_code == 200


def test_kinect_frames_and_the_best_hit_group(
    live: LiveServer, library: tuple[Path, Path, list[Path]]
) -> None:
    lib, _, walks = library
    frames = kinect_records(walks[2])
    response = _post(live, json={"frames": frames, "fps": 30.0, "group": "best", **QUICK})
    assert response.status_code == 202, response.text
    body = response.json()
    assert body["group"] == "best" and body["query"]["name"] == "frames"
    assert {e["id"] for e in body["examples"]} <= set(_walk_ids(live))
    with live.client() as client:
        assert client.delete(body["status_url"]).status_code == 200
    # a generated walk has a performer of its own: its group is itself alone
    with (lib / "walk_00.bvh").open("rb") as fh:
        alone = _post(live, params={"group": "best", "k": 4}, files={"file": ("w.bvh", fh)})
    with (lib / "walk_00.bvh").open("rb") as fh:
        largest = _post(live, params={"k": 4}, files={"file": ("w.bvh", fh)})
    assert alone.status_code == 422, alone.text
    assert alone.json()["error"] == "TooFewExamples"
    assert "group 'largest' would take the 6" in alone.json()["detail"]
    assert largest.status_code == 202, largest.text
    assert {e["id"] for e in largest.json()["examples"]} <= set(_walk_ids(live))
    with live.client() as client:
        assert client.delete(largest.json()["status_url"]).status_code == 200


def test_body_searches_on_a_part_of_the_body_for_the_examples(
    live: LiveServer, library: tuple[Path, Path, list[Path]]
) -> None:
    """``body`` reaches the search that chooses the examples: their scores are that part's
    distances (as ``/v1/clips/{id}/similar?body=…`` gives them); the JSON body's own part wins
    over the query parameter's, a null one leaves it."""
    walks = _walk_ids(live)
    weights = {"HandRight": 1.0, "ElbowRight": 0.5}
    response = _post(live, params={"body": "legs"}, json={"clip_id": walks[1], "body": weights})
    assert response.status_code == 202, response.text
    body = response.json()
    assert body["query"]["body"] == {"name": "ElbowRight=0.5,HandRight=1", "weights": weights}
    examples = body["examples"]
    assert examples[0]["id"] == walks[1] and examples[0]["score"] == pytest.approx(0.0, abs=1e-6)
    with live.client() as client:
        assert client.delete(body["status_url"]).status_code == 200
        similar = client.get(
            f"/v1/clips/{walks[1]}/similar",
            params={"body": "ElbowRight=0.5,HandRight=1", "k": body["candidates"]},
        ).json()["results"]
        whole = client.get(
            f"/v1/clips/{walks[1]}/similar", params={"k": body["candidates"]}
        ).json()["results"]
    scores = {r["id"]: r["score"] for r in similar}
    for example in examples[1:]:
        assert example["score"] == pytest.approx(scores[example["id"]], rel=1e-9)
    assert [r["score"] for r in whole] != [r["score"] for r in similar]
    # null in the JSON body: the query parameter's part; an upload takes the parameter too
    null = _post(live, params={"body": "arms"}, json={"clip_id": walks[1], "body": None})
    assert null.status_code == 202, null.text
    assert null.json()["query"]["body"]["name"] == "arms"
    walk = library[2][2]
    with walk.open("rb") as fh:
        upload = _post(live, params={"body": "right-arm", "k": 3}, files={"file": (walk.name, fh)})
    assert upload.status_code == 202, upload.text
    assert upload.json()["query"]["body"]["name"] == "right-arm"
    whole_body = _post(live, json={"clip_id": walks[1], "body": "whole"})
    assert whole_body.status_code == 202 and "body" not in whole_body.json()["query"]
    with live.client() as client:
        for done in (null, upload, whole_body):
            assert client.delete(done.json()["status_url"]).status_code == 200


@pytest.mark.parametrize(
    ("params", "body", "kind"),
    [
        ({}, {"body": "torso"}, "UnknownBodyPart"),
        ({"body": "wings"}, {}, "UnknownBodyPart"),
        ({}, {"body": {"Tail": 1.0}}, "UnknownJoint"),
        ({}, {"body": "HandRight=2"}, "BodyWeight"),
        ({}, {"body": {"HandRight": 0.0}}, "EmptyBody"),
        ({}, {"body": "arms", "method": "stpm"}, "BodyMethod"),
        ({"body": "arms", "method": "bag-of-codes"}, {}, "BodyMethod"),
        ({}, {"body": ["arms"]}, "InvalidRequest"),
        ({}, {"body": {"HandRight": "high"}}, "InvalidRequest"),
        ({}, {"subsequence": True}, "SubsequenceVariants"),
        ({"subsequence": "true"}, {}, "SubsequenceVariants"),
        ({}, {"subsequence": "yes"}, "InvalidRequest"),
        ({"subsequence": "maybe"}, {}, "InvalidRequest"),
    ],
)
def test_bad_body_parts_and_subsequence_are_typed_422s(
    live: LiveServer, params: dict[str, Any], body: dict[str, Any], kind: str
) -> None:
    walks = _walk_ids(live)
    response = _post(live, params=params, json={"clip_id": walks[0], **body})
    assert response.status_code == 422, response.text
    assert response.json()["error"] == kind, response.text


def test_a_bad_body_or_subsequence_is_refused_before_the_upload_is_read(live: LiveServer) -> None:
    garbage = {"file": ("x.bvh", b"HIERARCHY\nnope\n")}
    for params, kind in (
        ({"body": "torso"}, "UnknownBodyPart"),
        ({"subsequence": "true"}, "SubsequenceVariants"),
    ):
        response = _post(live, params=params, files=garbage)
        assert response.status_code == 422 and response.json()["error"] == kind, response.text
    refused = _post(live, params={"subsequence": "true"}, files=garbage).json()["detail"]
    assert "whole library clips" in refused and "/v1/search?subsequence=true" in refused
    assert _post(live, files=garbage).json()["error"] == "MotionFormat"


def test_too_few_clips_of_one_skeleton_is_a_typed_422(live: LiveServer) -> None:
    walks = _walk_ids(live)
    # every generated run is a performer of its own
    response = _post(live, json={"clip_id": walks[0], "filters": {"label": "run"}})
    assert response.status_code == 422, response.text
    assert response.json()["error"] == "TooFewExamples"
    assert "share a skeleton" in response.json()["detail"]
    nothing = _post(live, json={"clip_id": walks[0], "filters": {"label": "no-such-label"}})
    assert nothing.status_code == 422 and nothing.json()["error"] == "TooFewExamples"
    assert "no clips" in nothing.json()["detail"]


@pytest.mark.parametrize(
    ("params", "body"),
    [
        ({"k": 1}, {}),
        ({"k": 51}, {}),
        ({}, {"k": 1}),
        ({}, {"k": 0}),
        ({}, {"k": "10"}),
        ({}, {"candidates": 101}),
        ({"candidates": 5, "k": 10}, {}),
        ({}, {"variants": 0}),
        ({}, {"seconds": 0}),
        ({}, {"group": "smallest"}),
        ({}, {"frames": []}),
        ({}, {"unknown": 1}),
    ],
)
def test_bad_parameters_are_422(
    live: LiveServer, params: dict[str, Any], body: dict[str, Any]
) -> None:
    walks = _walk_ids(live)
    payload = {"clip_id": walks[0], **body}
    response = _post(live, params=params, json=payload)
    assert response.status_code == 422, response.text
    assert response.json()["error"] == "InvalidRequest"


def test_neither_or_both_queries_are_422_and_other_bodies_415(live: LiveServer) -> None:
    frames = kinect_records(live.library / "walk_01.bvh")[:5]
    for body in ({}, {"clip_id": 1, "frames": frames}):
        response = _post(live, json=body)
        assert response.status_code == 422 and response.json()["error"] == "InvalidRequest"
        assert "exactly one query" in json.dumps(response.json()["detail"])
    plain = _post(live, content=b"walk", headers={"content-type": "text/plain"})
    assert plain.status_code == 415 and plain.json()["error"] == "UnsupportedMediaType"
    no_file = _post(live, files={"other": ("x.bvh", b"x")})
    assert no_file.status_code == 400 and no_file.json()["error"] == "BadRequest"


def test_unknown_clip_is_404(live: LiveServer) -> None:
    response = _post(live, json={"clip_id": 999_999})
    assert response.status_code == 404, response.text
    assert response.json()["error"] == "ClipNotFound"
    assert response.json()["detail"] == "no clip with id 999999"  # no server path in it


def test_the_key_needs_both_search_and_jobs(live: LiveServer) -> None:
    walks = _walk_ids(live)
    for scope, lacking in (("search", "'jobs'"), ("jobs", "'search'"), ("ingest", "'search'")):
        response = _post(live, scope, json={"clip_id": walks[0]})
        assert response.status_code == 403, response.text
        assert response.json()["error"] == "Forbidden"
        assert lacking in response.json()["detail"]
    ingest = _post(live, "ingest", json={"clip_id": walks[0]})
    assert "'search' and 'jobs' scopes" in ingest.json()["detail"]
    with httpx.Client(base_url=live.url) as anonymous:
        assert anonymous.post("/v1/search/variants", json={"clip_id": 1}).status_code == 401


def test_an_upload_over_the_size_limit_is_refused(live: LiveServer) -> None:
    limit = live.settings.max_upload_bytes
    response = _post(live, files={"file": ("big.bvh", b"x" * (limit + 128 * 1024))})
    assert response.status_code == 413, response.text
    assert response.json()["error"] in {"PayloadTooLarge", "LimitExceeded"}


def test_idempotency_key_returns_the_same_job(live: LiveServer) -> None:
    walks = _walk_ids(live)
    key = {"Idempotency-Key": f"mlt-{secrets.token_hex(4)}"}
    body = {"clip_id": walks[3], **QUICK, "seed": 11}
    first = _post(live, json=body, headers=key)
    again = _post(live, json=body, headers=key)
    clash = _post(live, json={**body, "seed": 12}, headers=key)
    assert first.status_code == 202 and again.status_code == 200, (first.text, again.text)
    assert again.json()["created"] is False
    assert again.json()["job"]["id"] == first.json()["job"]["id"]
    assert clash.status_code == 409 and clash.json()["error"] == "IdempotencyConflict"
    with live.client() as client:
        client.delete(first.json()["status_url"])


def test_the_openapi_document_names_the_route_and_its_body(live: LiveServer) -> None:
    with httpx.Client(base_url=live.url) as client:
        schema = client.get("/openapi.json").json()
    operation = schema["paths"]["/v1/search/variants"]["post"]
    content = operation["requestBody"]["content"]
    assert set(content) == {"multipart/form-data", "application/json"}
    assert "VariantsRequest" in schema["components"]["schemas"]
    assert {"202", "200", "403", "404", "422"} <= set(operation["responses"])
    names = {p["name"] for p in operation["parameters"]}
    assert {"k", "candidates", "variants", "seconds", "seed", "loop", "group"} <= names
    assert {"body", "subsequence"} <= names
    request = schema["components"]["schemas"]["VariantsRequest"]["properties"]
    assert {"body", "subsequence"} <= set(request)


def test_select_examples_groups_by_the_synthesis_skeleton_test(
    library: tuple[Path, Path, list[Path]],
) -> None:
    """The service function on its own: hits of two skeletons, a TRC, a missing file."""
    from indexer.library_index import Hit

    lib, _, walks = library

    def hit(i: int, path: Path) -> Hit:
        return Hit(id=i, score=float(i), label=None, source_path=str(path), duration_s=1.0, tags=())

    hits = [
        hit(1, lib / "walk_00.bvh"),
        hit(2, walks[0]),
        hit(3, lib / "missing.bvh"),
        hit(4, lib / "walk_00.trc"),
        hit(5, walks[1]),
        hit(6, walks[2]),
    ]
    largest = select_examples(hits=hits, k=2)
    assert [hits[i].id for i in largest.examples] == [2, 5]
    reasons = dict(largest.passed_over)
    assert set(reasons) == {0, 2, 3, 5}
    assert "another skeleton" in reasons[0] and "no longer" in reasons[2]
    assert "not a BVH" in reasons[3] and "beyond k" in reasons[5]
    assert [(hits[r].id, [hits[m].id for m in ms]) for r, ms in largest.groups] == [
        (2, [2, 5, 6]),
        (1, [1]),
    ]
    with pytest.raises(TooFewExamplesError):
        select_examples(hits=hits, k=2, group="best")
    with pytest.raises(TooFewExamplesError):
        select_examples(hits=[], k=2)
    assert VariantsOptions(k=10).pool() == 40 and VariantsOptions(k=50).pool() == 100


@pytest.mark.slow
def test_the_cli_chooses_the_same_examples_and_writes_variants(
    live: LiveServer, library: tuple[Path, Path, list[Path]], tmp_path: Path
) -> None:
    _, index, walks = library
    ids = _walk_ids(live)
    served = _post(live, json={"clip_id": ids[1], **QUICK}).json()
    with live.client() as client:
        client.delete(served["status_url"])
    runner = CliRunner()
    args = ["variants", "--index", str(index), "--clip", str(ids[1]), "-k", "4"]
    plan = runner.invoke(cli, [*args, "--plan-only", "--json"])
    assert plan.exit_code == 0, plan.output
    offline = json.loads(plan.stdout)
    assert [e["id"] for e in offline["examples"]] == [e["id"] for e in served["examples"]]
    assert offline["parameters"]["clip_ids"] == served["parameters"]["clip_ids"]
    out = tmp_path / "variants"
    run = runner.invoke(
        cli,
        [
            "variants",
            str(walks[1]),
            "--index",
            str(index),
            "-k",
            "3",
            "--variants",
            "2",
            "--seconds",
            "1",
            "--out",
            str(out),
        ],
    )
    assert run.exit_code == 0, run.output
    assert sorted(p.name for p in out.iterdir()) == [
        "report.json",
        "variant_000.bvh",
        "variant_001.bvh",
    ]
    report = json.loads((out / "report.json").read_text(encoding="utf-8"))
    assert len(report["examples"]) == 3 and report["variants"] == [
        "variant_000.bvh",
        "variant_001.bvh",
    ]
    few = runner.invoke(cli, [*args, "--label", "run", "--plan-only"])
    assert few.exit_code == 2 and "error (TooFewExamples)" in few.output
    neither = runner.invoke(cli, ["variants", "--index", str(index), "--plan-only"])
    assert neither.exit_code == 2
