"""Streamed shards: the same bytes as an in-memory tar, hashed as written, and a packer whose peak
memory does not grow with the shard (measured in a fresh process at two shard sizes)."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tarfile
from pathlib import Path

import fsspec

from wireframe100k.split.shards import model_files, tar_bytes, write_shard_stream

# Packs ``n`` models of ``files`` files of ``mb`` MiB each (hard links to one file, so the inputs
# cost no disk) and prints, in MiB, the growth of peak RSS over the packing (VmHWM from /proc) and
# the peak of the Python allocations it made (tracemalloc: where a held shard would show).
PACKER = r"""
import json, os, sys, tracemalloc
from pathlib import Path
from wireframe100k.split.shards import model_files, write_shard_stream

def hwm_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024

root, n, files, mb = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
blob = root / "blob.bin"
with open(blob, "wb") as f:
    for _ in range(mb):
        f.write(os.urandom(1 << 20))
models = []
for m in range(n):
    d = root / f"m{m:03d}"
    d.mkdir()
    for k in range(files):
        os.link(blob, d / f"v{k:03d}.rgb.png")
    models.append((f"{m:08d}", d))
before = hwm_mb()
tracemalloc.start()
info = write_shard_stream(str(root / "out"), 0, (x for mid, d in models for x in model_files(mid, d)),
                          [mid for mid, _ in models])
traced_peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
print(json.dumps({"growth_mb": hwm_mb() - before, "traced_peak_mb": traced_peak / 2**20, "bytes": info.bytes}))
"""


def _pack_peak(tmp: Path, models: int) -> dict:
    tmp.mkdir()
    p = subprocess.run([sys.executable, "-c", PACKER, str(tmp), str(models), "4", "4"],
                       capture_output=True, text=True, check=True)
    return json.loads(p.stdout)


def test_packer_peak_memory_is_independent_of_shard_size(tmp_path):
    small = _pack_peak(tmp_path / "small", 2)    # 2 models x 4 files x 4 MiB: 32 MiB shard
    large = _pack_peak(tmp_path / "large", 16)   # 256 MiB shard
    assert small["bytes"] > 32 * 2**20 and large["bytes"] > 256 * 2**20
    # Holding the shard would grow the peak by at least its size (256 MiB); streaming holds blocks.
    assert large["growth_mb"] < 16, large
    assert abs(large["growth_mb"] - small["growth_mb"]) < 8, (small, large)
    assert large["traced_peak_mb"] < 2 and small["traced_peak_mb"] < 2, (small, large)


def _models(tmp_path: Path) -> list[tuple[str, Path]]:
    out = []
    for m, sizes in (("a", (0, 5, 512)), ("b", (513, 70_000))):
        d = tmp_path / m
        d.mkdir()
        for k, size in enumerate(sizes):
            (d / f"f{k}.bin").write_bytes(os.urandom(size))
        (d / ".hidden.tmp-1").write_bytes(b"not a member")
        out.append((m, d))
    return out


def _in_memory(models):
    return [(name, path.read_bytes()) for mid, d in models for name, path in model_files(mid, d)]


def test_streamed_shard_is_byte_identical_and_its_hash_is_the_files(tmp_path):
    models = _models(tmp_path)
    reference = tar_bytes(_in_memory(models))
    info = write_shard_stream(str(tmp_path / "split"), 3, (x for mid, d in models for x in model_files(mid, d)),
                              ["a", "b"])
    data = (tmp_path / "split" / "shard-000003.tar").read_bytes()
    assert data == reference
    assert info.bytes == len(data) and info.sha256 == hashlib.sha256(data).hexdigest()
    assert info.model_ids == ("a", "b")
    with tarfile.open(tmp_path / "split" / "shard-000003.tar") as tar:
        assert tar.getnames() == ["a.f0.bin", "a.f1.bin", "a.f2.bin", "b.f0.bin", "b.f1.bin"]
    assert sorted(p.name for p in (tmp_path / "split").iterdir()) == ["shard-000003.tar"]


def test_streamed_shard_to_an_fsspec_url_and_no_temporary_left_on_error(tmp_path):
    models = _models(tmp_path)
    info = write_shard_stream("memory://wf15/split", 0, (x for mid, d in models for x in model_files(mid, d)),
                              ["a", "b"])
    fs = fsspec.filesystem("memory")
    assert fs.cat("/wf15/split/shard-000000.tar") == tar_bytes(
        _in_memory(models))
    assert info.bytes == fs.size("/wf15/split/shard-000000.tar")
    missing = [("a.gone", tmp_path / "no-such-file")]
    try:
        write_shard_stream("memory://wf15/split", 1, missing, ["a"])
    except FileNotFoundError:
        pass
    else:
        raise AssertionError("a missing member file must fail the shard")
    assert [p.rsplit("/", 1)[-1] for p in fs.ls("/wf15/split", detail=False)] == ["shard-000000.tar"]
