"""Headless Chromium for the page's tests and benchmarks: Debian's chromium (Playwright cannot fetch a
browser of its own here), WebGL in software through SwiftShader, no background traffic."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
)


def launch(playwright):
    """A headless Chromium under Playwright's sync API."""
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=list(ARGS))


@contextmanager
def page_open(url: str, size: tuple[int, int] = (1600, 1000)) -> Iterator[subprocess.Popen]:
    """Headless Chromium holding ``url`` open (no driver: as a person's browser just sits on the page),
    in a profile of its own that goes with it."""
    profile = tempfile.mkdtemp(prefix="teleservo-chromium-")
    browser = subprocess.Popen(
        [CHROMIUM, "--headless=new", *ARGS, f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}", url],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        yield browser
    finally:
        browser.terminate()
        browser.wait(10)
        shutil.rmtree(profile, ignore_errors=True)
