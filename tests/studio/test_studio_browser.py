"""The studio in a real browser: Debian's chromium, headless, driven by Playwright.

Skipped (with the reason in pytest's summary) where chromium or Playwright is missing.
"""

from __future__ import annotations

import json
import math
import shutil
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    pytest.skip("no chromium on this machine (Debian: apt-get install chromium): the studio's browser test is "
                "skipped", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed: the studio's browser "
                               "test is skipped")

pytestmark = pytest.mark.slow  # a slow module: pytest -m "not slow" leaves it out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def studio(tmp_path):
    port = _free_port()
    root = tmp_path / "root"
    root.mkdir()
    log = open(tmp_path / "studio.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "stoneline", "studio", "--root", str(root), "--port",
                             str(port), "--no-browser"], stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}/"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url + "api/jobs", timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        else:
            raise AssertionError("the studio did not start: " + (tmp_path / "studio.log").read_text())
        yield url, root
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def test_open_the_demo_click_a_line_delete_it_and_export(studio):
    url, root = studio
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM,
                                    args=["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"])
        try:
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            page.click("#demo")
            page.wait_for_function("() => { const s = window.stonelineStudio.state().status;"
                                   " return s && s.state === 'done' &&"
                                   " document.querySelectorAll('#sheet path[data-line]').length > 0; }",
                                   timeout=180_000)
            # a point on the longest ridge stroke of the sheet, in the page's pixels
            line, x, y = page.evaluate("""() => {
              let best = null, L = 0;
              document.querySelectorAll('#layer-RIDGE path[data-line]').forEach(p => {
                const l = p.getTotalLength(); if (l > L) { L = l; best = p; } });
              const q = best.getPointAtLength(L / 2), m = best.getScreenCTM();
              return [best.getAttribute('data-line'), m.a * q.x + m.c * q.y + m.e, m.b * q.x + m.d * q.y + m.f];
            }""")
            ridges = ("() => parseInt(document.getElementById('view').contentDocument"
                      ".getElementById('count-ridge').textContent.replace(/,/g, ''), 10)")
            page.wait_for_function("!!document.getElementById('view').contentWindow.stonelineViewer",
                                   timeout=60_000)
            before = page.evaluate(ridges)
            # a lasso round that point selects its line; Escape clears the selection
            page.mouse.move(x + 15, y + 1)
            page.mouse.down()
            for k in range(1, 25):
                a = 2 * math.pi * k / 24
                page.mouse.move(x + 15 * math.cos(a), y + 1 + 15 * math.sin(a))
            page.mouse.up()
            assert line in page.evaluate("window.stonelineStudio.state().selected")
            page.keyboard.press("Escape")
            assert page.evaluate("window.stonelineStudio.state().selected") == []
            page.mouse.move(x, y)
            page.mouse.click(x, y)
            assert page.evaluate("window.stonelineStudio.state().selected") == [line]
            page.keyboard.press("Delete")
            page.wait_for_function(f"document.querySelectorAll('#sheet path[data-line=\"{line}\"]').length === 0",
                                   timeout=60_000)
            page.wait_for_function(f"({ridges})() === {before - 1}", timeout=30_000)  # the 3D view too
            page.fill("#folder", "exported")
            page.click("#export")
            page.wait_for_function("document.getElementById('files').textContent.indexOf('Written') >= 0",
                                   timeout=120_000)
            assert page.evaluate("!!document.getElementById('view').contentWindow.stonelineViewer")
            assert not errors, errors
        finally:
            browser.close()
    edits = json.loads((root / "exported" / "edits.json").read_text())
    assert edits["remove"] == [line]
    assert f'stoneline:line="{line}"' not in (root / "exported" / "drawing.svg").read_text()
