"""The asset library: HDRIs and textures present in a cache folder, and their held-out splits.

Cache layout (what ``tools/fetch_assets.py`` writes, and what a test can write by hand)::

    CACHE/hdris/<name>.hdr | .exr              an equirectangular environment map
    CACHE/textures/<name>/color.<ext>          a tileable texture: its colour map (required)
    CACHE/textures/<name>/roughness.<ext>      and an optional roughness map

Held-out splits (as Kubric does): an asset belongs to ``val`` or ``test`` by a stable hash of its
name alone, so the same asset is held out on every machine and whatever else the cache holds; a
split's scenes draw only from that split's assets.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import RenderError

HDRI_EXTS = (".hdr", ".exr")
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".exr", ".tif", ".tiff")
TEXTURE_ROLES = ("color", "roughness")
SPLITS = ("train", "val", "test")


def asset_split(name: str, val_fraction: float, test_fraction: float) -> str:
    """``train``, ``val`` or ``test`` for an asset, from sha256 of its name (uniform in [0, 1))."""
    u = int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little") / 2.0**64
    if u < val_fraction:
        return "val"
    if u < val_fraction + test_fraction:
        return "test"
    return "train"


@dataclass(frozen=True)
class Asset:
    """One asset: ``name``, ``kind`` (``hdri`` | ``texture``), ``files`` role -> path relative to
    the cache (``{"hdri": ...}`` or ``{"color": ..., "roughness": ...}``), ``split``."""

    name: str
    kind: str
    files: dict
    split: str

    def to_dict(self) -> dict:
        """The JSON-able reference a scene dict records (sorted roles, relative paths)."""
        return {"name": self.name, "files": {k: self.files[k] for k in sorted(self.files)}}


@dataclass(frozen=True)
class AssetLibrary:
    """What a cache folder holds. ``root`` is None for the empty library (procedural fallbacks)."""

    root: Path | None = None
    hdris: tuple[Asset, ...] = ()
    textures: tuple[Asset, ...] = field(default=())

    @classmethod
    def scan(cls, cache_dir, val_fraction: float = 0.1, test_fraction: float = 0.1) -> AssetLibrary:
        """List the assets present under ``cache_dir`` (sorted by name; a missing folder is empty)."""
        root = Path(cache_dir)
        hdris = []
        for p in sorted((root / "hdris").glob("*")):
            if p.is_file() and p.suffix.lower() in HDRI_EXTS and not p.name.startswith("."):
                hdris.append(Asset(p.stem, "hdri", {"hdri": p.relative_to(root).as_posix()},
                                   asset_split(p.stem, val_fraction, test_fraction)))
        textures = []
        for d in sorted((root / "textures").glob("*")):
            if not d.is_dir() or d.name.startswith("."):
                continue
            files = {}
            for p in sorted(d.iterdir()):
                if p.is_file() and p.stem in TEXTURE_ROLES and p.suffix.lower() in IMAGE_EXTS:
                    files.setdefault(p.stem, p.relative_to(root).as_posix())
            if "color" in files:
                textures.append(Asset(d.name, "texture", files,
                                      asset_split(d.name, val_fraction, test_fraction)))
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

    def require(self, names) -> None:
        """Raise ``RenderError`` naming every asset of ``names`` that is not present."""
        missing = sorted(set(names) - self.names)
        if missing:
            where = self.root if self.root is not None else "(no asset cache: assets.cache_dir is unset)"
            raise RenderError(f"required assets missing from the asset cache: {', '.join(missing)} "
                              "(fetch them with tools/fetch_assets.py)", path=where)


def load_library(cfg) -> AssetLibrary:
    """The library of ``cfg`` (a ``recipe.AssetsConfig``), all splits, after checking
    ``cfg.required`` (``RenderError`` naming the missing ones)."""
    if cfg.cache_dir is None:
        lib = AssetLibrary()
    else:
        lib = AssetLibrary.scan(cfg.cache_dir, cfg.val_fraction, cfg.test_fraction)
    lib.require(cfg.required)
    return lib
