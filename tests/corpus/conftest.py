"""A local HTTP server (127.0.0.1) with HTTP Range, that can cut a download part-way, and ABC-like
7z archives made from the real fixture's files."""

from __future__ import annotations

import hashlib
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from tests.conftest import ABC_SAMPLE


class ArchiveServer:
    """Serves ``files`` (name -> bytes). ``cut[name] = n``: the next n responses for ``name`` send
    half of what they announce, then close. Every request's Range header is logged."""

    def __init__(self):
        self.files: dict[str, bytes] = {}
        self.cut: dict[str, int] = {}
        self.requests: list[tuple[str, str | None]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                name = self.path.rsplit("/", 1)[-1]
                rng = self.headers.get("Range")
                server.requests.append((name, rng))
                data = server.files.get(name)
                if data is None:
                    self.send_error(404)
                    return
                start = int(rng.split("=")[1].split("-")[0]) if rng else 0
                body = data[start:]
                self.send_response(206 if rng else 200)
                if rng:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if server.cut.get(name, 0) > 0:
                    server.cut[name] -= 1
                    self.wfile.write(body[: len(body) // 2])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(body)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/abc"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def lists(self, folder: Path, md5_override: dict[str, str] | None = None) -> Path:
        """md5.yml and size.yml of the served files (an md5 replaced where ``md5_override`` says)."""
        folder.mkdir(parents=True, exist_ok=True)
        md5 = {n: hashlib.md5(d).hexdigest() for n, d in self.files.items()} | (md5_override or {})
        (folder / "md5.yml").write_text("".join(f"{n}: {h}\n" for n, h in sorted(md5.items())))
        (folder / "size.yml").write_text("".join(f"{n}: {len(d)}\n" for n, d in sorted(self.files.items())))
        return folder


@pytest.fixture
def archive_server():
    s = ArchiveServer()
    s.thread.start()
    yield s
    s.httpd.shutdown()
    s.httpd.server_close()


def make_7z(path: Path, members: dict[str, bytes]) -> bytes:
    """A 7z archive of ``members`` (arcname -> bytes); returns its bytes."""
    import py7zr

    src = path.with_suffix(".src")
    for name, data in members.items():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        (src / name).write_bytes(data)
    with py7zr.SevenZipFile(path, "w") as z:
        for name in members:
            z.write(src / name, arcname=name)
    return path.read_bytes()


def fixture_file(what: str) -> Path:
    return next(ABC_SAMPLE.glob(f"*_{what}_000.*"))
