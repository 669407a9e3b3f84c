"""The minimal PNG writer and the colour scale."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest

from laserturret.cli.png import NO_VALUE_RGB, colour_scale, encode_png


def test_encodes_a_valid_png() -> None:
    img = np.zeros((2, 3, 3), dtype=np.uint8)
    img[0, 0] = (255, 0, 0)
    img[1, 2] = (0, 0, 255)
    data = encode_png(img)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    (length,) = struct.unpack(">I", data[8:12])
    assert data[12:16] == b"IHDR" and length == 13
    w, h, depth, colour, comp, filt, interlace = struct.unpack(">IIBBBBB", data[16:29])
    assert (w, h, depth, colour, comp, filt, interlace) == (3, 2, 8, 2, 0, 0, 0)
    assert struct.unpack(">I", data[29:33])[0] == zlib.crc32(data[12:29]) & 0xFFFFFFFF
    assert data.endswith(b"IEND" + struct.pack(">I", zlib.crc32(b"IEND") & 0xFFFFFFFF))
    idat_len = struct.unpack(">I", data[33:37])[0]
    raw = zlib.decompress(data[41:41 + idat_len])
    assert raw == b"\x00" + img[0].tobytes() + b"\x00" + img[1].tobytes()


@pytest.mark.parametrize(
    "bad",
    [np.zeros((2, 2), np.uint8), np.zeros((2, 2, 3), np.float64), np.zeros((0, 2, 3), np.uint8)],
)
def test_refuses_bad_images(bad: np.ndarray) -> None:
    with pytest.raises(ValueError):
        encode_png(bad)


def test_colour_scale_ends_nan_and_clipping() -> None:
    v = np.array([1e-3, 1.0, math.nan, 1e-9, math.inf, 1e-2])
    rgb = colour_scale(v, 1e-3, 1.0)
    assert rgb.shape == (6, 3) and rgb.dtype == np.uint8
    assert tuple(rgb[0]) == (68, 1, 84) and tuple(rgb[1]) == (253, 231, 37)
    assert tuple(rgb[2]) == NO_VALUE_RGB
    assert tuple(rgb[3]) == tuple(rgb[0]) and tuple(rgb[4]) == tuple(rgb[1])
    # Log scale: 1e-2 is a third of the way up, between the 2nd and 3rd control points.
    assert tuple(rgb[5]) == (50, 103, 139)
    # Green rises monotonically along the ramp.
    ramp = colour_scale(np.geomspace(1e-3, 1.0, 50), 1e-3, 1.0)
    assert np.all(np.diff(ramp[:, 1].astype(int)) >= 0)


def test_colour_scale_refuses_bad_range() -> None:
    with pytest.raises(ValueError):
        colour_scale(np.ones(2), 1.0, 1.0)
    with pytest.raises(ValueError):
        colour_scale(np.ones(2), 0.0, 1.0)
    assert colour_scale(np.array([0.5]), 0.0, 1.0, log=False).shape == (1, 3)
