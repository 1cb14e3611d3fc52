"""Issue 15: the API explains itself without a network: /docs and /redoc load every asset from
the server, and the OpenAPI document names every job kind with its parameters and examples."""

from __future__ import annotations

from html.parser import HTMLParser
from urllib.parse import urljoin, urlsplit

import httpx
import pytest

from tests.support.servers import LiveServer
from worker.jobs.registry import default_registry


class _Assets(HTMLParser):
    """Every URL a page loads: script src, link href, img src."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        wanted = {"script": "src", "link": "href", "img": "src"}.get(tag)
        for name, value in attrs:
            if name == wanted and value:
                self.urls.append(value)


def _assets(html: str) -> list[str]:
    parser = _Assets()
    parser.feed(html)
    return parser.urls


@pytest.mark.parametrize(("page", "needs"), [("/docs", "swagger-ui"), ("/redoc", "redoc")])
def test_the_documentation_pages_load_only_local_assets(
    live: LiveServer, page: str, needs: str
) -> None:
    with httpx.Client(base_url=live.url, timeout=30) as client:  # no API key: public pages
        response = client.get(page)
        assert response.status_code == 200, response.text
        html = response.text
        urls = _assets(html)
        assert any(needs in url for url in urls), urls
        assert "cdn" not in html.lower() and "fonts.googleapis" not in html
        for url in urls:
            absolute = urljoin(live.url + page, url)
            assert urlsplit(absolute).netloc == urlsplit(live.url).netloc, url
            asset = client.get(absolute)
            assert asset.status_code == 200 and len(asset.content) > 0, url
        # The page reads the schema from the server too.
        assert "/openapi.json" in html
        assert client.get("/openapi.json").status_code == 200


def test_the_openapi_document_names_every_kind_with_its_parameters(live: LiveServer) -> None:
    with httpx.Client(base_url=live.url, timeout=30) as client:
        doc = client.get("/openapi.json").json()
    paths, schemas = doc["paths"], doc["components"]["schemas"]
    # The built-in kinds (other tests of this process may register kinds of their own).
    builtin = {"correction", "index-add", "noop", "sleep", "synthesis"}
    assert builtin <= set(default_registry().kinds())
    for spec in (default_registry().get(kind) for kind in sorted(builtin)):
        operation = paths[f"/v1/jobs/{spec.kind}"]["post"]
        body = operation["requestBody"]["content"]["application/json"]
        name = spec.parameters.__name__
        assert body["schema"] == {"$ref": f"#/components/schemas/{name}"}, spec.kind
        assert set(schemas[name]["properties"]) == set(spec.parameters.model_fields)
        assert body["examples"], spec.kind
        for example in body["examples"].values():
            spec.parameters.model_validate(example["value"])  # the examples are valid
        batch = paths[f"/v1/jobs/{spec.kind}/batch"]["post"]["requestBody"]
        ref = batch["content"]["application/json"]["schema"]["$ref"].rsplit("/", 1)[1]
        item = schemas[ref]["properties"]["jobs"]["items"]["$ref"].rsplit("/", 1)[1]
        assert schemas[item]["properties"]["parameters"] == {"$ref": f"#/components/schemas/{name}"}
    # Only real kinds are documented: no free-form {kind} template any more.
    assert "/v1/jobs/{kind}" not in paths and "/v1/jobs/{kind}/batch" not in paths
    assert set(paths["/v1/jobs/{job_id}"]) == {"get", "delete"}
    uploads = paths["/v1/uploads"]["post"]
    assert (
        ".npz" in uploads["description"]
        and "MOCAP_MAX_MODEL_UPLOAD_BYTES" in (uploads["description"])
    )


def test_per_kind_routes_keep_the_error_format(live: LiveServer) -> None:
    with live.client("jobs") as client:
        bad = client.post("/v1/jobs/synthesis", json={"clip_ids": [1]})
        extra = client.post("/v1/jobs/noop", json={"echo": "a", "surprise": 1})
        batch = client.post(
            "/v1/jobs/noop/batch", json={"jobs": [{"parameters": {}}, {"parameters": {"x": 1}}]}
        )
        not_object = client.post("/v1/jobs/noop", json=[1])
        unknown_batch = client.post("/v1/jobs/teleport/batch", json={"jobs": [{}]})
        get_kind = client.get("/v1/jobs/sleep")
        ok = client.post("/v1/jobs/noop/batch", json={"jobs": [{}, {"parameters": {"echo": "b"}}]})
    assert bad.status_code == 422 and bad.json()["error"] == "InvalidJobParameters"
    assert "at least two example clips" in bad.json()["detail"]
    assert extra.status_code == 422 and extra.json()["error"] == "InvalidJobParameters"
    assert batch.status_code == 422 and batch.json()["error"] == "InvalidJobParameters"
    assert "batch item 1" in batch.json()["detail"]
    assert not_object.status_code == 422 and not_object.json()["error"] == "InvalidRequest"
    assert unknown_batch.status_code == 404 and unknown_batch.json()["error"] == "UnknownJobKind"
    assert get_kind.status_code == 405 and get_kind.headers["allow"] == "POST"
    assert ok.status_code == 201, ok.text
    assert [j["job"]["parameters"] for j in ok.json()["jobs"]] == [{"echo": None}, {"echo": "b"}]
