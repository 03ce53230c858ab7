"""tools/fetch_assets.py against a local HTTP server (127.0.0.1) serving small files the test makes:
download, sha256 check, resumption by HTTP Range (and restart where ranges are ignored), zip
unpacking into the cache layout the scene reads, manifest updates; plus the shipped manifests."""

from __future__ import annotations

import hashlib
import importlib.util
import io
import json
import re
import subprocess
import sys
import threading
import zipfile
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np
import pytest

from wireframe100k.recipe import Recipe
from wireframe100k.scene import AssetLibrary, assign_splits, load_library

REPO = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("fetch_assets", REPO / "tools" / "fetch_assets.py")
fetch = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fetch)


class _Server:
    """Serves ``files`` (path -> bytes); honours ``Range: bytes=N-`` when ``ranges``; logs requests."""

    def __init__(self):
        self.files: dict[str, bytes] = {}
        self.ranges = True
        self.requests: list[tuple[str, str | None]] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):
                rng = self.headers.get("Range")
                outer.requests.append((self.path, rng))
                body = outer.files.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                m = re.fullmatch(r"bytes=(\d+)-", rng or "")
                if m and outer.ranges:
                    start = int(m.group(1))
                    if start >= len(body):
                        self.send_error(416)
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
                    body = body[start:]
                else:
                    self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = _Server()
    yield s
    s.close()


def _hdr_bytes() -> bytes:
    ok, buf = cv2.imencode(".hdr", np.full((8, 16, 3), 0.5, np.float32))
    assert ok
    return buf.tobytes()


def _zip_bytes() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for role in ("Color", "Roughness", "NormalGL"):
            ok, png = cv2.imencode(".jpg", np.full((8, 8, 3), 100, np.uint8))
            z.writestr(f"Tex001_1K-JPG_{role}.jpg", png.tobytes())
    return buf.getvalue()


def _manifest(tmp_path, server, sha=True, name="m.json") -> Path:
    hdr, zp = _hdr_bytes(), _zip_bytes()
    server.files.update({"/HDRIs/sky_1k.hdr": hdr, "/get?file=Tex001_1K-JPG.zip": zp})
    sha256 = lambda b: hashlib.sha256(b).hexdigest() if sha else None  # noqa: E731
    data = {"schema": "wireframe100k.assets/1", "assets": [
        {"name": "sky", "kind": "hdri", "license": "CC0-1.0", "url": f"{server.url}/HDRIs/sky_1k.hdr",
         "sha256": sha256(hdr), "bytes": len(hdr) if sha else None},
        {"name": "Tex001", "kind": "texture", "license": "CC0-1.0", "archive": "zip",
         "url": f"{server.url}/get?file=Tex001_1K-JPG.zip",
         "maps": {"color": "*_Color.jpg", "roughness": "*_Roughness.jpg"},
         "sha256": sha256(zp), "bytes": len(zp) if sha else None}]}
    path = tmp_path / name
    path.write_text(json.dumps(data, indent=2))
    return path


def test_fetch_installs_the_cache_layout(tmp_path, server):
    m = _manifest(tmp_path, server)
    cache = tmp_path / "cache"
    assert fetch.main(["--manifest", str(m), "--cache", str(cache)]) == 0
    assert (cache / "hdris" / "sky.hdr").read_bytes() == server.files["/HDRIs/sky_1k.hdr"]
    assert sorted(p.name for p in (cache / "textures" / "Tex001").iterdir()) == ["color.jpg", "roughness.jpg"]
    assert list((cache / ".downloads").iterdir()) == []
    lib = AssetLibrary.scan(cache)
    assert lib.names == {"sky", "Tex001"} and lib.textures[0].files["roughness"].endswith("roughness.jpg")
    n = len(server.requests)
    assert fetch.main(["--manifest", str(m), "--cache", str(cache)]) == 0  # present: no download
    assert len(server.requests) == n


def test_interrupted_download_resumes_with_a_range_request(tmp_path, server):
    m = _manifest(tmp_path, server)
    body = server.files["/HDRIs/sky_1k.hdr"]
    cache = tmp_path / "cache"
    (cache / ".downloads").mkdir(parents=True)
    (cache / ".downloads" / "sky.part").write_bytes(body[:100])
    assert fetch.main(["--manifest", str(m), "--cache", str(cache), "--only", "sky"]) == 0
    assert server.requests == [("/HDRIs/sky_1k.hdr", "bytes=100-")]
    assert (cache / "hdris" / "sky.hdr").read_bytes() == body


def test_a_server_without_ranges_restarts_the_download(tmp_path, server):
    m = _manifest(tmp_path, server)
    server.ranges = False
    cache = tmp_path / "cache"
    (cache / ".downloads").mkdir(parents=True)
    (cache / ".downloads" / "sky.part").write_bytes(b"x" * 100)  # stale bytes: must not survive
    assert fetch.main(["--manifest", str(m), "--cache", str(cache), "--only", "sky"]) == 0
    assert (cache / "hdris" / "sky.hdr").read_bytes() == server.files["/HDRIs/sky_1k.hdr"]


