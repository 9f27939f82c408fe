"""``crowdnav-pz view`` in a real browser: Debian's Chromium, headless, driven by Playwright.

The page that ``view`` prints loads rerun's web viewer from the loopback viewer server, the
viewer fetches the ``.rrd`` from the loopback file server (which sees the request), the console
holds no error, and a screenshot shows the scene (the robot's and the human's colours in the
top-down view). Chromium comes from Debian (``apt-get install chromium``; ``.ci/run`` installs
it and sets ``CROWDNAV_PZ_BROWSER=required``, so that CI never skips this); elsewhere the test
skips when ``/usr/bin/chromium`` or Playwright is missing. ``CROWDNAV_PZ_SCREENSHOT=FILE``
keeps the screenshot (docs/robustness.md shows the last one).
"""

from __future__ import annotations

import base64
import os
import shutil
import time
import urllib.parse
from pathlib import Path

import numpy as np
import pytest
from test_view import _free_pair, recording  # noqa: F401 (the module's recording fixture)

from crowdnav_pz.viz.scene import HUMAN_COLOR, ROBOT_COLOR
from crowdnav_pz.viz.serve import serve_recording

CHROMIUM = Path(os.environ.get("CROWDNAV_PZ_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_FLAGS = [
    "--no-sandbox",  # CI runs as root
    "--disable-gpu",
    "--use-angle=swiftshader",  # WebGL 2 on the CPU: rerun's renderer needs it
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
OFF_MACHINE_ALLOWED = {"fonts.googleapis.com"}
"""Hosts that rerun's own viewer page asks for (its font stylesheet); the test answers them
with an empty body so that nothing leaves the machine. Any other host fails the test."""


def _browser():
    missing = []
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing.append("playwright (pip install -e '.[dev]')")
        sync_playwright = None
    if not CHROMIUM.exists():
        missing.append(f"{CHROMIUM} (apt-get install chromium)")
    if missing:
        if os.environ.get("CROWDNAV_PZ_BROWSER") == "required":
            pytest.fail(f"CROWDNAV_PZ_BROWSER=required but missing: {', '.join(missing)}")
        pytest.skip(f"no browser: missing {', '.join(missing)}")
    return sync_playwright


def _colour_pixels(image: np.ndarray, colour: tuple[int, ...], tolerance: int = 40) -> int:
    """How many pixels of ``image`` (height, width, 3) lie within ``tolerance`` of ``colour``."""
    difference = np.abs(image[..., :3].astype(int) - np.array(colour[:3])).max(axis=-1)
    return int((difference <= tolerance).sum())


@pytest.mark.slow
def test_a_real_browser_shows_the_served_recording(recording: Path, tmp_path: Path) -> None:  # noqa: F811
    sync_playwright = _browser()
    from PIL import Image

    served = serve_recording(recording, web_port=_free_pair())
    console: list[tuple[str, str]] = []
    off_machine: list[str] = []

    def route(request_route) -> None:
        host = urllib.parse.urlsplit(request_route.request.url).hostname or ""
        if host in ("127.0.0.1", "localhost"):
            request_route.continue_()
            return
        off_machine.append(host)
        request_route.fulfill(status=200, body="", content_type="text/css")

    shot = tmp_path / "viewer.png"
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS
            )
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.route("**/*", route)
            page.on("console", lambda message: console.append((message.type, message.text)))
            page.on("pageerror", lambda error: console.append(("pageerror", str(error))))
            page.goto(served.viewer_url)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not served.requests:
                page.wait_for_timeout(500)
            deadline = time.monotonic() + 30  # rerun's viewer says when it has read the file
            while time.monotonic() < deadline and not any(
                "Data source" in text and "has finished" in text for _, text in console
            ):
                page.wait_for_timeout(500)
            page.wait_for_timeout(3000)  # a few frames after the data arrived
            # a CDP capture: Playwright's own screenshot waits for an idle frame, which a
            # software-rendered viewer that redraws continuously may never give
            session = page.context.new_cdp_session(page)
            capture = session.send("Page.captureScreenshot", {"format": "png"})
            shot.write_bytes(base64.b64decode(capture["data"]))
            browser.close()
    finally:
        served.stop()
    keep = os.environ.get("CROWDNAV_PZ_SCREENSHOT")
    if keep:
        shutil.copyfile(shot, keep)
    assert ("GET", "/" + recording.name, 200) in served.requests  # the viewer fetched the file
    errors = [(kind, text) for kind, text in console if kind in ("error", "pageerror")]
    assert errors == []
    assert set(off_machine) <= OFF_MACHINE_ALLOWED, off_machine
    image = np.asarray(Image.open(shot).convert("RGB"))
    top_down = image[60:770, :740]  # the top-down view's panel (the viewer's default layout)
    assert _colour_pixels(top_down, ROBOT_COLOR) > 20, "no robot in the top-down view"
    assert _colour_pixels(top_down, HUMAN_COLOR) > 20, "no human in the top-down view"
