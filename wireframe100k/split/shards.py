"""Shards (docs/format.md section 4): deterministic POSIX tars of model folders, written atomically.

A member is ``<model_id>.<file>`` (e.g. ``00000050.v003.rgb.png``), so webdataset's key is the
model id. Tar headers carry no time, owner or mode that varies, so the same files give the same
bytes. A shard is written under a temporary name and renamed only when complete, through fsspec,
so the output can be a local path or any fsspec URL.

``write_shard_stream`` streams the tar to its target: each member is copied from its file in
tarfile's 16 KiB blocks and the sha256 is taken from the bytes as they are written, so the
packer's memory does not grow with the shard (a 1.2 GB shard used to be held whole three times).
"""

from __future__ import annotations

import hashlib
import io
import tarfile
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import fsspec

SHARD_PATTERN = "shard-{:06d}.tar"
TMP_MARK = ".tmp-"
# The split's folder of per-shard records, QA figures and leases (named by ``shard_stem``).
RECORDS_DIR = "_shards"


def shard_name(index: int) -> str:
    return SHARD_PATTERN.format(index)


def shard_stem(index: int) -> str:
    """``shard-NNNNNN``: the shard's name without ``.tar``, which its record, QA, lease, work and
    log names share."""
    return shard_name(index)[:-len(".tar")]


@dataclass(frozen=True)
class ShardInfo:
    name: str
    sha256: str
    bytes: int
    model_ids: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"name": self.name, "sha256": self.sha256, "bytes": self.bytes,
                "model_ids": list(self.model_ids)}


def model_files(model_id: str, model_dir) -> list[tuple[str, Path]]:
    """The shard members of one unpacked model folder, ``(member name, path)``, in file-name order
    (files only, hidden temporaries left out)."""
    files = sorted(p for p in Path(model_dir).iterdir() if p.is_file() and not p.name.startswith("."))
    return [(f"{model_id}.{p.name}", p) for p in files]


# A member's data: bytes in memory, or a local file read in blocks as it is written.
MemberData = bytes | Path


def _member_info(name: str, size: int) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size = size
    info.mtime = 0
    info.mode = 0o644
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    return info


def write_tar(fileobj, members: Iterable[tuple[str, MemberData]]) -> None:
    """Write a deterministic tar of (name, bytes or path) members, in the order given, to the
    writable ``fileobj``; a path is copied in blocks, never read whole."""
    with tarfile.open(fileobj=fileobj, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in members:
            if isinstance(data, Path):
                with open(data, "rb") as f:
                    tar.addfile(_member_info(name, data.stat().st_size), f)
            else:
                tar.addfile(_member_info(name, len(data)), io.BytesIO(data))


def tar_bytes(members: Iterable[tuple[str, bytes]]) -> bytes:
    """A deterministic tar of (name, data) members, in the order given."""
    buf = io.BytesIO()
    write_tar(buf, members)
    return buf.getvalue()


def write_shard(out_url: str, index: int, models: Iterable[tuple[str, str | Path]]) -> ShardInfo:
    """Pack model folders ``(model_id, dir)`` into ``<out_url>/shard-NNNNNN.tar`` atomically."""
    models = list(models)
    return write_shard_stream(out_url, index, (m for model_id, d in models for m in model_files(model_id, d)),
                              [model_id for model_id, _ in models])


class _HashingWriter:
    """A write-only file that passes bytes on to ``f`` and keeps their sha256 and count."""

    def __init__(self, f):
        self._f = f
        self.sha256 = hashlib.sha256()
        self.bytes = 0

    def write(self, data) -> int:
        self._f.write(data)
        self.sha256.update(data)
        self.bytes += len(data)
        return len(data)

    def tell(self) -> int:
        return self.bytes


def write_shard_stream(out_url: str, index: int, members: Iterable[tuple[str, MemberData]],
                       model_ids) -> ShardInfo:
    """Stream the tar of ``members`` as shard ``index`` under ``out_url``: written under a
    temporary name, hashed as it is written, then renamed. Same bytes as ``tar_bytes``; the
    memory it holds is tarfile's copy buffer, whatever the shard's size."""
    name = shard_name(index)
    fs, root = fsspec.core.url_to_fs(out_url)
    fs.makedirs(root, exist_ok=True)
    path = f"{root.rstrip('/')}/{name}"
    tmp = f"{path}{TMP_MARK}{uuid.uuid4().hex[:8]}"
    try:
        with fs.open(tmp, "wb") as f:
            out = _HashingWriter(f)
            write_tar(out, members)
        fs.mv(tmp, path)
    except BaseException:
        if fs.exists(tmp):
            fs.rm(tmp)
        raise
    return ShardInfo(name=name, sha256=out.sha256.hexdigest(), bytes=out.bytes, model_ids=tuple(model_ids))


def write_atomic(fs, path: str, data: bytes) -> None:
    """Write ``data`` on filesystem ``fs`` under a unique temporary name beside ``path``, then
    move it to ``path``: readers see the whole file or none, and a crash leaves only a ``.tmp-``."""
    write_atomic_with(fs, path, lambda f: f.write(data))


def write_atomic_with(fs, path: str, write: Callable) -> None:
    """``write_atomic`` of what ``write(f)`` writes to the open file ``f`` (a tar streamed in)."""
    tmp = f"{path}{TMP_MARK}{uuid.uuid4().hex[:8]}"
    with fs.open(tmp, "wb") as f:
        write(f)
    fs.mv(tmp, path)