def test_checksum_mismatch_leaves_nothing(tmp_path, server, capsys):
    m = _manifest(tmp_path, server)
    server.files["/HDRIs/sky_1k.hdr"] = b"#?RADIANCE\ncorrupted" + b"\0" * 50
    cache = tmp_path / "cache"
    assert fetch.main(["--manifest", str(m), "--cache", str(cache)]) == 1
    assert "sky: checksum mismatch" in capsys.readouterr().err
    assert not (cache / "hdris").exists() and not (cache / ".downloads" / "sky.part").exists()
    assert (cache / "textures" / "Tex001" / "color.jpg").is_file()  # the other asset still came


def test_errors_are_named(tmp_path, server, capsys):
    m = _manifest(tmp_path, server)
    del server.files["/get?file=Tex001_1K-JPG.zip"]
    assert fetch.main(["--manifest", str(m), "--cache", str(tmp_path / "c"), "--only", "Tex001"]) == 1
    assert "HTTP 404" in capsys.readouterr().err
    assert fetch.main(["--manifest", str(m), "--cache", str(tmp_path / "c"), "--only", "nope"]) == 1
    assert "not in any manifest: nope" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "wireframe100k.assets/1", "assets": [
        {"name": "x", "kind": "hdri", "license": "CC0-1.0", "url": "ftp://example.org/x.hdr"}]}))
    assert fetch.main(["--manifest", str(bad), "--cache", str(tmp_path / "c")]) == 1
    assert "must be http(s)" in capsys.readouterr().err


def test_update_manifest_records_checksums_via_the_command_line(tmp_path, server):
    m = _manifest(tmp_path, server, sha=False)
    r = subprocess.run([sys.executable, str(REPO / "tools" / "fetch_assets.py"), "--manifest", str(m),
                        "--cache", str(tmp_path / "cache"), "--update-manifest"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "has no sha256 for sky" in r.stdout and "recorded sha256 and size of 2 asset(s)" in r.stdout
    entries = {e["name"]: e for e in json.loads(m.read_text())["assets"]}
    body = server.files["/HDRIs/sky_1k.hdr"]
    assert entries["sky"]["sha256"] == hashlib.sha256(body).hexdigest() and entries["sky"]["bytes"] == len(body)


def test_shipped_manifests_are_valid_cc0_and_split():
    entries = [e for m in sorted((REPO / "assets_manifest").glob("*.json")) for e in fetch.load_manifest(m)]
    kinds = {e["kind"] for e in entries}
    assert kinds == {"hdri", "texture"} and len(entries) >= 10
    assert len({e["name"] for e in entries}) == len(entries)
    assert all(e["license"] == "CC0-1.0" and e["url"].startswith("https://") for e in entries)
    assert all(("sha256" in e) and ("bytes" in e) for e in entries)
    for kind in ("hdri", "texture"):  # pinned at the defaults, each split gets assets of each kind
        splits = assign_splits([e["name"] for e in entries if e["kind"] == kind], 0.1, 0.1)
        assert set(splits.values()) == {"train", "val", "test"}


def test_pin_writes_a_list_a_recipe_draws_from(tmp_path, server, capsys):
    m = _manifest(tmp_path, server)
    cache, listed = tmp_path / "cache", tmp_path / "lists" / "pinned.json"
    (cache / "hdris").mkdir(parents=True)
    (cache / "hdris" / "unlisted.hdr").write_bytes(server.files["/HDRIs/sky_1k.hdr"])
    assert fetch.main(["--manifest", str(m), "--cache", str(cache), "--pin", str(listed)]) == 0
    assert "pinned 2 asset(s)" in capsys.readouterr().out
    data = json.loads(listed.read_text())
    assert [(a["name"], a["kind"], a["split"]) for a in data["assets"]] == [
        ("sky", "hdri", "train"), ("Tex001", "texture", "train")]  # one of a kind stays train
    tex = data["assets"][1]
    assert tex["sha256"]["color"] == hashlib.sha256((cache / tex["files"]["color"]).read_bytes()).hexdigest()
    recipe = Recipe(name="x").with_overrides(assets={"library": str(listed), "cache_dir": str(cache)})
    assert load_library(recipe.assets).names == {"sky", "Tex001"}  # not the unlisted HDRI
    del server.files["/get?file=Tex001_1K-JPG.zip"]
    assert fetch.main(["--manifest", str(m), "--cache", str(tmp_path / "c2"), "--pin", str(tmp_path / "p2.json")]) == 1
    assert not (tmp_path / "p2.json").exists() and "not written" in capsys.readouterr().err
