"""Open viewer pages in headless Chromium: screenshots and the page's DOM after its scripts ran.

Used by the tests (the page must draw something, with no error) and to make the screenshots in
``docs/``. Needs Debian's ``chromium`` (``apt-get install -y --no-install-recommends chromium``).
WebGL without a GPU goes through SwiftShader (software), enabled with ``--enable-unsafe-swiftshader``
and ANGLE's SwiftShader backend; no network is used (``file://`` pages, networking features off).
"""
from __future__ import annotations

import logging
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """Path of a Chromium executable, or None."""
    for name in _CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


def _flags(user_dir: str) -> list[str]:
    return ["--headless", "--no-sandbox", "--disable-gpu", "--use-gl=angle", "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--disable-extensions", "--disable-dev-shm-usage",
            "--hide-scrollbars", "--allow-file-access-from-files", f"--user-data-dir={user_dir}"]


@dataclass(frozen=True)
class PageRun:
    """What Chromium returned for one page."""

    dom: str          # the serialised DOM after the scripts ran (--dump-dom)
    title: str        # document.title at that point
    status: dict      # attributes of #bodycorr-status (data-status, data-nonblank...)
    errors: str       # the text of #bodycorr-errors
    console: list     # console messages Chromium logged (level ERROR or from the page)


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def load_page(page: str | Path, *, fragment: str = "", size=(1280, 800), timeout: float = 120.0,
              chromium: str | None = None) -> PageRun:
    """Open ``page`` headless and return its DOM after the scripts ran, and its console messages."""
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (apt-get install -y --no-install-recommends chromium)")
    url = Path(page).resolve().as_uri() + (f"#{fragment}" if fragment else "")
    with tempfile.TemporaryDirectory(prefix="bodycorr-chromium-") as ud:
        cp = _run([exe, *_flags(ud), f"--window-size={size[0]},{size[1]}", "--enable-logging=stderr", "--v=0",
                   "--virtual-time-budget=10000", "--dump-dom", url], timeout)
    dom = cp.stdout
    title = re.search(r"<title>(.*?)</title>", dom, flags=re.S)
    status = {}
    m = re.search(r'<div id="bodycorr-status"([^>]*)>', dom)
    if m:
        status = dict(re.findall(r'([\w-]+)="([^"]*)"', m.group(1)))
    err = re.search(r'<div id="bodycorr-errors"[^>]*>(.*?)</div>\s*</div>', dom, flags=re.S)
    errors = re.sub(r"<[^>]+>", "\n", err.group(1)).strip() if err else ""
    # page console messages appear as 'CONSOLE(line)] "message", source: ...' (also "INFO:CONSOLE")
    console = [ln for ln in cp.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    return PageRun(dom=dom, title=title.group(1).strip() if title else "", status=status, errors=errors,
                   console=console)


def screenshot(page: str | Path, png: str | Path, *, fragment: str = "", size=(1280, 800), timeout: float = 120.0,
               chromium: str | None = None) -> Path:
    """Screenshot of ``page`` (``size`` CSS pixels at device scale 1) written to ``png``."""
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("chromium not found (apt-get install -y --no-install-recommends chromium)")
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    url = Path(page).resolve().as_uri() + (f"#{fragment}" if fragment else "")
    with tempfile.TemporaryDirectory(prefix="bodycorr-chromium-") as ud:
        cp = _run([exe, *_flags(ud), f"--window-size={size[0]},{size[1]}", "--force-device-scale-factor=1",
                   "--virtual-time-budget=10000", f"--screenshot={png}", url], timeout)
    if not png.is_file():
        raise RuntimeError(f"chromium wrote no screenshot (exit {cp.returncode}): {cp.stderr[-800:]}")
    return png
