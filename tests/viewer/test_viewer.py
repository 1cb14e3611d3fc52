"""The viewer in real Chromium against a real server: library, search, synthesis, live.

Each test saves a screenshot of its page into docs/img/ (the README shows them).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import Browser, Page
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from motion.clip import BvhClip
from motion.formats.bvh import read_bvh, write_bvh
from tests.support.servers import LiveServer
from tests.viewer.browser import browser, ink, open_viewer, screenshot
from tests.viewer.shared import training_clips

ROOT = Path(__file__).resolve().parents[2]
SKELETON = "canvas.skeleton"
TIMEOUT_MS = 120_000
"""For waits on a synthesis job (about 40 s of training on two cores), not a speed claim."""


@pytest.fixture(scope="module")
def chrome() -> Iterator[Browser]:
    with browser() as launched:
        yield launched


@pytest.fixture
def page(
    chrome: Browser, viewer_server: LiveServer, request: pytest.FixtureRequest
) -> Iterator[Page]:
    """The viewer's page named by the test's ``page_hash`` mark, the key already given."""
    mark = request.node.get_closest_marker("page_hash")
    errors: list[str] = []
    url = viewer_server.url + ("/" if mark is None else f"/viewer/{mark.args[0]}")
    opened = open_viewer(chrome, url, viewer_server.keys["all"], errors, typed=mark is None)
    yield opened
    opened.close()
    assert not errors, errors


def test_root_serves_the_viewer_and_three_from_node_modules(viewer_server: LiveServer) -> None:
    with httpx.Client(base_url=viewer_server.url) as client:
        assert client.get("/").headers["location"] == "/viewer/"
        three = client.get("/viewer/vendor/three/build/three.module.js")
        assert three.status_code == 200 and three.headers["content-type"].startswith(
            "text/javascript"
        )
        assert "REVISION" in three.text
        assert client.get("/viewer/vendor/three/package.json").status_code == 404
        # The viewer's routes serve the page, not API clients: none is in the OpenAPI document.
        paths = client.get("/openapi.json").json()["paths"]
        assert "/" not in paths and not any(p.startswith("/viewer") for p in paths)
        assert client.get("/viewer/../service/app.py").status_code == 404
        missing = client.get("/viewer/nothing.js")
        assert missing.status_code == 404 and missing.json()["error"] == "NotFound"
        assert client.post("/viewer/motion").status_code == 401
        with viewer_server.client("search") as keyed:
            bad = keyed.post("/viewer/motion", files={"file": ("x.bvh", b"HIERARCHY\nnope\n")})
            assert bad.status_code == 422 and bad.json()["error"] == "MotionFormat"
            wrong = keyed.post("/viewer/motion", json={"a": 1})
            assert wrong.status_code == 415 and wrong.json()["error"] == "UnsupportedMediaType"
    for query, code in (("", 4401), (f"?api_key={viewer_server.keys['jobs']}", 4403)):
        with connect(f"{viewer_server.ws_url}/viewer/live/watch{query}") as ws:
            with pytest.raises(ConnectionClosed):
                ws.recv(timeout=10)
            assert ws.close_code == code


def test_library_pages_filters_and_filmstrips(page: Page) -> None:
    """The key is asked once (typed into the dialog): later pages of the tab do not ask."""
    page.wait_for_selector(".card.clip")
    assert page.evaluate("sessionStorage.getItem('mocap-api-key')")
    assert "of 16" in page.inner_text("#library-range")
    page.wait_for_function(
        "[...document.querySelectorAll('img.filmstrip')].slice(0, 3)"
        ".every((i) => i.naturalWidth > 0)",
        timeout=TIMEOUT_MS,
    )
    screenshot(page, "viewer-library.png")
    page.fill("#library-filters input[name=label]", "wave")
    page.click("#library-filters button[type=submit]")
    page.wait_for_function("document.querySelector('#library-range').textContent.endsWith('of 2')")
    assert all("wave" in t for t in page.locator(".card.clip h3").all_inner_texts())
    page.click("nav a[data-page=synthesis]")
    page.wait_for_selector("#synthesis-clips input")
    assert not page.locator("#key-dialog").is_visible()


@pytest.mark.page_hash("#search")
def test_upload_query_results_drawn_played_and_next_query(
    page: Page, viewer_server: LiveServer
) -> None:
    page.set_input_files("#query-file", str(viewer_server.library / "wave_01.bvh"))
    page.wait_for_selector(".card.result")
    titles = page.locator(".card.result h3").all_inner_texts()
    assert len(titles) == 5 and "wave" in titles[0]
    assert all("score" in t for t in page.locator(".card.result .meta").all_inner_texts())
    counts = ink(page, SKELETON)
    assert len(counts) == 6 and min(counts) > 200, counts
    # Playing: the pose changes between two moments of the clock.
    first = page.evaluate("document.querySelector('canvas.skeleton').toDataURL()")
    page.wait_for_timeout(300)
    assert page.evaluate("document.querySelector('canvas.skeleton').toDataURL()") != first
    page.click("#search-play")  # pause: frames stop changing
    paused = page.evaluate("document.querySelector('canvas.skeleton').toDataURL()")
    page.wait_for_timeout(200)
    assert page.evaluate("document.querySelector('canvas.skeleton').toDataURL()") == paused
    page.click("#search-play")
    screenshot(page, "viewer-search.png")
    # A result becomes the next query in one click; its BVH downloads.
    with page.expect_download() as download:
        page.locator(".card.result button", has_text="BVH").first.click()
    assert download.value.suggested_filename.endswith(".bvh")
    second = page.locator(".card.result h3").nth(1).inner_text()
    clip_id = second.rsplit(" ", 1)[1]
    page.locator(".card.result .as-query").nth(1).click()
    page.wait_for_function(
        f"document.querySelector('.card.query h3').textContent.endsWith('clip {clip_id}')"
    )
    page.wait_for_selector(".card.result")
    assert min(ink(page, SKELETON)) > 200


def _cut(source: Path, out: Path, start_s: float, seconds: float) -> Path:
    """``seconds`` of the BVH ``source`` from ``start_s`` on, written to ``out``."""
    clip = read_bvh(source)
    first = round(start_s / clip.frame_time)
    frames = clip.values[first : first + round(seconds / clip.frame_time)]
    return write_bvh(BvhClip(joints=clip.joints, values=frames, frame_time=clip.frame_time), out)


def _frame(page: Page, card: int) -> int:
    """The frame the skeleton of result ``card`` (0: the first) shows."""
    selector = f"#search-results > .card:nth-child({card + 2}) canvas.skeleton"  # query: 1st
    return int(page.get_attribute(selector, "data-frame") or -1)


def _seek(page: Page, seconds: float) -> None:
    """Pause the shared clock at ``seconds`` (the time slider, in hundredths of a second)."""
    # then two animation frames, so that every view has been drawn at that time since
    page.eval_on_selector(
        "#search-time",
        "(s, v) => { s.value = String(v); s.dispatchEvent(new Event('input'));"
        " return new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))); }",
        round(seconds * 100),
    )


@pytest.mark.page_hash("#search")
def test_search_inside_long_takes_shows_and_plays_each_hits_stretch(
    page: Page, viewer_server: LiveServer, tmp_path: Path
) -> None:
    """The checkbox sends subsequence=true (uploads and clip queries); each result shows its
    interval, and its skeleton plays that stretch: from its start at time 0, looping at its end."""
    query = _cut(viewer_server.library / "wave_01.bvh", tmp_path / "wave_part.bvh", 1.0, 1.0)
    sent: list[str] = []
    page.on("request", lambda r: sent.append(r.url) if "/v1/" in r.url else None)
    page.check("#search-subsequence")
    page.set_input_files("#query-file", str(query))
    page.wait_for_function(
        "document.querySelector('#search-summary').textContent"
        ".startsWith('5 stretches of clips most like wave_part.bvh')"
    )
    [search] = [u for u in sent if "/v1/search?" in u]
    assert "subsequence=true" in search and "body=" not in search, search
    with viewer_server.client("search") as client, query.open("rb") as fh:
        expected = client.post(
            "/v1/search", params={"k": 5, "subsequence": "true"}, files={"file": fh}
        ).json()["results"]
        # a hit that starts inside its clip (the query is a second from inside a wave)
        n, hit = next((n, r) for n, r in enumerate(expected) if r["start_s"] >= 0.2)
        motion = client.get(f"/v1/clips/{hit['id']}/motion", params={"stride": 2}).json()
    shown = [
        [float(x) for x in text.removesuffix(" s").split("–")]
        for text in page.locator(".card.result .interval").all_inner_texts()
    ]
    assert len(shown) == len(expected) == 5
    for (start, end), result in zip(shown, expected, strict=True):
        assert start == pytest.approx(result["start_s"], abs=0.051)
        assert end == pytest.approx(result["end_s"], abs=0.051)
    top = expected[0]
    assert "wave" in top["label"] and top["end_s"] - top["start_s"] < top["duration_s"]
    assert min(ink(page, SKELETON)) > 200
    # Paused at 0, the hit shows its stretch's first frame; later, a frame inside the stretch,
    # from its start again once past its end.
    fps = motion["fps"]
    first = round(hit["start_s"] * fps)
    end = min(len(motion["frames"]), round(hit["end_s"] * fps) + 1)
    assert 0 < first < end - 1
    _seek(page, 0.0)
    assert _frame(page, n) == first
    length = (end - first) / fps
    for t in (round(30 * length) / 100, round(100 * length + 10) / 100):  # as the slider has it
        _seek(page, t)
        assert _frame(page, n) == first + int(t * fps) % (end - first), t
    screenshot(page, "viewer-search-subsequence.png")
    # Made the query, a hit is searched inside the takes too.
    page.locator(".card.result .as-query").first.click()
    page.wait_for_function(
        f"document.querySelector('.card.query h3').textContent.endsWith('clip {top['id']}')"
    )
    page.wait_for_selector(".card.result .interval")
    assert any(f"/v1/clips/{top['id']}/similar?" in u and "subsequence=true" in u for u in sent)


@pytest.mark.page_hash("#search")
def test_the_body_select_sends_the_part_and_a_change_searches_again(
    page: Page, viewer_server: LiveServer
) -> None:
    sent: list[str] = []
    page.on("request", lambda r: sent.append(r.url) if "/v1/search?" in r.url else None)
    page.select_option("#search-body", "arms")
    page.set_input_files("#query-file", str(viewer_server.library / "wave_00.bvh"))
    page.wait_for_function(
        "document.querySelector('#search-summary').textContent.includes('arms only')"
    )
    assert len(sent) == 1 and "body=arms" in sent[0] and "subsequence" not in sent[0], sent
    assert page.locator(".card.result").count() == 5 and not page.locator(".interval").count()
    page.select_option("#search-body", "right-arm")  # the same query again, with the new part
    page.wait_for_function(
        "document.querySelector('#search-summary').textContent.includes('right-arm only')"
    )
    assert len(sent) == 2 and "body=right-arm" in sent[1], sent


@pytest.mark.page_hash("#synthesis")
def test_synthesis_submitted_and_variants_overlaid(page: Page, tmp_path: Path) -> None:
    clips = training_clips(tmp_path / "train")
    page.set_input_files("#synthesis-files", [str(p) for p in clips])
    page.fill("#synthesis-form input[name=variants]", "3")
    page.fill("#synthesis-form input[name=seconds]", "1")
    page.click("#synthesis-submit")
    page.wait_for_selector("#synthesis-downloads .variant", timeout=TIMEOUT_MS)
    assert "succeeded" in page.inner_text("#synthesis-state")
    assert page.locator("#synthesis-downloads .variant").count() == 3
    assert ink(page, "#synthesis-variants canvas")[0] > 300
    with page.expect_download() as download:
        page.locator("#synthesis-downloads .variant").first.click()
    assert download.value.suggested_filename == "variant_000.bvh"
    screenshot(page, "viewer-synthesis.png")


@pytest.mark.page_hash("#live")
def test_live_view_fed_by_kinect_bridge(
    page: Page, viewer_server: LiveServer, tmp_path: Path
) -> None:
    recording = tmp_path / "wave.jsonl"
    subprocess.run(
        [
            str(ROOT / ".venv/bin/mocap"),
            "convert",
            str(viewer_server.library / "wave_00.bvh"),
            "--to",
            "kinect-jsonl",
            str(recording),
        ],
        check=True,
        capture_output=True,
    )
    page.wait_for_function(
        "document.querySelector('#live-state').textContent.startsWith('waiting')"
    )
    bridge = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples/kinect_bridge.py"),
            str(recording),
            "--url",
            f"{viewer_server.ws_url}/viewer/live/bridge",
            "--api-key",
            viewer_server.keys["search"],
            "--clap-around",
            "--until-results",
            "--speed",
            "8",
            "--drain",
            "20",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bridge.returncode == 0, bridge.stdout[-2000:] + bridge.stderr[-2000:]
    page.wait_for_selector("#live-results .card.result")
    gestures = page.inner_text("#live-gestures")
    assert "clap" in gestures and "capture stopped" in gestures
    assert ink(page, "#live-raw canvas")[0] > 100
    assert ink(page, "#live-corrected canvas")[0] > 100
    assert "correction: on" in gestures
    assert min(ink(page, "#live-results canvas")) > 100
    screenshot(page, "viewer-live.png")
