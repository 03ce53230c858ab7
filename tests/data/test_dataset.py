"""Wireframe100K end to end on a real (small) split: round trip, resize / crop / augmentation
geometry, exactly-once splitting over ranks and DataLoader workers, determinism, collate, and
corrupt data."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from wireframe100k import cameras, layout
from wireframe100k.curves import CURVE_CLASS_IDS, curve_to_dict
from wireframe100k.data import Augment, Wireframe100K, collate, dense_curve_masks
from wireframe100k.data.samples import curve_from_params
from wireframe100k.errors import DataError


def folder_view(folder, i):
    yx, ids = layout.read_curve_pixels(folder / layout.view_name(i, "curves.npz"))
    meta = layout.read_json(folder / layout.view_name(i, "view.json"))
    return {"rgb": layout.read_rgb(folder / layout.view_name(i, "rgb.png")),
            "depth": layout.read_depth(folder / layout.view_name(i, "depth.exr")),
            "fg": layout.read_fg(folder / layout.view_name(i, "fg.png")),
            "yx": yx.astype(np.int64), "ids": ids.astype(np.int64),
            "camera": cameras.Camera.from_dict(meta)}


def masks_of(yx, ids, curve_ids, h, w):
    out = np.zeros((len(curve_ids), h, w), bool)
    out[np.searchsorted(curve_ids, ids), yx[:, 0], yx[:, 1]] = True
    return out


def test_round_trip_equals_what_was_written(built):
    n = built["n_views"]
    ds = Wireframe100K(built["split"], view_ids=list(range(n)), shuffle=False, curve_points=32)
    seen = []
    for s in ds:
        mid = s["model_id"]
        seen.append(mid)
        folder, doc = built["models"][mid], built["docs"][mid]
        views = [folder_view(folder, i) for i in range(n)]
        curve_ids = np.unique(np.concatenate([v["ids"] for v in views]))
        assert s["view_ids"].tolist() == list(range(n))
        assert s["curve_ids"].tolist() == curve_ids.tolist()
        by_id = doc.by_id()
        assert s["curve_types"].tolist() == [CURVE_CLASS_IDS[by_id[int(i)].type] for i in curve_ids]
        for v, ref in enumerate(views):
            assert torch.equal((s["images"][v] * 255).round().to(torch.uint8).permute(1, 2, 0),
                               torch.from_numpy(ref["rgb"]))
            assert torch.equal(s["depth"][v, 0], torch.from_numpy(ref["depth"]))
            assert torch.equal(s["fg"][v, 0].bool(), torch.from_numpy(ref["fg"]))
            np.testing.assert_allclose(s["K"][v].numpy(), ref["camera"].K, rtol=1e-6)
            np.testing.assert_allclose(s["w2c"][v].numpy(), ref["camera"].w2c, rtol=1e-6, atol=1e-7)
            h, w = ref["rgb"].shape[:2]
            assert np.array_equal(s["curve_masks"][v].numpy(), masks_of(ref["yx"], ref["ids"], curve_ids, h, w))
        for q, cid in enumerate(curve_ids):
            c = by_id[int(cid)]
            rebuilt = curve_from_params(int(s["curve_types"][q]), s["curve_params"][q].numpy().astype(np.float64),
                                        int(s["curve_param_len"][q]), curve_id=int(cid))
            ref_d, got_d = curve_to_dict(c), curve_to_dict(rebuilt)
            assert ref_d.keys() == got_d.keys() and ref_d["type"] == got_d["type"]
            for k in ref_d.keys() - {"id", "type", "sharp", "seam"}:
                np.testing.assert_allclose(np.asarray(got_d[k]), np.asarray(ref_d[k]), atol=1e-6)
            pts = s["curve_points"][q].double().numpy()
            dense = c.points(np.linspace(*c.domain(), 5001))
            d = np.min(np.linalg.norm(pts[:, None] - dense[None], axis=2), axis=1)
            assert d.max() < 2e-4
            np.testing.assert_allclose(pts[[0, -1]], c.endpoints(), atol=1e-6)
            steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            assert steps.std() < 0.02 * steps.mean()  # uniform by arc length
    assert seen == built["ids"]


def test_exact_resize_and_crop(built):
    """x2 enlarge (nearest blocks), x2 shrink (area RGB, max-pooled masks), x1.5 zoom and crop."""
    mid = built["ids"][0]
    folder = built["models"][mid]
    h, w = built["size"]
    refs = [folder_view(folder, i) for i in range(built["n_views"])]
    ids = np.unique(np.concatenate([r["ids"] for r in refs]))

    big = next(iter(Wireframe100K(built["split"], view_ids=[0, 1], size=(2 * h, 2 * w), shuffle=False)))
    A = np.array([[2, 0, 0.5], [0, 2, 0.5], [0, 0, 1]])
    for v in range(2):
        r = refs[v]
        np.testing.assert_allclose(big["K"][v].numpy(), A @ r["camera"].K, rtol=1e-6)
        up = lambda a: np.repeat(np.repeat(a, 2, 0), 2, 1)  # noqa: E731
        assert np.array_equal(big["depth"][v, 0].numpy(), up(r["depth"]))
        assert np.array_equal(big["fg"][v, 0].numpy() > 0, up(r["fg"]))
        m = masks_of(r["yx"], r["ids"], ids, h, w)
        got = big["curve_masks"][v].numpy()
        assert np.array_equal(got, np.repeat(np.repeat(m, 2, 1), 2, 2)[np.isin(ids, big["curve_ids"].numpy())])

    small = next(iter(Wireframe100K(built["split"], view_ids=[0], size=(h // 2, w // 2), shuffle=False)))
    r = refs[0]
    m = masks_of(r["yx"], r["ids"], ids, h, w).reshape(len(ids), h // 2, 2, w // 2, 2).any(axis=(2, 4))
    assert np.array_equal(small["curve_masks"][0].numpy(), m[np.isin(ids, small["curve_ids"].numpy())])
    assert np.array_equal(small["depth"][0, 0].numpy(), r["depth"][1::2, 1::2])
    area = r["rgb"].reshape(h // 2, 2, w // 2, 2, 3).astype(np.float64).mean(axis=(1, 3))
    got = (small["images"][0].permute(1, 2, 0) * 255).numpy()
    assert np.abs(got - area).max() <= 1.0
    np.testing.assert_allclose(small["K"][0].numpy(),
                               np.array([[0.5, 0, -0.25], [0, 0.5, -0.25], [0, 0, 1]]) @ r["camera"].K, rtol=1e-6)

    # zoom x1.5 at the native size: enlarge nearest, then a random crop back to h x w
    crop = Wireframe100K(built["split"], view_ids=[0, 1, 2, 3], shuffle=False,
                         augment=Augment(scale=(1.5, 1.5), blur_p=0.0))
    s = next(iter(crop))
    offsets = set()
    for v in range(4):
        r = refs[v]
        K = r["camera"].K
        # K' = A K with A = [[1.5, 0, 0.25 - x0], [0, 1.5, 0.25 - y0]]: recover the crop offset
        x0 = 1.5 * K[0, 2] + 0.25 - float(s["K"][v, 0, 2])
        y0 = 1.5 * K[1, 2] + 0.25 - float(s["K"][v, 1, 2])
        assert abs(x0 - round(x0)) < 1e-3 and abs(y0 - round(y0)) < 1e-3
        x0, y0 = int(round(x0)), int(round(y0))
        assert 0 <= x0 <= round(1.5 * w) - w and 0 <= y0 <= round(1.5 * h) - h
        offsets.add((x0, y0))
        A = np.array([[1.5, 0, 0.25 - x0], [0, 1.5, 0.25 - y0], [0, 0, 1]])
        np.testing.assert_allclose(s["K"][v].numpy(), A @ K, rtol=1e-6)
        # nearest: output pixel c comes from source pixel floor((c + offset + 0.5) / 1.5)
        sy = np.floor((np.arange(h) + y0 + 0.5) / 1.5).astype(int)
        sx = np.floor((np.arange(w) + x0 + 0.5) / 1.5).astype(int)
        assert np.array_equal(s["depth"][v, 0].numpy(), r["depth"][np.ix_(sy, sx)])
        assert np.array_equal(s["fg"][v, 0].numpy() > 0, r["fg"][np.ix_(sy, sx)])
        m = masks_of(r["yx"], r["ids"], ids, h, w)[:, sy][:, :, sx]
        keep = np.isin(ids, s["curve_ids"].numpy())
        assert np.array_equal(s["curve_masks"][v].numpy(), m[keep])
        assert not m[~keep].any()  # the curves left out are the ones cropped away
    assert len(offsets) > 1  # the crop moves between views


def test_augmented_views_stay_geometrically_consistent(built):
    """After random scale + crop (+ padding) + resize, curve points projected with the updated K
    land on their masks, and the depth still back-projects onto the ground plane."""
    ds = Wireframe100K(built["split"], views=(3, 5), seed=3, size=(40, 52), curve_points=200,
                       augment=Augment(scale=(0.7, 1.6), blur_p=0.5))
    checked = 0
    for s in ds:
        doc = built["docs"][s["model_id"]]
        for v in range(len(s["view_ids"])):
            K, w2c = s["K"][v].double().numpy(), s["w2c"][v].double().numpy()
            masks = s["curve_masks"][v].numpy()
            padded = np.pad(masks, ((0, 0), (1, 1), (1, 1)))
            near = padded[:, :-2, :-2] | padded[:, 1:-1, :-2] | padded[:, 2:, :-2] | padded[:, :-2, 1:-1] \
                | padded[:, 1:-1, 1:-1] | padded[:, 2:, 1:-1] \
                | padded[:, :-2, 2:] | padded[:, 1:-1, 2:] | padded[:, 2:, 2:]
            for q, cid in enumerate(s["curve_ids"].tolist()):
                uv, z = cameras.project(doc.by_id()[cid].points(np.linspace(*doc.by_id()[cid].domain(), 400)), K, w2c)
                px = np.round(uv).astype(int)
                inside = (px[:, 0] >= 0) & (px[:, 0] < 52) & (px[:, 1] >= 0) & (px[:, 1] < 40)
                # every curve pixel of the mask is within 1.5 px of the projected curve ...
                yx = np.argwhere(masks[q])
                if not len(yx):  # present in another view of the sample
                    continue
                dist = np.min(np.linalg.norm(yx[:, None, ::-1] - uv[None], axis=2), axis=1)
                assert dist.max() < 1.5 + 1.0 / 0.7, (s["model_id"], v, cid, dist.max())
                # ... and the projected points in the image sit on (or next to) their mask
                if inside.sum() >= 10:  # (a curve just outside the border can still touch it)
                    assert near[q][px[inside, 1], px[inside, 0]].mean() > 0.95
                    checked += 1
            d = s["depth"][v, 0].double().numpy()
            ys, xs = np.nonzero(d > 0)
            world = cameras.pixels_to_world(np.stack([xs, ys], 1), d[ys, xs], K, w2c)
            # nearest sampling: a pixel's depth is from a source pixel up to half a source pixel away
            assert np.median(np.abs(world[:, 2])) < 0.02
    assert checked > 100


def test_each_model_once_per_epoch_over_two_ranks_and_two_workers(built):
    ids = built["ids"]
    per_epoch = []
    for epoch in (0, 1):
        got = {}
        for rank in (0, 1):
            ds = Wireframe100K(built["split"], views=(2, 3), seed=11, masks="sparse", rank=rank, world_size=2)
            ds.set_epoch(epoch)
            dl = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=2, collate_fn=collate)
            for b in dl:
                for i, mid in enumerate(b["model_id"]):
                    assert mid not in got, f"{mid} seen twice in epoch {epoch}"
                    got[mid] = b["view_ids"][i][b["view_valid"][i]].tolist()
        assert sorted(got) == ids
        per_epoch.append(got)
    assert per_epoch[0] != per_epoch[1]  # views redrawn per epoch


def test_batches_packed_in_the_workers_hold_each_model_once(built):
    ds = Wireframe100K(built["split"], views=(2, 4), seed=4, size=(24, 32), batch_views=7)
    ref = {s["model_id"]: s for s in Wireframe100K(built["split"], views=(2, 4), seed=4, size=(24, 32))}
    got = []
    for b in torch.utils.data.DataLoader(ds, batch_size=None, num_workers=2):
        n_views = int(b["view_valid"].sum())
        assert n_views <= 7 or len(b["model_id"]) == 1
        for i, mid in enumerate(b["model_id"]):
            V = len(ref[mid]["view_ids"])
            assert torch.equal(b["images"][i, :V], ref[mid]["images"]), mid
            assert torch.equal(b["curve_pixels"][b["curve_pixels"][:, 0] == i, 1:], ref[mid]["curve_pixels"])
        got += b["model_id"]
    assert sorted(got) == built["ids"]


def test_deterministic_given_seed_and_epoch_whatever_the_workers(built):
    def run(seed, workers, epoch=0):
        ds = Wireframe100K(built["split"], views=(2, 4), seed=seed, size=(24, 32), augment=Augment())
        ds.set_epoch(epoch)
        dl = torch.utils.data.DataLoader(ds, batch_size=None, num_workers=workers)
        return {s["model_id"]: s for s in dl}

    a, b, c = run(5, 0), run(5, 2), run(6, 0)  # b: made in worker processes, in shared memory
    assert a.keys() == b.keys() == set(built["ids"])
    for mid in a:
        assert a[mid].keys() == b[mid].keys()
        for k in a[mid]:
            assert k == "model_id" or torch.equal(a[mid][k], b[mid][k]), (mid, k)
        assert 2 <= len(a[mid]["view_ids"]) <= 4
    assert any(a[m]["view_ids"].tolist() != c[m]["view_ids"].tolist() for m in a)
    order = [s["model_id"] for s in Wireframe100K(built["split"], seed=5, masks="sparse")]
    assert order == [s["model_id"] for s in Wireframe100K(built["split"], seed=5, masks="sparse")]
    assert order != built["ids"]


def test_collate_pads_views_and_curves(built):
    ds = Wireframe100K(built["split"], views=(1, 4), seed=2, size=(24, 32), augment=Augment(scale=(1.3, 1.6)))
    samples = list(ds)[:4]
    b = collate(samples)
    vmax = max(len(s["view_ids"]) for s in samples)
    qmax = max(len(s["curve_ids"]) for s in samples)
    assert b["images"].shape == (4, vmax, 3, 24, 32) and b["curve_masks"].shape == (4, vmax, qmax, 24, 32)
    for i, s in enumerate(samples):
        V, Q = len(s["view_ids"]), len(s["curve_ids"])
        assert b["view_valid"][i].tolist() == [True] * V + [False] * (vmax - V)
        assert b["curve_valid"][i].tolist() == [True] * Q + [False] * (qmax - Q)
        assert torch.equal(b["curve_masks"][i, :V, :Q], s["curve_masks"])
        assert not b["curve_masks"][i, V:].any() and not b["curve_masks"][i, :, Q:].any()
        assert (b["curve_types"][i, Q:] == -1).all() and (b["curve_ids"][i, Q:] == -1).all()
        assert torch.equal(b["K"][i, V:], torch.eye(3).expand(vmax - V, 3, 3))
        rows = b["curve_pixels"][b["curve_pixels"][:, 0] == i, 1:]
        assert torch.equal(rows, s["curve_pixels"])
        dense = torch.zeros_like(s["curve_masks"])
        dense[tuple(s["curve_pixels"].T)] = True
        assert torch.equal(dense, s["curve_masks"])  # sparse and dense forms agree


def test_dense_masks_built_from_a_sparse_batch_are_the_dense_batch(built):
    kw = dict(views=(1, 4), seed=2, size=(24, 32), augment=Augment(scale=(1.3, 1.6)))
    dense = collate(list(Wireframe100K(built["split"], **kw))[:4])
    sparse = collate(list(Wireframe100K(built["split"], masks="sparse", **kw))[:4])
    assert "curve_masks" not in sparse and dense["curve_masks"].any()
    assert torch.equal(dense_curve_masks(sparse), dense["curve_masks"])


@pytest.fixture
def damaged(built, tmp_path):
    """The split with a corrupt curves.json in shard 1 (model ids[3]) and shard 3 cut inside
    model ids[7]."""
    split = tmp_path / "damaged"
    shutil.copytree(built["split"], split)
    ids = built["ids"]
    p = split / "shard-000001.tar"
    data = bytearray(p.read_bytes())
    at = data.index(f"{ids[3]}.curves.json".encode()) + 512
    data[at:at + 20] = b"{not json at all...."
    p.write_bytes(bytes(data))
    p = split / "shard-000003.tar"
    data = p.read_bytes()
    p.write_bytes(data[:data.index(f"{ids[7]}.v002.rgb.png".encode()) + 700])
    return split


def test_corrupt_member_raises_naming_shard_and_member(built, damaged):
    with pytest.raises(DataError, match=rf"shard-000001.tar: member {built['ids'][3]}.curves.json"):
        list(Wireframe100K(damaged, views=2, shuffle=False, masks="sparse"))
    ds = Wireframe100K([str(damaged / "shard-000003.tar")], views=2, masks="sparse")
    with pytest.raises(DataError, match=rf"shard-000003.tar: truncated .*member {built['ids'][7]}.v002.rgb.png"):
        list(ds)


def test_skip_goes_on_with_a_warning(built, damaged):
    ds = Wireframe100K(damaged, views=2, seed=1, masks="sparse", on_error="skip")
    with pytest.warns(UserWarning) as rec:
        got = sorted(s["model_id"] for s in ds)
    ids = built["ids"]
    assert got == [m for m in ids if m not in (ids[3], ids[7])]
    msgs = [str(w.message) for w in rec]
    assert any("shard-000001.tar" in m and f"{ids[3]}.curves.json" in m for m in msgs)
    assert any("shard-000003.tar" in m and "truncated" in m for m in msgs)


def test_a_corrupt_image_skips_its_sample_batched_or_not(built, tmp_path):
    split = tmp_path / "bad-png"
    shutil.copytree(built["split"], split)
    bad = built["ids"][5]
    p = split / f"shard-{5 // built['per_shard']:06d}.tar"
    data = bytearray(p.read_bytes())
    for v in range(built["n_views"]):
        at = data.index(f"{bad}.v{v:03d}.rgb.png".encode()) + 512 + 8  # past the PNG signature
        data[at:at + 16] = bytes(16)
    p.write_bytes(bytes(data))
    for batch_views in (None, 5):
        ds = Wireframe100K(split, views=2, seed=1, masks="sparse", on_error="skip", batch_views=batch_views)
        with pytest.warns(UserWarning, match=rf"{p.name}: member {bad}.v00\d.rgb.png: not a decodable PNG"):
            got = [m for s in ds for m in ([s["model_id"]] if batch_views is None else s["model_id"])]
        assert sorted(got) == [m for m in built["ids"] if m != bad], batch_views


def test_uint8_images_and_resampling(built):
    f32 = next(iter(Wireframe100K(built["split"], view_ids=[0, 2], shuffle=False)))
    u8 = next(iter(Wireframe100K(built["split"], view_ids=[0, 2], shuffle=False, image_dtype="uint8")))
    assert u8["images"].dtype == torch.uint8
    assert torch.equal(u8["images"], (f32["images"] * 255).round().to(torch.uint8))

    def stream(rank):
        ds = Wireframe100K(built["split"], views=2, seed=4, masks="sparse", resample=True, epoch_length=7,
                           rank=rank, world_size=2)
        return [s["model_id"] for s in ds]

    a = stream(0)
    assert len(a) == 7 and set(a) <= set(built["ids"])
    assert a == stream(0) and a != stream(1)  # seeded, and each rank draws its own shards
