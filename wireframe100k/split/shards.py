"""Shards (docs/format.md section 4): deterministic POSIX tars of model folders, written atomically.

A member is ``<model_id>.<file>`` (e.g. ``00000050.v003.rgb.png``), so webdataset's key is the
model id. Tar headers carry no time, owner or mode that varies, so the same files give the same
bytes. A shard is written under a temporary name and renamed only when complete, through fsspec,
so the output can be a local path or any fsspec URL.
"""

from __future__ import annotations

import hashlib
import io
import tarfile
import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import fsspec

SHARD_PATTERN = "shard-{:06d}.tar"
TMP_MARK = ".tmp-"


def shard_name(index: int) -> str:
    return SHARD_PATTERN.format(index)


@dataclass(frozen=True)
class ShardInfo:
    name: str
    sha256: str
    bytes: int
    model_ids: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"name": self.name, "sha256": self.sha256, "bytes": self.bytes,
                "model_ids": list(self.model_ids)}


def model_members(model_id: str, model_dir) -> list[tuple[str, bytes]]:
    """The shard members of one unpacked model folder, in file-name order."""
    files = sorted(p for p in Path(model_dir).iterdir() if p.is_file() and not p.name.startswith("."))
    return [(f"{model_id}.{p.name}", p.read_bytes()) for p in files]


def tar_bytes(members: Iterable[tuple[str, bytes]]) -> bytes:
    """A deterministic tar of (name, data) members, in the order given."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in members:
            info = tarfile.TarInfo(name)
            info.size = len(data)
            info.mtime = 0
            info.mode = 0o644
            info.uid = info.gid = 0
            info.uname = info.gname = ""
            tar.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def write_shard(out_url: str, index: int, models: Iterable[tuple[str, str | Path]]) -> ShardInfo:
    """Pack model folders ``(model_id, dir)`` into ``<out_url>/shard-NNNNNN.tar`` atomically."""
    models = list(models)
    data = tar_bytes(m for model_id, d in models for m in model_members(model_id, d))
    return write_shard_bytes(out_url, index, data, [model_id for model_id, _ in models])


def write_atomic(fs, path: str, data: bytes) -> None:
    """Write ``data`` on filesystem ``fs`` under a unique temporary name beside ``path``, then
    move it to ``path``: readers see the whole file or none, and a crash leaves only a ``.tmp-``."""
    tmp = f"{path}{TMP_MARK}{uuid.uuid4().hex[:8]}"
    with fs.open(tmp, "wb") as f:
        f.write(data)
    fs.mv(tmp, path)


def write_shard_bytes(out_url: str, index: int, data: bytes, model_ids) -> ShardInfo:
    """Write ready tar bytes as shard ``index`` under ``out_url``: a temporary name, then rename."""
    name = shard_name(index)
    fs, root = fsspec.core.url_to_fs(out_url)
    fs.makedirs(root, exist_ok=True)
    write_atomic(fs, f"{root.rstrip('/')}/{name}", data)
    return ShardInfo(name=name, sha256=hashlib.sha256(data).hexdigest(), bytes=len(data),
                     model_ids=tuple(model_ids))
