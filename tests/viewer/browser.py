"""Playwright on Debian's Chromium (no browser download): a page of the viewer, logged in."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from playwright.sync_api import Browser, Page, sync_playwright

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"]
"""WebGL on the CPU (SwiftShader): CI has no GPU and no display."""
SCREENSHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def chromium_path() -> str:
    found = shutil.which("chromium") or (str(CHROMIUM) if CHROMIUM.exists() else None)
    assert found, "the viewer tests need Debian's chromium: apt-get install chromium (.ci/run does)"
    return found


@contextmanager
def browser() -> Iterator[Browser]:
    with sync_playwright() as pw:
        launched = pw.chromium.launch(executable_path=chromium_path(), args=CHROMIUM_ARGS)
        try:
            yield launched
        finally:
            launched.close()


def open_viewer(
    chrome: Browser, url: str, key: str, errors: list[str], *, typed: bool = True
) -> Page:
    """The viewer at ``url``, with ``key`` typed into its key dialog (``typed``) or already in
    the tab's session storage, as after a first page."""
    page = chrome.new_page(viewport={"width": 1280, "height": 900})
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    if not typed:
        page.add_init_script(f"sessionStorage.setItem('mocap-api-key', {key!r})")
    page.goto(url)
    if typed:
        page.fill("#key-input", key)
        page.click("#key-form button")
    page.wait_for_selector("body[data-ready=true]")
    return page


def ink(page: Page, selector: str) -> list[int]:
    """Skeleton-coloured pixels of each canvas matching ``selector``."""
    counts: list[int] = page.evaluate(
        f"[...document.querySelectorAll({selector!r})].map((c) => inkPixels(c))"
    )
    return counts


def screenshot(page: Page, name: str) -> None:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOTS / name))
