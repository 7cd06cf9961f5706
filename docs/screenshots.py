"""Screenshots of the built documentation site in a real headless browser: the home page, a
how-to guide and a reference page, as a reader sees them.

    mkdocs build --strict && python docs/screenshots.py   # writes docs/screenshots/*.png

The site is served from site/ on 127.0.0.1 (a free port) for the time of the shots and stopped
by its process id; the browser is Chromium (Debian's package `chromium`, or CHROMIUM=path).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SITE = ROOT / "site"
OUT = ROOT / "docs" / "screenshots"
PAGES = {
    "home.png": "",
    "howto_write_a_stack.png": "howto/write-a-stack/",
    "reference_scenario_file.png": "reference/yaml/",
}
WINDOW = "1280,1600"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(url: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            urllib.request.urlopen(url, timeout=1.0).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def shoot(browser: str, url: str, path: Path) -> None:
    subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         f"--window-size={WINDOW}", f"--screenshot={path}", url],
        check=True, capture_output=True, timeout=120,
    )  # fmt: skip


def main() -> int:
    browser = os.environ.get("CHROMIUM") or shutil.which("chromium")
    if browser is None or not (SITE / "index.html").is_file():
        print("needs Chromium (apt install chromium) and a built site (mkdocs build)")
        return 2
    port = _free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1",
         "--directory", str(SITE)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        base = f"http://127.0.0.1:{port}/"
        _wait_for(base)
        OUT.mkdir(exist_ok=True)
        for name, page in PAGES.items():
            shoot(browser, base + page, OUT / name)
            print(f"wrote {OUT / name}")
    finally:
        server.terminate()
        server.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
