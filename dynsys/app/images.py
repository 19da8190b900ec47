"""The basin image as a PNG: one pixel per start, one colour per attractor (the page's legend).

One palette for the server's PNG and the page's legend and hover (:data:`PALETTE`, sent to
the page by ``/api/status``), so the colour a person sees next to "2T:II" is the colour of
its pixels.  The PNG is written with ``zlib`` (8-bit RGB, no filter): no imaging library
is needed to serve it.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["PALETTE", "UNRESOLVED_COLOUR", "label_colours", "basin_rgb", "png_rgb"]

PALETTE: tuple[str, ...] = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                            "#17becf", "#bcbd22", "#7f7f7f", "#aec7e8", "#ffbb78", "#98df8a", "#ff9896",
                            "#c5b0d5", "#c49c94")
"""Colour of the attractor at position k of a record's ``attractors`` list (by decreasing basin
fraction), cycled; ``matplotlib``'s tab10 then tab20's light tones."""

UNRESOLVED_COLOUR: str = "#000000"
"""Pixels no attractor claims."""


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    h = hex_colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


def label_colours(attractor_labels) -> dict[int, str]:
    """``label -> colour`` for the attractors of a record, in the record's order."""
    return {int(lab): PALETTE[k % len(PALETTE)] for k, lab in enumerate(attractor_labels)}


def basin_rgb(labels, attractor_labels) -> np.ndarray:
    """RGB (uint8) image of a ``(n_phase, n_velocity)`` label array: phase along x (left to right),
    take-off velocity along y (bottom to top), so the image is ``n_velocity`` rows × ``n_phase``
    columns."""
    lab = np.asarray(labels, dtype=np.int64)
    if lab.ndim != 2:
        raise ValueError(f"labels must be 2-D, got shape {lab.shape}")
    img = np.empty(lab.shape + (3,), dtype=np.uint8)
    img[:] = _rgb(UNRESOLVED_COLOUR)
    for label, colour in label_colours(attractor_labels).items():
        img[lab == label] = _rgb(colour)
    return np.ascontiguousarray(img.transpose(1, 0, 2)[::-1])


def png_rgb(img: np.ndarray) -> bytes:
    """PNG bytes of an ``(height, width, 3)`` uint8 image."""
    img = np.ascontiguousarray(img, dtype=np.uint8)
    h, w, c = img.shape
    if c != 3:
        raise ValueError("an RGB image is needed")
    raw = b"".join(b"\x00" + img[i].tobytes() for i in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b""))
