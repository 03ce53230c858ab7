"""Reusable shared-memory blocks for the samples a DataLoader worker hands to the main process.

Why: a worker's sample must live in shared memory to reach the main process without a copy, and a
fresh shared block costs its first-touch page faults: ~0.45 ms per MB on the development VM, which
is 2.4 ms for the 5 MB of float32 images, depth and mask of one 512 x 512 view, a quarter of the
time it takes to decode it. A worker that reuses its blocks pays them once.

A ``SharedBlockPool`` (one per worker process, ``worker_pool()``) lends a block per sample or
batch: ``new_tensors`` returns a ``SharedSample``, a dict whose tensors are views of one block.
A block is lent again only when nothing can still be reading it:

- no tensor of it is alive in the worker (the storage's use count);
- the main process has dropped every tensor of it: sending a ``SharedSample`` (the DataLoader
  pickles it with ``ForkingPickler``) raises the block's byte in a small shared ``flags`` tensor,
  and the main process clears it from a finalizer on the storage it rebuilt;
- it was not sent any other way: a tensor taken out of the sample and sent on its own (a custom
  collate that does not copy) leaves the storage in torch's ``shared_cache`` with no flag raised;
  the block is then retired from the pool, and lives as long as its holders, like any torch
  shared tensor.

Blocks in use are whatever the DataLoader keeps in flight (~5 per worker: being filled, queued,
held by the training step); ``max_bytes`` bounds the idle ones kept for reuse.
"""

from __future__ import annotations

import math
import multiprocessing.reduction
import os
import threading
import weakref

import torch
from torch.multiprocessing import get_sharing_strategy
from torch.multiprocessing.reductions import fd_id, shared_cache

DEFAULT_POOL_BYTES = 1 << 30  # idle blocks a worker keeps; ~5 are in use at a time (queue, main, being built)
MIN_BLOCK_BYTES = 16 << 20
_SLOTS = 4096  # one flag byte each; a retired block's slot is never lent again
_ALIGN = 64


