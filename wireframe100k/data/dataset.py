"""``Wireframe100K``: the torch IterableDataset over shards, on a webdataset pipeline; ``collate``.

Pipeline per iteration (``__iter__``), rebuilt from (seed, epoch) every time so that a DataLoader
worker (which gets a fresh copy of the dataset each epoch) needs no other state:

1. shard list: ``wds.SimpleShardList`` shuffled by (seed, epoch), identical on every rank, or
   ``wds.ResampledShards`` (``resample=True``: shards drawn with replacement, endless unless
   ``epoch_length``);
2. ``split_by_node`` (``rank`` / ``world_size`` given, else ``torch.distributed`` or the
   ``RANK`` / ``WORLD_SIZE`` variables) then ``wds.split_by_worker``: every shard goes to exactly
   one (rank, worker), so each model is seen exactly once per epoch across all of them;
3. shard tars read (``reader.iter_shard_members``); the sample's views are chosen from the
   member names, and only their members are read (local shards) or kept (streamed URLs);
4. ``wds.shuffle`` over a small buffer of models (seeded by seed, epoch, rank, worker);
5. each sample planned (``samples.plan_sample``: augmentation draws, curve instances), then its
   chosen views decoded, warped and written straight into its tensors (``fill_sample``), or with
   ``batch_views`` into its place in a batch of consecutive samples (``collate_plans``).

Randomness of a sample (its views, augmentation) comes from ``recipe.model_rng(seed, model_id,
"data/epoch<E>")``: the same model gets the same views in an epoch however shards are spread over
ranks and workers. The order of samples depends on the number of workers.

Errors: a truncated shard or a corrupt member raises ``DataError`` naming the shard and member; with
``on_error="skip"`` it is a warning instead and iteration goes on (a truncated shard keeps the
models read before the damage).
"""

from __future__ import annotations

import itertools
import random
import warnings
from collections.abc import Iterator, Sequence

import numpy as np
import torch
import webdataset as wds
from torch.utils.data import IterableDataset, get_worker_info

from .. import layout
from ..errors import DataError
from ..recipe import model_rng, model_seed
from .reader import decode_model, iter_shard_members, member_views, shard_urls, view_of
from .samples import ZEROED, choose_views, fill_sample, plan_sample
from .shm import DEFAULT_POOL_BYTES, worker_pool, zero_fill
from .transforms import Augment

ON_ERROR = ("raise", "skip")
_MODEL_FILES = (layout.CURVES_FILE, layout.SCENE_FILE)  # the per-model members a sample decodes


