"""Headless Chromium for looking at report pages: the browser test and the docs screenshots.

Needs the ``playwright`` package (the ``test`` extra) and a Chromium on the machine (Debian's
``chromium``: ``.ci/run`` installs it when missing); nothing is downloaded.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager

# Chromium's own background traffic (updates, sync, field trials) is refused on a closed network, and
# a root user needs --no-sandbox; none of these change how a page renders.
LAUNCH_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def chromium_path() -> str | None:
    """The Chromium to drive: $FLOWDET_CHROMIUM, else the first of chromium / chromium-browser / google-chrome."""
    given = os.environ.get("FLOWDET_CHROMIUM")
    if given:
        return given
    return next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)


@contextmanager
def headless_chromium(width: int = 1280, height: int = 900) -> Iterator[object]:
    """A Playwright page in headless Chromium (``width`` x ``height`` CSS px), closed afterwards."""
    from playwright.sync_api import sync_playwright

    executable = chromium_path()
    if executable is None:
        raise RuntimeError(
            "no Chromium found: install Debian's chromium (apt-get install chromium) or set FLOWDET_CHROMIUM"
        )
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, args=list(LAUNCH_ARGS))
        try:
            yield browser.new_page(viewport={"width": width, "height": height})
        finally:
            browser.close()
