"""``layout.decode_png``: Wuffs (pywuffs) for the PNGs the builder writes, OpenCV for the rest.

The two decoders must agree pixel for pixel, and a corrupt PNG must fail on either: Wuffs skips
checksums unless told not to, and then decodes most flipped bytes to wrong pixels in silence.
"""

import zlib
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest

from wireframe100k import layout
from wireframe100k.layout import LayoutError


def opencv(data: bytes, channels: int) -> np.ndarray:
    flag = cv2.IMREAD_COLOR_RGB if channels == 3 else cv2.IMREAD_GRAYSCALE
    return cv2.imdecode(np.frombuffer(data, np.uint8), flag)


def render_like(rng, h: int, w: int) -> np.ndarray:
    """An (h, w, 3) uint8 image with what renders have: smooth shading, flat background, noise."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 255 // max(1, w - 1), y * 255 // max(1, h - 1), (x + y) % 256], -1).astype(np.float32)
    img[: h // 3] = 40  # flat band
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def pngs():
    rng = np.random.default_rng(7)
    rgb = [render_like(rng, 96, 128), render_like(rng, 37, 53), rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)]
    grey = [np.where(rng.random((96, 128)) > 0.5, 255, 0).astype(np.uint8), np.zeros((5, 7), np.uint8)]
    return [(layout.encode_png(a), 3, a) for a in rgb] + [(layout.encode_png(a), 1, a) for a in grey]


def test_the_builders_pngs_go_to_wuffs_and_decode_to_what_was_written(pngs):
    # The fast extra: `make` installs it only where a C++ compiler exists (pywuffs has no wheels).
    pytest.importorskip("pywuffs", reason="the optional fast PNG decoder (pywuffs) is not installed")
    assert layout._wuffs_decoder(3) is not None
    for data, channels, written in pngs:
        assert layout._wuffs_can_decode(data, channels)
        img = layout.decode_png(data, channels)
        assert img.dtype == np.uint8 and img.shape == written.shape
        assert np.array_equal(img, written)
        assert np.array_equal(img, opencv(data, channels))


def interlaced_png(img: np.ndarray) -> bytes:
    """An Adam7-interlaced 8-bit RGB PNG of ``img`` (OpenCV writes none): each pass a sub-image,
    its rows unfiltered."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return len(body).to_bytes(4, "big") + kind + body + zlib.crc32(kind + body).to_bytes(4, "big")

    h, w = img.shape[:2]
    raw = b"".join(b"\0" + row.tobytes()
                   for x0, y0, dx, dy in ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4),
                                          (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2))
                   for row in img[y0::dy, x0::dx] if row.size)
    ihdr = w.to_bytes(4, "big") + h.to_bytes(4, "big") + bytes([8, 2, 0, 0, 1])
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw))
            + chunk(b"IEND", b""))


def test_other_pngs_go_to_opencv_and_decode_as_opencv_does():
    rng = np.random.default_rng(8)
    img = render_like(rng, 24, 32)

    def enc(a):
        return cv2.imencode(".png", a)[1].tobytes()

    others = {
        "16-bit RGB": (enc(img.astype(np.uint16) * 257), 3),
        "RGBA": (enc(np.dstack([img, np.full(img.shape[:2], 128, np.uint8)])), 3),
        "RGB read as grey": (layout.encode_png(img), 1),
        "grey read as RGB": (layout.encode_png(img[..., 0]), 3),
        "interlaced": (interlaced_png(img), 3),
    }
    for what, (data, channels) in others.items():
        assert not layout._wuffs_can_decode(data, channels), what
        assert np.array_equal(layout.decode_png(data, channels), opencv(data, channels)), what
    assert np.array_equal(layout.decode_png(others["interlaced"][0], 3), img)


def test_every_flipped_byte_and_a_truncation_fail_with_a_layout_error(pngs):
    data = pngs[0][0]
    rng = np.random.default_rng(9)
    for i in rng.integers(8, len(data), 60):  # anywhere after the signature, checksums included
        bad = bytearray(data)
        bad[i] ^= 0x10
        with pytest.raises(LayoutError, match="not a decodable PNG"):
            layout.decode_png(bytes(bad), 3)
    with pytest.raises(LayoutError, match="not a decodable PNG"):
        layout.decode_png(data[: len(data) // 2], 3)
    with pytest.raises(LayoutError, match="not a decodable PNG"):
        layout.decode_png(b"not a png at all", 3)


def test_decoding_from_threads_at_once(pngs):
    jobs = [p for p in pngs for _ in range(8)]
    with ThreadPoolExecutor(4) as pool:
        out = list(pool.map(lambda p: layout.decode_png(p[0], p[1]), jobs))
    assert all(np.array_equal(img, p[2]) for img, p in zip(out, jobs))


def test_without_pywuffs_opencv_decodes_the_same(pngs, monkeypatch):
    import sys
    import threading

    # As on a machine without a compiler: importing pywuffs fails, in a thread with no decoder yet.
    monkeypatch.setitem(sys.modules, "pywuffs", None)
    monkeypatch.setitem(sys.modules, "pywuffs.aux", None)
    monkeypatch.setattr(layout, "_WUFFS", threading.local())
    assert layout._wuffs_decoder(3) is None
    for data, channels, written in pngs:
        assert np.array_equal(layout.decode_png(data, channels), written)
    for data, channels, _ in pngs:  # corrupt input still fails with the layout's own error
        with pytest.raises(LayoutError):
            layout.decode_png(data[: len(data) // 2], channels)
