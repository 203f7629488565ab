"""The documentation site works offline: no CDN in the built pages, and MathJax typesets with no network.

The site is built once (``mkdocs build --strict`` into a temporary folder).
Two checks:

* static: no ``<script src>`` or ``<link href>`` of any built page points to
  another host (``http(s)://`` or ``//``): the theme's fonts and MathJax are
  local files;
* in headless Chromium (as tests/test_browser.py), with every request that
  does not go to the local HTTP server serving the site aborted and recorded:
  the theory page typesets its formulas (MathJax's ``mjx-container`` elements
  replace the arithmatex spans; no raw ``\\(`` or ``\\[`` left), and no
  request left the machine.

Skipped, with the reason, when mkdocs (the ``docs`` extra) is missing and the
environment variable ``CI`` is unset; in CI its absence fails the test.
"""

from __future__ import annotations

import functools
import http.server
import importlib.util
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from test_browser import CHROMIUM_ARGS, TIMEOUT_MS, _unavailable, chromium_executable

ROOT = Path(__file__).resolve().parents[1]
MIN_FORMULAS = 20  # the theory page has well over a hundred formulas


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("material") is None:
        if os.environ.get("CI"):
            pytest.fail("mkdocs / mkdocs-material are not installed (pip install -e '.[docs]'); CI is set")
        pytest.skip("mkdocs / mkdocs-material are not installed (and CI is not set)")
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
               NO_MKDOCS_2_WARNING="1")
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)], cwd=ROOT,
                           env=env, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr[-3000:]
    return out


class _References(HTMLParser):
    """``(tag, url)`` of every ``<script src>`` and ``<link href>`` of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.found: list[tuple[str, str]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        key = {"script": "src", "link": "href"}.get(tag)
        for name, value in attrs:
            if name == key and value:
                self.found.append((tag, value))


def _is_remote(url: str) -> bool:
    return url.lower().startswith(("http://", "https://", "//"))


class _Anchors(HTMLParser):
    """Every ``<a href>`` of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.found: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "a":
            self.found += [value for name, value in attrs if name == "href" and value]


def test_the_site_browses_from_disk(site: Path) -> None:
    """Every link between pages names a file (``theory.html``), not a folder a browser on file:// would list."""
    pages = [page for page in sorted(site.rglob("*.html")) if page.name != "404.html"]  # 404: a server's page
    assert (site / "theory.html").is_file() and (site / "tutorials" / "own-urdf.html").is_file()
    checked = 0
    for page in pages:
        anchors = _Anchors()
        anchors.feed(page.read_text(encoding="utf-8"))
        for href in anchors.found:
            target = href.split("#", 1)[0].split("?", 1)[0]
            if not target or _is_remote(target) or target.startswith(("mailto:", "javascript:")):
                continue
            resolved = (page.parent / target).resolve()
            assert resolved.is_file(), f"{page.relative_to(site)}: link {href!r} is not a file"
            checked += 1
    assert checked > 100


def test_built_pages_load_nothing_from_another_host(site: Path) -> None:
    pages = sorted(site.rglob("*.html"))
    assert len(pages) >= 10, pages
    remote = {}
    for page in pages:
        parser = _References()
        parser.feed(page.read_text(encoding="utf-8"))
        bad = [f"<{tag}> {url}" for tag, url in parser.found if _is_remote(url)]
        if bad:
            remote[str(page.relative_to(site))] = bad
    assert remote == {}, f"pages that load from another host: {remote}"
    theory = _References()
    theory.feed((site / "theory.html").read_text(encoding="utf-8"))
    scripts = [url for tag, url in theory.found if tag == "script"]
    assert any(url.endswith("mathjax/tex-chtml.js") for url in scripts), scripts  # MathJax is on the page
    assert (site / "javascripts" / "mathjax" / "output" / "chtml" / "fonts" / "woff-v2"
            / "MathJax_Main-Regular.woff").is_file()


@pytest.fixture(scope="module")
def served(site: Path) -> Iterator[str]:
    """The built site on an HTTP server bound to 127.0.0.1 (a random free port); yields its base URL."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(site))
    handler.log_message = lambda *args: None  # type: ignore[attr-defined]  # quiet
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def test_theory_page_typesets_offline_in_chromium(served: str, tmp_path: Path) -> None:
    chromium = chromium_executable()
    try:
        from playwright.sync_api import TimeoutError as PlaywrightTimeout
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("Playwright is not installed (pip install -e '.[test]')")
    blocked: list[str] = []
    errors: list[str] = []

    def route(request_route: Any) -> None:
        url = request_route.request.url
        if url.startswith(served):
            request_route.continue_()
        else:  # anything else would need the network
            blocked.append(url)
            request_route.abort()

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, headless=True, args=CHROMIUM_ARGS)
        try:
            context = browser.new_context()
            context.route("**/*", route)
            page = context.new_page()
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(served + "theory.html", wait_until="load")
            try:
                page.wait_for_function("window.MathJax && MathJax.startup && MathJax.startup.promise",
                                       timeout=TIMEOUT_MS)
                page.evaluate("MathJax.startup.promise")
                page.wait_for_function(f"document.querySelectorAll('mjx-container').length >= {MIN_FORMULAS}",
                                       timeout=TIMEOUT_MS)
            except PlaywrightTimeout:
                pytest.fail(f"MathJax did not typeset the page offline; blocked requests: {blocked}")
            formulas = page.evaluate("document.querySelectorAll('.arithmatex').length")
            typeset = page.evaluate("document.querySelectorAll('.arithmatex mjx-container').length")
            raw = page.evaluate("Array.from(document.querySelectorAll('.arithmatex'))"
                                ".filter(e => !e.querySelector('mjx-container')).map(e => e.textContent.slice(0, 60))")
            text = page.inner_text("body")  # the page and its navigation / table of contents
            page.screenshot(path=str(tmp_path / "theory.png"))  # kept by pytest for inspection
        finally:
            browser.close()
    assert errors == [], errors
    assert blocked == [], f"requests that needed the network: {blocked}"
    assert formulas >= MIN_FORMULAS and typeset == formulas, (typeset, formulas, raw[:5])
    assert "\\(" not in text and "\\[" not in text, "raw TeX left on the page"