class Wireframe100K(IterableDataset):
    """Samples of Wireframe-100K models (one model each; keys in the ``collate`` docstring).

    ``source``: a split folder (with ``manifest.json``), one shard, or a list of shard paths /
    fsspec URLs. ``views``: V, or an inclusive range (lo, hi) to draw V from per sample;
    ``view_ids``: an explicit list of view indices instead (evaluation). ``size``: output (H, W);
    ``augment``: an ``Augment`` (random scale / crop / blur per view) or None. ``masks``:
    "dense" (``curve_masks`` (V, Q, H, W) bool) or "sparse" (only ``curve_pixels`` (N, 4) rows
    v, q, y, x). ``image_dtype``: "float32" ([0, 1]) or "uint8" (0-255: a quarter of the bytes
    to move; divide on the GPU). ``curve_points``: P, points per curve. ``shuffle``: shard
    order and a buffer of ``shuffle_buffer`` models. ``resample``: draw shards with replacement
    (endless unless ``epoch_length`` items: samples, or batches with ``batch_views``). ``rank`` /
    ``world_size``: this process's share (default from ``torch.distributed``). ``on_error``:
    "raise" or "skip" (warn and go on). ``batch_views``: yield ``collate``d batches of consecutive
    samples holding at most that many views together (the paper's 48 images per batch; a sample
    with more views is a batch of its own), packed inside the DataLoader workers, so the main
    process gets them without a copy.
    ``shm_pool_bytes``: idle shared memory each DataLoader worker keeps for reuse (``data.shm``;
    0: a fresh block per sample, the torch default).
    """

    def __init__(self, source, views=(2, 12), seed: int = 0, *, view_ids: Sequence[int] | None = None,
                 size: tuple[int, int] | None = None, augment: Augment | None = None, masks: str = "dense",
                 image_dtype: str = "float32",
                 curve_points: int = 64, shuffle: bool = True, shuffle_buffer: int = 4,
                 resample: bool = False, epoch_length: int | None = None,
                 rank: int | None = None, world_size: int | None = None, on_error: str = "raise",
                 batch_views: int | None = None, shm_pool_bytes: int = DEFAULT_POOL_BYTES):
        super().__init__()
        if isinstance(source, (list, tuple)):
            self.urls = [str(u) for u in source]
        else:
            self.urls = shard_urls(source)
        if not self.urls:
            raise DataError("no shards", path=None if isinstance(source, (list, tuple)) else source)
        if on_error not in ON_ERROR:
            raise ValueError(f"on_error must be one of {ON_ERROR}, got {on_error!r}")
        if masks not in ("dense", "sparse"):
            raise ValueError(f"masks must be 'dense' or 'sparse', got {masks!r}")
        lo, hi = (views, views) if isinstance(views, int) else views
        if view_ids is None and not 1 <= lo <= hi:
            raise ValueError(f"views must be V >= 1 or a range 1 <= lo <= hi, got {views!r}")
        if (rank is None) != (world_size is None) or (rank is not None and not 0 <= rank < world_size):
            raise ValueError(f"rank and world_size go together with 0 <= rank < world_size, "
                             f"got {rank}, {world_size}")
        self.views, self.view_ids, self.seed = views, None if view_ids is None else list(view_ids), seed
        self.size, self.augment, self.masks, self.curve_points = size, augment, masks, curve_points
        if image_dtype not in ("float32", "uint8"):
            raise ValueError(f"image_dtype must be 'float32' or 'uint8', got {image_dtype!r}")
        self.image_dtype = image_dtype
        self.shuffle, self.shuffle_buffer = shuffle, shuffle_buffer
        self.resample, self.epoch_length = resample, epoch_length
        self.rank, self.world_size, self.on_error = rank, world_size, on_error
        if batch_views is not None and batch_views < 1:
            raise ValueError(f"batch_views must be >= 1, got {batch_views!r}")
        self.batch_views, self.shm_pool_bytes = batch_views, int(shm_pool_bytes)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Reshuffle and redraw views and augmentations for ``epoch`` (call before iterating;
        with ``persistent_workers=True`` the workers keep the epoch they started with)."""
        self.epoch = int(epoch)

    # --- pipeline stages ----------------------------------------------------------------------
    def _node(self) -> tuple[int, int]:
        if self.rank is not None:
            return self.rank, self.world_size
        rank, world, _, _ = wds.utils.pytorch_worker_info()
        return rank, world

    def _split_by_node(self, src):
        if self.rank is None:
            yield from wds.split_by_node(src)
        else:
            yield from itertools.islice(src, self.rank, None, self.world_size)

    def _worker_seed(self) -> int:
        info = get_worker_info()
        rank, _ = self._node()
        return model_seed(self.seed, f"data/epoch{self.epoch}/rank{rank}/worker{info.id if info else 0}")

    def _fail(self, err: DataError, url: str | None = None) -> None:
        """Raise or warn (``on_error``); an error that names no file is said to be in shard ``url``."""
        if url is not None and not err.path:
            err = DataError(err.message, path=url)
        if self.on_error == "raise":
            raise err
        warnings.warn(f"skipping: {err}", stacklevel=3)

    def _models(self, src):
        """Shard URLs -> (url, model_id, {file: bytes} of the chosen views, chosen views, rng).

        The views are chosen from the member names, so the other views are never read from a
        local shard (and never decoded from any)."""
        for item in src:
            url = item["url"]
            picked: dict[str, tuple] = {}

            def select(key: str, names: list[str], picked=picked, url=url) -> list[str]:
                rng = model_rng(self.seed, key, f"data/epoch{self.epoch}")
                try:
                    chosen = choose_views(member_views(names), self.views, self.view_ids, rng)
                except DataError as e:
                    picked[key] = (DataError(f"model {key}: {e.message}", path=url),)
                    return []
                picked[key] = (chosen, rng)
                keep = set(chosen)
                return [n for n in names if n in _MODEL_FILES or view_of(n) in keep]  # not mesh.ply

            try:
                for key, files in iter_shard_members(url, select=select):
                    got = picked.pop(key)
                    if len(got) == 1:
                        self._fail(got[0])
                        continue
                    yield (url, key, files, *got)
            except DataError as e:
                self._fail(e)

    def _plans(self, src):
        """-> (url, ``SamplePlan``); the images are decoded later, straight into their place."""
        for url, key, files, chosen, rng in src:
            try:
                model = decode_model(key, files, views=chosen, where=url, lazy_images=True)
                yield url, plan_sample(model, size=self.size, augment=self.augment, rng=rng,
                                       n_curve_points=self.curve_points, masks=self.masks,
                                       image_dtype=self.image_dtype)
            except DataError as e:
                self._fail(e, url)

    def _samples(self, src):
        for url, plan in src:
            out = new_tensors(_torch_spec(plan), set(ZEROED), self.shm_pool_bytes)
            try:
                fill_sample(plan, {k: t.numpy() for k, t in out.items()})
            except DataError as e:
                self._fail(e, url)
                continue
            out["model_id"] = plan.model_id
            yield out

    def _batches(self, src):
        for group in pack_views(src, self.batch_views, count=lambda item: item[1].n_views):
            while group:  # a sample whose images fail to decode leaves, and the batch is laid out again
                try:
                    yield collate_plans([plan for _, plan in group], self.shm_pool_bytes)
                    break
                except _SampleFailed as e:
                    url, _ = group.pop(e.index)
                    self._fail(e.error, url)

    def pipeline(self) -> wds.DataPipeline:
        """The webdataset pipeline of the current epoch (what ``__iter__`` runs)."""
        if self.resample:
            stages = [wds.ResampledShards(self.urls, seed=model_seed(self.seed, f"data/epoch{self.epoch}"),
                                          deterministic=True,
                                          worker_seed=self._worker_seed)]
        else:
            order = model_seed(self.seed, f"data/shards/epoch{self.epoch}") if self.shuffle else None
            stages = [wds.SimpleShardList(self.urls, seed=order), self._split_by_node, wds.split_by_worker]
        stages.append(self._models)
        if self.shuffle and self.shuffle_buffer > 1:
            stages.append(wds.shuffle(self.shuffle_buffer, initial=self.shuffle_buffer,
                                      rng=random.Random(self._worker_seed())))
        stages += [self._plans, self._batches if self.batch_views else self._samples]
        pipe = wds.DataPipeline(*stages)
        return pipe.with_epoch(self.epoch_length) if self.epoch_length else pipe

    def __iter__(self) -> Iterator[dict]:
        return iter(self.pipeline())


def pack_views(samples, batch_views: int, count):
    """Group consecutive samples so that each group holds at most ``batch_views`` views (at least
    one sample, however many views it has; ``count(sample)`` gives its views): lists of samples."""
    group, n = [], 0
    for s in samples:
        v = count(s)
        if group and n + v > batch_views:
            yield group
            group, n = [], 0
        group.append(s)
        n += v
    if group:
        yield group


def _torch_spec(plan) -> dict[str, tuple[tuple[int, ...], torch.dtype]]:
    """A ``SamplePlan``'s {key: (shape, numpy dtype)} with torch dtypes."""
    return {k: (shape, torch.from_numpy(np.empty(0, dt)).dtype) for k, (shape, dt) in plan.spec.items()}


