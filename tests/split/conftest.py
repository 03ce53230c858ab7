"""A smoke split built once per session (real CAD, real Blender renders, real masks, real shards)."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "recipes" / "smoke.yaml"


def cli(*args, check=True, **kw) -> subprocess.CompletedProcess:
    """Run ``wireframe100k ARGS`` in a fresh interpreter, as a user would."""
    p = subprocess.run([sys.executable, "-m", "wireframe100k", *map(str, args)], capture_output=True,
                       text=True, **kw)
    if check and p.returncode != 0:
        raise AssertionError(f"wireframe100k {' '.join(map(str, args))} exited {p.returncode}\n"
                             f"stdout:\n{p.stdout}\nstderr:\n{p.stderr}")
    return p


def member_hashes(split: Path, suffixes=None) -> dict[str, str]:
    """sha256 of every shard member (optionally only those whose name ends with a suffix)."""
    out = {}
    for tar_path in sorted(split.glob("shard-*.tar")):
        with tarfile.open(tar_path) as tar:
            for m in tar.getmembers():
                if suffixes is None or m.name.endswith(tuple(suffixes)):
                    out[m.name] = hashlib.sha256(tar.extractfile(m).read()).hexdigest()
    return out


# What docs/format.md section 4 promises to be byte-identical on a rebuild.
DETERMINISTIC = ("curves.json", "scene.json", "curves.npz", "view.json")


@pytest.fixture(scope="session")
def smoke_split(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke") / "split"
    cli("build", SMOKE, "--out", out, "--workers", "1", "--threads", "2", "--no-progress")
    return out


@pytest.fixture(scope="session")
def smoke_manifest(smoke_split) -> dict:
    return json.loads((smoke_split / "manifest.json").read_text())
