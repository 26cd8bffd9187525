"""Headless Chromium for the page's tests and benchmarks: Debian's chromium (Playwright cannot fetch a
browser of its own here), WebGL in software through SwiftShader, no background traffic."""

from __future__ import annotations

import shutil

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
