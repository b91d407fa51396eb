"""A minimal W3C WebDriver client for Debian's chromedriver + chromium (no browser download,
no extra package): start the driver on a free port, open pages, find, click, read, screenshot."""

from __future__ import annotations

import base64
import json
import socket
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

from touchwild.pipeline.dvc_run import reset_signals, stop_group

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
    "--window-size=1600,1000",
]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class Browser:
    """One headless Chromium session; `with Browser(profile_dir) as b: b.open(url)`."""

    def __init__(self, profile_dir: Path, log: Path):
        self.port = free_port()
        self._log = open(log, "ab")  # noqa: SIM115 - chromedriver's log, kept open until close()
        self.driver = subprocess.Popen(
            [CHROMEDRIVER, f"--port={self.port}"],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            preexec_fn=reset_signals,
        )
        self.base = f"http://127.0.0.1:{self.port}"
        self._wait_driver()
        caps = {
            "capabilities": {
                "alwaysMatch": {
                    "browserName": "chrome",
                    "goog:chromeOptions": {
                        "binary": CHROMIUM,
                        "args": [*CHROMIUM_ARGS, f"--user-data-dir={profile_dir}"],
                    },
                }
            }
        }
        self.session = self._call("POST", "/session", caps)["sessionId"]

    def _wait_driver(self, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                if json.loads(urllib.request.urlopen(f"{self.base}/status", timeout=2).read())["value"][
                    "ready"
                ]:
                    return
            except (urllib.error.URLError, OSError, KeyError, ValueError):
                time.sleep(0.2)
        raise RuntimeError(f"{CHROMEDRIVER} did not answer on port {self.port}")

    def _call(self, method: str, path: str, body: dict | None = None):
        data = json.dumps(body if body is not None else {}).encode() if method == "POST" else None
        request = urllib.request.Request(
            self.base + path, data=data, method=method, headers={"Content-Type": "application/json"}
        )
        try:
            return json.loads(urllib.request.urlopen(request, timeout=120).read())["value"]
        except urllib.error.HTTPError as error:
            raise RuntimeError(f"webdriver {method} {path}: {error.read().decode()[:500]}") from error

    def _s(self, path: str) -> str:
        return f"/session/{self.session}{path}"

    def open(self, url: str) -> None:
        self._call("POST", self._s("/url"), {"url": url})

    def script(self, source: str, *args):
        return self._call("POST", self._s("/execute/sync"), {"script": source, "args": list(args)})

    def text(self) -> str:
        return self.script("return document.body ? document.body.innerText : '';")

    def wait_text(self, words: list[str], timeout_s: float = 60.0) -> str:
        """Wait until the page shows every word; return its text."""
        deadline, text = time.monotonic() + timeout_s, ""
        while time.monotonic() < deadline:
            text = self.text()
            if all(word in text for word in words):
                return text
            time.sleep(0.5)
        raise AssertionError(f"page never showed {words}; it showed:\n{text[:2000]}")

    def click_text(self, text: str, tag: str = "button", timeout_s: float = 30.0) -> None:
        """Click the last visible (innermost, or newest dialog's) `tag` element whose text is `text`."""
        xpath = f"//{tag}[normalize-space(.)={json.dumps(text, ensure_ascii=False)}]"
        find_visible = """
            const found = document.evaluate(
                arguments[0], document, null, XPathResult.ORDERED_NODE_SNAPSHOT_TYPE, null);
            for (let i = found.snapshotLength - 1; i >= 0; i--) {
                const node = found.snapshotItem(i);
                const box = node.getBoundingClientRect();
                if (box.width > 0 && box.height > 0
                    && getComputedStyle(node).visibility !== "hidden") return node;
            }
            return null;"""
        deadline = time.monotonic() + timeout_s
        while True:
            element = self.script(find_visible, xpath)
            if element:
                reference = next(iter(element.values()))  # the W3C element reference
                self._call("POST", self._s(f"/element/{reference}/click"))
                return
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"no visible {tag} reading {text!r} on {self.script('return location.href;')}"
                )
            time.sleep(0.5)

    def screenshot(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(self._call("GET", self._s("/screenshot"))))
        return path

    def close(self) -> None:
        try:
            self._call("DELETE", self._s(""))
        finally:
            stop_group(self.driver, grace_s=5)
            self._log.close()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
