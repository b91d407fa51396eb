"""The QR clock page: serves ``qr_clock.html`` and the host clock on 127.0.0.1.

The page draws the code itself (see the HTML), 30 times a second, from the browser clock
corrected to this server's ``time.time_ns()``, measured through ``GET /now`` (min-RTT of
several samples, repeated every 5 s). So the code shown is the host clock of the recorder
when it was drawn, without a network round trip per frame.
"""

from __future__ import annotations

import json
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

PAGE = (Path(__file__).with_name("qr_clock.html")).read_bytes()


class _Handler(BaseHTTPRequestHandler):
    server_version = "touchwild-qr-clock"

    def do_GET(self) -> None:
        if self.path == "/now":
            body = json.dumps({"host_time_ns": str(time.time_ns())}).encode()
            self._reply(body, "application/json")
        elif self.path in ("/", "/index.html"):
            self._reply(PAGE, "text/html; charset=utf-8")
        else:
            self.send_error(HTTPStatus.NOT_FOUND, "only / and /now are served")

    def _reply(self, body: bytes, content_type: str) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args) -> None:
        pass


class QrClockServer:
    """``with QrClockServer(port=0) as server: print(server.url)``; serves in a thread."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765) -> None:
        self.httpd = ThreadingHTTPServer((host, port), _Handler)
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="qr-clock", daemon=True)

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}/"

    def __enter__(self) -> QrClockServer:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