def _block_size(nbytes: int) -> int:
    """``nbytes`` rounded up to 1/8 of its power of two (at most 12.5 % spare), >= MIN_BLOCK_BYTES."""
    granule = 1 << max(20, (nbytes - 1).bit_length() - 3)
    return max(MIN_BLOCK_BYTES, -(-nbytes // granule) * granule)


def _use_count(storage: torch.UntypedStorage) -> int:
    return torch._C._storage_Use_Count(storage._cdata)


def _cache_key(storage: torch.UntypedStorage):
    """The key torch's ``reduce_storage`` files the storage under in ``shared_cache``."""
    if get_sharing_strategy() == "file_system":
        return storage._share_filename_cpu_()[1]
    return fd_id(storage._share_fd_cpu_()[0])


class _Block:
    __slots__ = ("storage", "nbytes", "slot", "key", "fresh", "sent")

    def __init__(self, nbytes: int, slot: int):
        self.storage = torch.UntypedStorage._new_shared(nbytes)
        self.nbytes, self.slot, self.key = nbytes, slot, _cache_key(self.storage)
        self.fresh = True   # never lent: still all zeros
        self.sent = False   # sent as a SharedSample since it was last lent


class SharedSample(dict):
    """A sample (or batch) dict whose tensors are views of one pooled shared block. It behaves as
    a plain dict; sent to another process it arrives as a plain dict."""

    _lease: tuple["SharedBlockPool", _Block] | None = None


class SharedBlockPool:
    """Shared-memory blocks of this process, lent one per ``SharedSample`` (see the module
    docstring). ``max_bytes``: how much of them may sit idle, kept for reuse (the blocks in use
    are needed whatever it is); 0 disables pooling."""

    def __init__(self, max_bytes: int = DEFAULT_POOL_BYTES):
        self.max_bytes = int(max_bytes)
        self.flags = torch.zeros(_SLOTS, dtype=torch.uint8).share_memory_()
        self._flags = self.flags.numpy()
        self._blocks: list[_Block] = []
        self._next_slot = 0
        self._lock = threading.Lock()  # the queue's feeder thread marks blocks sent
        self.stats = {"lent": 0, "reused": 0, "unpooled": 0, "retired": 0}

    def _free(self, b: _Block) -> bool:
        if _use_count(b.storage) > 1 or self._flags[b.slot]:  # held here / in the main process
            return False
        if b.key in shared_cache:  # the storage was pickled since it was lent
            if not b.sent:
                self._blocks.remove(b)
                self.stats["retired"] += 1
                return False
            shared_cache.pop(b.key, None)
        b.sent = False
        return True

    def _lend(self, nbytes: int) -> _Block | None:
        if self.max_bytes <= 0 or self._next_slot >= _SLOTS:
            return None
        with self._lock:
            free = [b for b in list(self._blocks) if self._free(b)]
            fits = [b for b in free if b.nbytes >= nbytes]
            if fits:
                self.stats["reused"] += 1
                block = min(fits, key=lambda b: b.nbytes)
            else:  # blocks in use are needed whatever the budget; a new one joins them
                block = _Block(_block_size(nbytes), self._next_slot)
                self._next_slot += 1
                self._blocks.append(block)
            idle = sorted((b for b in free if b is not block), key=lambda b: b.nbytes)
            while idle and sum(b.nbytes for b in idle) > self.max_bytes:  # the budget bounds idle blocks
                self._blocks.remove(idle.pop())
            return block

    def mark_sent(self, b: _Block) -> None:
        with self._lock:
            self._flags[b.slot] = 1
            b.sent = True

    def new_tensors(self, spec: dict[str, tuple[tuple[int, ...], torch.dtype]],
                    zero=()) -> SharedSample:
        """Tensors ``{key: (shape, dtype)}`` as views of one shared block, zero-filled for the keys
        in ``zero`` (the others are to be overwritten whole)."""
        offsets, total = {}, 0
        for k, (shape, dt) in spec.items():
            offsets[k] = total
            total += -(-math.prod(shape) * dt.itemsize // _ALIGN) * _ALIGN  # every dtype's view stays aligned
        total = max(total, _ALIGN)
        block = self._lend(total)
        out = SharedSample()
        if block is None:
            self.stats["unpooled"] += 1
            storage, fresh = torch.UntypedStorage._new_shared(total), True
        else:
            self.stats["lent"] += 1
            storage, fresh = block.storage, block.fresh
            block.fresh = False
            out._lease = (self, block)
        for k, (shape, dt) in spec.items():
            out[k] = torch.empty(0, dtype=dt).set_(storage, offsets[k] // dt.itemsize, shape)
            if k in zero and not fresh:
                out[k].zero_()
        return out


_POOL: tuple[int, SharedBlockPool] | None = None


def worker_pool(max_bytes: int = DEFAULT_POOL_BYTES) -> SharedBlockPool:
    """This process's pool (a forked child gets its own; ``max_bytes`` applies on creation)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), SharedBlockPool(max_bytes))
    return _POOL[1]


def _release(flags: torch.Tensor, slot: int) -> None:
    flags[slot] = 0


def _receive(sample: dict, flags: torch.Tensor, slot: int) -> dict:
    """Main process: the plain dict; the block is handed back when its storage dies."""
    tensor = next(v for v in sample.values() if isinstance(v, torch.Tensor))
    weakref.finalize(tensor.untyped_storage(), _release, flags, slot).atexit = False
    return sample


def _reduce(sample: SharedSample):
    plain = dict(sample)
    if sample._lease is None:
        return dict, (plain,)
    pool, block = sample._lease
    pool.mark_sent(block)
    return _receive, (plain, pool.flags, block.slot)


multiprocessing.reduction.ForkingPickler.register(SharedSample, _reduce)
