"""The asset library: the HDRIs and textures of a recipe's pinned list, found and verified.

A pinned list (``wireframe100k.assets.pinned/1``, docs/render.md) names every asset a recipe may draw
with its files, their sha256 and its held-out split; ``recipe.AssetsConfig`` reads it, so draws
depend on the recipe alone, never on what else a machine's cache holds. Its files live under a root:

- ``bpy_datafiles``: the datafiles folder of the installed ``bpy`` (the eight HDRIs that ship with
  it), located from ``bpy``'s module spec without importing it;
- ``cache``: an asset cache, ``assets.cache_dir`` or else ``$WIREFRAME100K_ASSET_CACHE``.

Cache layout (what ``tools/fetch_assets.py`` writes, and what a test can write by hand)::

    CACHE/hdris/<name>.hdr | .exr              an equirectangular environment map
    CACHE/textures/<name>/color.<ext>          a tileable texture: its colour map (required)
    CACHE/textures/<name>/roughness.<ext>      and an optional roughness map

Held-out splits (as Kubric does) are written into the list when it is made (``pin_cache``): by a
stable hash of each name, with at least one asset of each kind in each held-out split.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import layout
from ..errors import RenderError
from ..recipe import PINNED_SCHEMA

HDRI_EXTS = (".hdr", ".exr")
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".exr", ".tif", ".tiff")
TEXTURE_ROLES = ("color", "roughness")
SPLITS = ("train", "val", "test")
CACHE_ENV = "WIREFRAME100K_ASSET_CACHE"


def name_hash(name: str) -> float:
    """Uniform in [0, 1) from sha256 of an asset name: its place in the held-out order."""
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little") / 2.0**64


def assign_splits(names, val_fraction: float, test_fraction: float) -> dict[str, str]:
    """``train`` / ``val`` / ``test`` for each of ``names`` (assets of one kind): the names in
    name-hash order, the first ``round(val_fraction * n)`` to val, the next ``round(test_fraction *
    n)`` to test, each at least 1 when its fraction is above 0 and there are 3 or more names."""
    order = sorted(set(names), key=lambda n: (name_hash(n), n))
    n = len(order)

    def count(fraction):
        k = round(fraction * n)
        return max(k, 1) if fraction > 0 and n >= 3 else k

    n_val = count(val_fraction)
    n_test = min(count(test_fraction), n - n_val)
    return {a: "val" if i < n_val else "test" if i < n_val + n_test else "train" for i, a in enumerate(order)}


@dataclass(frozen=True)
class Asset:
    """One asset: ``name``, ``kind`` (``hdri`` | ``texture``), ``files`` role -> path relative to
    the library root (``{"hdri": ...}`` or ``{"color": ..., "roughness": ...}``), ``split`` and
    ``sha256`` role -> hex digest (empty for a cache scan)."""

    name: str
    kind: str
    files: dict
    split: str = "train"
    sha256: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON-able reference a scene dict records (sorted roles, relative paths, checksums)."""
        return {"name": self.name, "files": {k: self.files[k] for k in sorted(self.files)},
                "sha256": {k: self.sha256[k] for k in sorted(self.sha256)}}


@dataclass(frozen=True)
class AssetLibrary:
    """Assets and the folder their files are relative to (``root`` None: the empty library)."""

    root: Path | None = None
    hdris: tuple[Asset, ...] = ()
    textures: tuple[Asset, ...] = field(default=())

    @classmethod
    def scan(cls, cache_dir) -> AssetLibrary:
        """What a cache folder holds (sorted by name, no checksums; a missing folder is empty):
        what ``pin_cache`` pins."""
        root = Path(cache_dir)
        hdris = []
        for p in sorted((root / "hdris").glob("*")):
            if p.is_file() and p.suffix.lower() in HDRI_EXTS and not p.name.startswith("."):
                hdris.append(Asset(p.stem, "hdri", {"hdri": p.relative_to(root).as_posix()}))
        textures = []
        for d in sorted((root / "textures").glob("*")):
            if not d.is_dir() or d.name.startswith("."):
                continue
            files = {}
            for p in sorted(d.iterdir()):
                if p.is_file() and p.stem in TEXTURE_ROLES and p.suffix.lower() in IMAGE_EXTS:
                    files.setdefault(p.stem, p.relative_to(root).as_posix())
            if "color" in files:
                textures.append(Asset(d.name, "texture", files))
        return cls(root=root, hdris=tuple(hdris), textures=tuple(textures))

    def for_split(self, split: str) -> AssetLibrary:
        """The assets of one split only."""
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
        return AssetLibrary(self.root, tuple(a for a in self.hdris if a.split == split),
                            tuple(a for a in self.textures if a.split == split))

    @property
    def names(self) -> set[str]:
        return {a.name for a in self.hdris + self.textures}