def new_tensors(spec: dict[str, tuple[tuple[int, ...], torch.dtype]], zero=(),
                pool_bytes: int = DEFAULT_POOL_BYTES) -> dict[str, torch.Tensor]:
    """Tensors ``{key: (shape, dtype)}``, zero-filled for the keys in ``zero`` (the others are to be
    overwritten whole). Inside a DataLoader worker they are views of one shared-memory block lent
    by the worker's ``shm.SharedBlockPool`` (``pool_bytes`` of blocks; 0: a fresh block each
    time), so handing them to the main process copies nothing and a reused block costs no page
    faults."""
    if get_worker_info() is None:
        return {k: (torch.zeros if k in zero else torch.empty)(shape, dtype=dt)
                for k, (shape, dt) in spec.items()}
    return worker_pool(pool_bytes).new_tensors(spec, zero)


_PAD = {"view_ids": -1, "curve_ids": -1, "curve_types": -1}
_PREFILLED = (*_PAD, "K", "w2c")  # padded with -1 / identities, filled whole before the samples
_PER_VIEW = ("view_ids", "images", "depth", "fg", "K", "w2c", "curve_masks")


def _zero_outside(dst: torch.Tensor, shape) -> None:
    """Zero ``dst`` outside its leading ``shape`` box: the padding, and only it (a pooled block
    holds old data, and zeroing the whole batch would cost as much as filling it)."""
    for d, n in enumerate(shape):
        if n < dst.shape[d]:
            zero_fill(dst[(*map(slice, shape[:d]), slice(n, None))])


def _new_batch(items: list[dict], pool_bytes: int = DEFAULT_POOL_BYTES) -> dict:
    """The batch tensors for samples of shapes ``items`` [{key: (shape, torch dtype)}], with the
    padding of ``view_ids``, ``curve_*`` ids, ``K`` and ``w2c`` filled in and the valid flags set;
    everything else is written by ``_batch_slot``."""
    sizes = {tuple(it["images"][0][-2:]) for it in items}
    if len(sizes) > 1:
        raise DataError(f"collate: images differ in size {sorted(sizes)}; pass size=(H, W) to the dataset")
    B = len(items)
    n_views = [it["view_ids"][0][0] for it in items]
    n_curves = [it["curve_ids"][0][0] for it in items]
    vmax, qmax = max(n_views), max(n_curves)
    spec = {"view_valid": ((B, vmax), torch.bool), "curve_valid": ((B, qmax), torch.bool),
            "curve_pixels": ((sum(it["curve_pixels"][0][0] for it in items), 5), torch.int64)}
    for k, (ref, dtype) in items[0].items():
        if k == "curve_pixels":
            continue
        shape = list(ref)
        if k == "curve_masks":
            shape[:2] = [vmax, qmax]
        elif k in _PER_VIEW:
            shape[0] = vmax
        else:
            shape[0] = qmax
            if k == "curve_params":
                shape[1] = max(it[k][0][1] for it in items)
        spec[k] = ((B, *shape), dtype)
    out = new_tensors(spec, {"view_valid", "curve_valid"}, pool_bytes)  # the rest is written or padded
    for k, fill in _PAD.items():
        out[k].fill_(fill)
    for k in ("K", "w2c"):
        out[k][:] = torch.eye(out[k].shape[-1])
    for b, (v, q) in enumerate(zip(n_views, n_curves)):
        out["view_valid"][b, :v] = True
        out["curve_valid"][b, :q] = True
    return out


