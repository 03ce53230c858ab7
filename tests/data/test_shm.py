"""The shared-memory pool of DataLoader workers (``wireframe100k.data.shm``): blocks are reused once
the main process drops a sample, and never while anything can still read them (samples held,
tensors sent on their own by a custom collate, batches collated in the worker); the main process
keeps its mappings, so a reused block arrives at the same address."""

from __future__ import annotations

import torch

from wireframe100k.data import Wireframe100K, collate
from wireframe100k.data.shm import SharedBlockPool, SharedSample


def dataset(built, **kw):
    return Wireframe100K(built["split"], views=(2, 5), seed=3, **kw)


def reference(built, epoch=0, **kw):
    """The samples of ``epoch`` made in this process (no shared memory), by model id."""
    ds = dataset(built, **kw)
    ds.set_epoch(epoch)
    return {s["model_id"]: s for s in ds}


def assert_same(a: dict, b: dict, where):
    assert a.keys() == b.keys(), where
    for k in a:
        assert k == "model_id" or torch.equal(a[k], b[k]), (where, k)


def block_of(t: torch.Tensor) -> int:
    """Where the block behind a tensor received from a worker is mapped in this process."""
    return t.untyped_storage().data_ptr()


def test_blocks_are_reused_once_the_main_process_drops_samples(built):
    ref = reference(built)
    dl = torch.utils.data.DataLoader(dataset(built), batch_size=None, num_workers=1, prefetch_factor=1)
    blocks, n = set(), 0
    for s in dl:
        assert_same(s, ref[s["model_id"]], s["model_id"])
        blocks.add(block_of(s["images"]))
        n += 1
        del s
    assert n == len(built["ids"]) == 10
    assert len(blocks) <= 4  # one being filled, one queued, one here, one on its way back


def test_held_samples_are_never_overwritten(built):
    ref = reference(built)
    held = list(torch.utils.data.DataLoader(dataset(built), batch_size=None, num_workers=1))
    assert len({block_of(s["images"]) for s in held}) == len(held) == 10
    for s in held:
        assert_same(s, ref[s["model_id"]], s["model_id"])


def test_tensors_sent_without_their_sample_are_copies(built):
    """A collate that forwards views of the pooled block (no copy): torch moves each such tensor
    into fresh shared memory when it pickles it, so later reuse of the block cannot touch it."""
    ref = reference(built)
    dl = torch.utils.data.DataLoader(dataset(built), batch_size=2, num_workers=1,
                                     collate_fn=lambda b: [(s["model_id"], s["images"]) for s in b])
    held = [pair for batch in dl for pair in batch]
    assert len(held) == 10
    for mid, images in held:
        assert torch.equal(images, ref[mid]["images"]), mid


def test_batches_collated_in_the_worker_match_and_keep_padding_zero(built):
    """Batches come from reused blocks: padding must still be zero / identity / -1."""
    ds = dataset(built, size=(24, 32))
    dl = torch.utils.data.DataLoader(ds, batch_size=3, num_workers=1, collate_fn=collate, prefetch_factor=1)
    seen = 0
    for epoch in range(3):
        ds.set_epoch(epoch)
        ref = reference(built, epoch, size=(24, 32))
        for b in dl:
            assert_same(b, collate([ref[m] for m in b["model_id"]]), b["model_id"])
            for i, m in enumerate(b["model_id"]):
                V, Q = len(ref[m]["view_ids"]), len(ref[m]["curve_ids"])
                assert not b["images"][i, V:].any() and not b["depth"][i, V:].any()
                assert not b["curve_masks"][i, V:].any() and not b["curve_masks"][i, :, Q:].any()
                assert not b["curve_points"][i, Q:].any()
            seen += len(b["model_id"])
            del b
    assert seen == 30


def test_pool_lends_a_block_again_only_when_it_is_free():
    pool = SharedBlockPool(max_bytes=64 << 20)
    spec = {"a": ((1000,), torch.float32), "b": ((10,), torch.int64)}
    s1 = pool.new_tensors(spec, zero={"a"})
    assert isinstance(s1, SharedSample) and s1._lease is not None
    s1["a"].fill_(7)
    block = s1._lease[1]
    assert pool.new_tensors(spec)._lease[1] is not block  # s1 still alive here
    view = s1["a"][:10]
    del s1
    assert pool.new_tensors(spec)._lease[1] is not block  # a view keeps it
    del view
    s3 = pool.new_tensors(spec, zero={"a"})
    assert s3._lease[1] is block and not s3["a"].any()  # reused, and zeroed where asked
    pool._message(s3)  # sent to the main process, which has not released it yet
    del s3
    assert pool.new_tensors(spec)._lease[1] is not block
    pool._released[block.slot] += 1  # what the main process's finalizer does
    assert pool.new_tensors(spec)._lease[1] is block


def test_pool_keeps_blocks_in_use_and_bounds_the_idle_ones():
    mb = 1 << 20
    pool = SharedBlockPool(max_bytes=40 * mb)
    held = [pool.new_tensors({"x": ((16 * mb,), torch.uint8)}) for _ in range(4)]
    assert len(pool._blocks) == 4  # 64 MB in use: over the budget, but needed
    del held
    bigger = pool.new_tensors({"x": ((20 * mb,), torch.uint8)})  # fits none of the idle 16 MB blocks
    assert bigger._lease[1].nbytes == 20 * mb and len(pool._blocks) == 3  # 2 idle blocks = 32 MB kept
    assert len(pool._dropped) == 2  # and the main process is told to unmap the 2 dropped
    assert pool.new_tensors({"x": ((mb,), torch.uint8)})._lease[1].nbytes == 16 * mb  # reused
    spare = set(pool._dropped)
    assert pool.new_tensors({"x": ((48 * mb,), torch.uint8)})._lease[1].slot in spare  # slots are recycled
    off = SharedBlockPool(max_bytes=0).new_tensors({"x": ((mb,), torch.uint8)})
    assert off._lease is None and not off["x"].any()  # pooling disabled: a fresh block


def test_spawned_workers_share_blocks_the_same_way(built):
    ref = reference(built)
    dl = torch.utils.data.DataLoader(dataset(built), batch_size=None, num_workers=1,
                                     multiprocessing_context="spawn")
    got = {s["model_id"]: s for s in dl}
    assert got.keys() == ref.keys()
    for mid, s in got.items():
        assert_same(s, ref[mid], mid)