def bpy_datafiles() -> Path:
    """The datafiles folder of the installed ``bpy`` (``bpy/<X.Y>/datafiles``, what
    ``bpy.utils.system_resource('DATAFILES')`` returns), found without importing bpy."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise RenderError("the embedded HDRIs come with bpy, which is not installed "
                          "(pip install bpy==5.0.1, or set assets.library: none)", stage="scene")
    package = Path(list(spec.submodule_search_locations)[0])
    found = sorted(p for p in package.glob("*/datafiles")
                   if p.is_dir() and re.fullmatch(r"\d+\.\d+", p.parent.name))
    if len(found) != 1:
        raise RenderError(f"expected one <version>/datafiles folder in bpy, found {len(found)}",
                          path=package, stage="scene")
    return found[0]


def library_root(root_kind: str | None, cache_dir: str | None = None) -> Path | None:
    """The folder a pinned list's files are relative to: bpy's datafiles, or the asset cache
    (``cache_dir``, else ``$WIREFRAME100K_ASSET_CACHE``); None for no list."""
    if root_kind is None:
        return None
    if root_kind == "bpy_datafiles":
        return bpy_datafiles()
    cache = cache_dir or os.environ.get(CACHE_ENV)
    if not cache:
        raise RenderError(f"the pinned asset list lives in an asset cache, but neither assets.cache_dir "
                          f"nor ${CACHE_ENV} names one", stage="scene")
    return Path(cache).expanduser()


_verified: dict[tuple, str] = {}  # (path, size, mtime_ns) -> sha256: each file is hashed once per process


def sha256_file(path: Path) -> str:
    """sha256 of a file, remembered for as long as its size and modification time stay."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key not in _verified:
        _verified[key] = layout.sha256_file(path)
    return _verified[key]


def check_file(root: Path, rel: str, sha256: str, stage: str = "scene",
               remedy: str = "fetch it with tools/fetch_assets.py") -> Path:
    """``root / rel`` if it exists with checksum ``sha256``, else ``RenderError`` naming it and
    saying what to do (``remedy``)."""
    path = root / rel
    if not path.is_file():
        raise RenderError(f"pinned asset file missing ({remedy})", path=path, stage=stage)
    got = sha256_file(path)
    if got != sha256:
        raise RenderError(f"pinned asset file has sha256 {got}, the list says {sha256} ({remedy})",
                          path=path, stage=stage)
    return path


def load_library(cfg, cache_dir: str | None = None) -> AssetLibrary:
    """The pinned assets of ``cfg`` (a ``recipe.AssetsConfig``), all splits, every file checked
    (``RenderError`` for the first missing or altered one). ``cache_dir`` overrides the recipe's."""
    root = library_root(cfg.root, cache_dir or cfg.cache_dir)
    remedy = ("the list pins the files of bpy 5.0.1: install that version, or set assets.library: none"
              if cfg.root == "bpy_datafiles" else "fetch it with tools/fetch_assets.py")
    assets = []
    for a in cfg.pinned:
        for role, rel in a.files.items():
            check_file(root, rel, a.sha256[role], remedy=remedy)
        assets.append(Asset(a.name, a.kind, dict(a.files), a.split, dict(a.sha256)))
    return AssetLibrary(root, tuple(a for a in assets if a.kind == "hdri"),
                        tuple(a for a in assets if a.kind == "texture"))


def pin_cache(cache_dir, out_path, val_fraction: float = 0.1, test_fraction: float = 0.1,
              source: str = "", names=None) -> dict:
    """Write the pinned list (``root: cache``) of the assets ``cache_dir`` holds (only ``names``,
    when given), with each file's sha256 and a held-out split per kind (``assign_splits``),
    atomically to ``out_path``; returns it."""
    lib = AssetLibrary.scan(cache_dir)
    root = Path(cache_dir)
    keep = (lambda a: True) if names is None else (lambda a: a.name in set(names))  # noqa: E731
    entries = []
    for kind, group in (("hdri", [a for a in lib.hdris if keep(a)]), ("texture", [a for a in lib.textures if keep(a)])):
        splits = assign_splits([a.name for a in group], val_fraction, test_fraction)
        for a in group:
            entries.append({"name": a.name, "kind": kind, "split": splits[a.name], "files": a.files,
                            "sha256": {r: sha256_file(root / p) for r, p in a.files.items()},
                            "bytes": {r: (root / p).stat().st_size for r, p in a.files.items()}})
    data = {"schema": PINNED_SCHEMA, "source": source, "root": "cache", "assets": entries}
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    layout.atomic_write(out, (json.dumps(data, indent=2) + "\n").encode())
    return data
