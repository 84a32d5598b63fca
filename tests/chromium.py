"""Headless Chromium for the report tests: where it is, a screenshot of a page, and the one rule for a
missing browser — skipped, except where CI=true, where a missing chromium fails the test (.ci/run
installs it and says so when it cannot)."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest


def find() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def require() -> str:
    exe = find()
    if exe is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium is not installed, and CI requires this test (.ci/run installs it)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return exe


def screenshot(exe: str, page: Path, shot: Path, profile: Path, width: int = 1280, height: int = 7000,
               ) -> subprocess.CompletedProcess:
    """Render `page` at `width` × `height` CSS px (device scale 1) into the PNG `shot`."""
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={profile}", "--hide-scrollbars", "--force-device-scale-factor=1",
           f"--screenshot={shot}", f"--window-size={width},{height}", "--enable-logging=stderr", "--v=0",
           Path(page).resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def dump_dom(exe: str, page: Path, profile: Path) -> str:
    """The page's DOM after layout, as Chromium serialises it."""
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}", "--dump-dom",
           Path(page).resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout


def pixels(png) -> np.ndarray:
    """A screenshot's pixels as uint8 (rows, columns, RGB[A]): what `(matplotlib.image.imread(png) * 255)
    .round()` gives for Chromium's 8-bit RGB(A) PNGs, without the float image of a 18000 px page
    in between (that cost seconds per screenshot)."""
    from PIL import Image

    with Image.open(png) as img:
        assert img.mode in ("RGB", "RGBA"), img.mode  # 8 bits a channel: the values are the bytes
        return np.asarray(img)


def png_size(data: bytes) -> tuple[int, int]:
    """(width, height) of a PNG from its header, without decoding the picture."""
    from PIL import Image

    with Image.open(io.BytesIO(data)) as img:
        return img.size