def _batch_slot(out: dict, b: int, row: int, item: dict) -> dict:
    """The views of sample ``b`` (shapes ``item``) in the batch ``out``, its padding zeroed;
    ``curve_pixels`` is its (N, 4) part of the batch's rows from ``row`` (column 0 set to b)."""
    slot = {}
    for k, (shape, _) in item.items():
        if k == "curve_pixels":
            rows = out[k][row:row + shape[0]]
            rows[:, 0] = b
            slot[k] = rows[:, 1:]
        else:
            slot[k] = out[k][(b, *map(slice, shape))]
            if k not in _PREFILLED:
                _zero_outside(out[k][b], shape)
    return slot


def collate(samples: list[dict]) -> dict:
    """Batch samples of different V, Q (and parameter width D), padding to the largest.

    Same keys with a leading batch dim B: ``images`` (B, V, 3, H, W), ``depth``, ``fg``
    (B, V, 1, H, W), ``K`` (B, V, 3, 3) and ``w2c`` (B, V, 4, 4) (padded with identities),
    ``view_ids`` (B, V) (-1 padded), ``curve_ids`` / ``curve_types`` (B, Q) (-1 padded),
    ``curve_masks`` (B, V, Q, H, W), ``curve_points`` (B, Q, P, 3), ``curve_params`` (B, Q, D),
    ``curve_param_len`` (B, Q); plus ``view_valid`` (B, V) and ``curve_valid`` (B, Q) bool,
    ``model_id`` a list, and ``curve_pixels`` (N, 5) rows (b, v, q, y, x).
    """
    if not samples:
        raise ValueError("collate: no samples")
    items = [{k: (tuple(t.shape), t.dtype) for k, t in s.items() if k != "model_id"} for s in samples]
    out, row = _new_batch(items), 0
    for b, (s, item) in enumerate(zip(samples, items)):
        for k, view in _batch_slot(out, b, row, item).items():
            view.copy_(s[k])
        row += item["curve_pixels"][0][0]
    out["model_id"] = [s["model_id"] for s in samples]
    return out


def dense_curve_masks(batch: dict) -> torch.Tensor:
    """The (B, V, Q, H, W) bool instance masks of a batch of ``masks="sparse"`` samples, built from
    its ``curve_pixels`` on their device (after moving the batch to the GPU, this is a few kB
    moved instead of V x Q x H x W bytes per sample)."""
    (B, V), Q = batch["view_valid"].shape, batch["curve_valid"].shape[1]
    H, W = batch["images"].shape[-2:]
    out = torch.zeros((B, V, Q, H, W), dtype=torch.bool, device=batch["curve_pixels"].device)
    out[tuple(batch["curve_pixels"].T)] = True
    return out


def collate_plans(plans: list, pool_bytes: int = DEFAULT_POOL_BYTES) -> dict:
    """``collate`` of the samples of ``samples.SamplePlan``s, each written straight into its place
    in the batch (no per-sample arrays to copy from); ``pool_bytes`` as for ``new_tensors``.
    Raises ``_SampleFailed`` naming the plan whose images did not decode."""
    items = [_torch_spec(p) for p in plans]
    out, row = _new_batch(items, pool_bytes), 0
    for b, (plan, item) in enumerate(zip(plans, items)):
        slot = {k: t.numpy() for k, t in _batch_slot(out, b, row, item).items()}
        for k in ZEROED:
            if k in slot:
                slot[k][...] = 0
        try:
            fill_sample(plan, slot)
        except DataError as e:
            raise _SampleFailed(b, e) from None
        row += item["curve_pixels"][0][0]
    out["model_id"] = [p.model_id for p in plans]
    return out


class _SampleFailed(Exception):
    """Sample ``index`` of a batch could not be written (its images did not decode)."""

    def __init__(self, index: int, error: DataError):
        super().__init__(str(error))
        self.index, self.error = index, error
