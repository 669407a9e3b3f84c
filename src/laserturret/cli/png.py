"""A minimal PNG writer (8-bit RGB, zlib + struct) and a colour scale for maps.

Enough for the command line's floor maps without a plotting dependency. Format:
PNG specification (signature, IHDR, IDAT with filter byte 0 per row, IEND; each
chunk length + type + data + CRC-32 of type and data).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: A perceptually ordered dark-blue -> green -> yellow ramp (viridis-like control
#: points, RGB 0-255), linearly interpolated.
_RAMP = np.array(
    [
        [68, 1, 84],
        [59, 82, 139],
        [33, 145, 140],
        [94, 201, 98],
        [253, 231, 37],
    ],
    dtype=np.float64,
)

#: Colour of map cells with no value (NaN): mid grey.
NO_VALUE_RGB = (128, 128, 128)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(
        ">I", zlib.crc32(kind + data) & 0xFFFFFFFF
    )


def encode_png(rgb: NDArray[np.uint8]) -> bytes:
    """The PNG file bytes of an ``(H, W, 3)`` ``uint8`` image (row 0 at the top).

    Raises:
        ValueError: wrong shape or dtype, or an empty image.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError("need an (H, W, 3) uint8 array")
    h, w = rgb.shape[:2]
    if h == 0 or w == 0:
        raise ValueError("image must not be empty")
    rows = np.concatenate([np.zeros((h, 1), dtype=np.uint8), rgb.reshape(h, w * 3)], axis=1)
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8-bit truecolour, no interlace
    return (
        PNG_SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + _chunk(b"IEND", b"")
    )


def write_png(path: str | Path, rgb: NDArray[np.uint8]) -> None:
    """Write ``rgb`` (see :func:`encode_png`) to ``path``."""
    Path(path).write_bytes(encode_png(rgb))


def colour_scale(
    values: NDArray[np.float64], vmin: float, vmax: float, log: bool = True
) -> NDArray[np.uint8]:
    """Map ``values`` of any shape to RGB ``(..., 3)`` on the ramp over ``[vmin, vmax]``.

    Values are clipped to the range (``inf`` shows as the top colour); NaN cells get
    :data:`NO_VALUE_RGB`. ``log`` spaces the ramp logarithmically (needs
    ``vmin > 0``).

    Raises:
        ValueError: ``vmax <= vmin``, or ``log`` with ``vmin <= 0``.
    """
    if not vmax > vmin:
        raise ValueError("vmax must exceed vmin")
    if log and not vmin > 0.0:
        raise ValueError("a log scale needs vmin > 0")
    v = np.asarray(values, dtype=np.float64)
    nan = np.isnan(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.clip(np.where(nan, vmin, v), vmin, vmax)
        u = (np.log(c / vmin) / np.log(vmax / vmin)) if log else (c - vmin) / (vmax - vmin)
    pos = u * (len(_RAMP) - 1)
    i = np.minimum(pos.astype(np.int64), len(_RAMP) - 2)
    f = (pos - i)[..., None]
    rgb = _RAMP[i] * (1.0 - f) + _RAMP[i + 1] * f
    out: NDArray[np.uint8] = np.rint(rgb).astype(np.uint8)
    out[nan] = NO_VALUE_RGB
    return out
