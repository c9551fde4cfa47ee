"""The local web server of ``printprep view``: the standard library's ThreadingHTTPServer on 127.0.0.1.

It serves the page and its bundled scripts from ``static/`` (a fixed list of names: no path from a request
is opened) and a small JSON API over an ``Explorer``. The meshing runs on the explorer's worker thread, so
every request is answered at once. Requests whose Host is not this server's loopback address are refused
(a web page elsewhere cannot reach it by DNS rebinding); a POST must be JSON from this origin (a page
elsewhere cannot post to it without a preflight, which is not answered). An error reaches the page as one
line; a traceback goes to the terminal only.
"""

from __future__ import annotations

import json
import re
import sys
import traceback
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from printprep.errors import PrintprepError
from printprep.view.explorer import Explorer

__all__ = ["make_server", "STATIC", "FILES"]

STATIC = Path(__file__).with_name("static")
FILES = {  # what the page may fetch: name -> content type
    "index.html": "text/html; charset=utf-8",
    "page.js": "text/javascript; charset=utf-8",
    "page.css": "text/css; charset=utf-8",
    "viewer.min.js": "text/javascript; charset=utf-8",
    "THREE-LICENSE": "text/plain; charset=utf-8",
}
MAX_BODY = 1 << 16
JOB = re.compile(r"^/api/job/(\d{1,9})(/mesh)?$")


class _Handler(BaseHTTPRequestHandler):
    server: _Server  # HTTP/1.0: a connection per request, so that stopping waits for no idle browser connection

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the standard library's name
        if self.server.verbose:
            sys.stderr.write("view: " + format % args + "\n")

    # ------------------------------------------------------------ replies
    def _send(self, status: int, body: bytes, kind: str) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, data: Any, status: int = 200) -> None:
        self._send(status, json.dumps(data).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json({"error": message}, status)

    def _allowed(self) -> bool:
        host = self.headers.get("Host", "")
        if host not in self.server.hosts:
            self._error(HTTPStatus.FORBIDDEN, "this server answers only on its own loopback address")
            return False
        return True

    # ------------------------------------------------------------ routes
    def do_GET(self) -> None:  # noqa: N802 - the standard library's name
        if not self._allowed():
            return
        try:
            self._get(self.path.split("?", 1)[0])
        except PrintprepError as exc:
            self._error(HTTPStatus.NOT_FOUND, str(exc))
        except Exception:  # noqa: BLE001 - the page gets one line, the terminal the traceback
            traceback.print_exc()
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, "internal error; see the terminal")

    def _get(self, path: str) -> None:
        explorer = self.server.explorer
        if path in ("/", "/index.html"):
            path = "/static/index.html"
        if path.startswith("/static/"):
            name = path[len("/static/"):]
            if name not in FILES:
                self._error(HTTPStatus.NOT_FOUND, "no such file")
                return
            self._send(200, (STATIC / name).read_bytes(), FILES[name])
            return
        if path == "/api/state":
            self._json(explorer.state())
            return
        if path == "/api/points":
            self._send(200, explorer.points_bytes(), "application/octet-stream")
            return
        m = JOB.match(path)
        if m:
            job = explorer.job(int(m.group(1)))
            if m.group(2):
                if not job.payload:
                    self._error(HTTPStatus.NOT_FOUND, "that mesh is not ready (or no longer kept)")
                    return
                self._send(200, job.payload, "application/octet-stream")
            else:
                data = job.to_dict()
                data["command"] = explorer.command(job) if explorer.kind == "cloud" and job.alpha else ""
                self._json(data)
            return
        self._error(HTTPStatus.NOT_FOUND, "no such page")

    def do_POST(self) -> None:  # noqa: N802
        if not self._allowed():
            return
        origin = self.headers.get("Origin")
        if origin is not None and origin not in self.server.origins:
            self._error(HTTPStatus.FORBIDDEN, "requests from other pages are refused")
            return
        if not self.headers.get("Content-Type", "").startswith("application/json"):
            self._error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "send JSON")
            return
        try:
            length = int(self.headers.get("Content-Length", "0"))
            if not 0 <= length <= MAX_BODY:
                raise ValueError
            body = json.loads(self.rfile.read(length) or b"{}")
            if not isinstance(body, dict):
                raise ValueError
        except ValueError:
            self._error(HTTPStatus.BAD_REQUEST, "the request is not a JSON object")
            return
        try:
            self._post(self.path, body)
        except PrintprepError as exc:
            self._error(HTTPStatus.BAD_REQUEST, str(exc))
        except Exception:  # noqa: BLE001
            traceback.print_exc()
            self._error(HTTPStatus.INTERNAL_SERVER_ERROR, "internal error; see the terminal")

    def _post(self, path: str, body: dict[str, Any]) -> None:
        explorer = self.server.explorer
        if path == "/api/mesh":
            job = explorer.request(str(body.get("alpha", "auto")), bool(body.get("solid", True)))
            self._json(job.to_dict())
        elif path == "/api/export":
            name = body.get("name")
            done = explorer.export(int(body.get("job", -1)), str(name) if name else None)
            self._json(done)
        else:
            self._error(HTTPStatus.NOT_FOUND, "no such action")


class _Server(ThreadingHTTPServer):
    daemon_threads = False  # server_close() waits for the requests in flight (a Write finishes, atomically)
    block_on_close = True
    explorer: Explorer
    hosts: set[str]
    origins: set[str]
    verbose: bool


def make_server(explorer: Explorer, port: int = 0, *, verbose: bool = False) -> _Server:
    """A server bound to 127.0.0.1 (``port`` 0: a free one); ``serve_forever`` runs it."""
    server = _Server(("127.0.0.1", port), _Handler)
    real = server.server_address[1]
    server.explorer, server.verbose = explorer, verbose
    server.hosts = {f"127.0.0.1:{real}", f"localhost:{real}"}
    server.origins = {f"http://{h}" for h in server.hosts}
    return server
