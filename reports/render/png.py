"""PNG files of the figures' pixels: 8-bit RGB, every row with PNG's "Up" filter, zlib at level 1.

Pillow's encoder tries all five PNG filters on every row to pick one, and that search was most of the
figures' encoding time. A figure is mostly flat colour with horizontal and vertical lines, and "Up"
(each byte minus the one above it) gives about the file size of Pillow's choice, computed by numpy in
one subtraction (docs/performance.md, "PNG encoding"). The container is PNG's own four chunks
(IHDR, pHYs for the dpi, IDAT, IEND), each with its CRC-32 from zlib; any PNG reader decodes it to
the same pixels (tests/reports/test_png.py reads it back with Pillow; docs/decisions.md, "Figures").
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"
FILTER_UP = 2
INCH_M = 0.0254


def _chunk(tag: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def encode_rgb(rgb: np.ndarray, dpi: float | None = None, *, level: int = 1) -> bytes:
    """The PNG of an (height, width, 3) uint8 array; `dpi` goes into its pHYs chunk as Pillow writes it."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3 or 0 in rgb.shape[:2]:
        raise ValueError(f"an RGB image is a non-empty (height, width, 3) uint8 array, not {rgb.dtype} {rgb.shape}")
    h, w, _ = rgb.shape
    rows = rgb.reshape(h, w * 3)
    raw = np.empty((h, w * 3 + 1), np.uint8)
    raw[:, 0] = FILTER_UP
    raw[0, 1:] = rows[0]  # the row above the first is zero by definition
    np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])  # uint8 arithmetic wraps modulo 256, as PNG's does
    head = _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))  # 8 bits, truecolour, no interlace
    phys = b""
    if dpi:
        ppm = int(dpi / INCH_M + 0.5)
        phys = _chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1))  # unit 1: the metre
    return SIGNATURE + head + phys + _chunk(b"IDAT", zlib.compress(raw, level)) + _chunk(b"IEND", b"")
