"""Image sizes from file headers, and the limits checked before any pixel is decoded.

A decompression bomb (a small file whose header claims 20000 x 20000 pixels) costs gigabytes the
moment it is decoded, so lasercal reads the size first: :func:`image_header_size` parses the
header of PNG, JPEG, BMP, TIFF, WebP and PNM files, recognised by their leading bytes, and
:class:`ImageLimits` refuses what is too large with a one-line error naming the file.
"""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass

from lasercal.errors import ConfigError, InputImageError

__all__ = ["ImageLimits", "image_header_size"]


@dataclass(frozen=True)
class ImageLimits:
    """The largest image or video frame lasercal decodes.

    A decoded frame takes ``3 * width * height`` bytes (twice that while BGR becomes RGB), while
    its file may be tiny: a 1 MB PNG can declare 20000x20000 pixels and take 2.4 GB to decode.
    The size is read from the header first and refused above these limits.

    Attributes
    ----------
    max_pixels : int
        Largest ``width * height`` (default 50 megapixels: about 300 MB while decoding).
    max_side_px : int
        Largest width or height, pixels.

    Raises
    ------
    ConfigError
        When a limit is not a positive integer.

    Examples
    --------
    >>> ImageLimits(max_pixels=200_000_000).max_side_px
    20000
    """

    max_pixels: int = 50_000_000
    max_side_px: int = 20_000

    def __post_init__(self) -> None:
        for name in ("max_pixels", "max_side_px"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"{name}: expected a positive integer, got {value!r}")

    def check(self, name: str, width: int, height: int) -> None:
        """Raise :class:`InputImageError` naming ``name`` if ``width x height`` is too large."""
        if width * height <= self.max_pixels and max(width, height) <= self.max_side_px:
            return
        raise InputImageError(
            f"{name}: image is {width}x{height} ({width * height / 1e6:.1f} Mpx), above the "
            f"limit of {self.max_pixels / 1e6:g} Mpx and {self.max_side_px} px a side; not "
            "decoded (raise the limit with ImageLimits if the file is genuine)")


def _png_size(data: bytes) -> tuple[int, int]:
    """Width, height from a PNG's IHDR chunk; a CRC mismatch is refused, as libpng would."""
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise InputImageError("corrupt PNG header: no IHDR chunk")
    if zlib.crc32(data[12:29]) != struct.unpack(">I", data[29:33])[0]:
        raise InputImageError("corrupt PNG header: IHDR checksum mismatch")
    w, h = struct.unpack(">II", data[16:24])
    return w, h


# SOF0-SOF15 start a frame header; C4 (DHT), C8 (JPG) and CC (DAC) share the range but do not
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_NO_LENGTH = frozenset([0x01, *range(0xD0, 0xD9)])  # TEM, RST0-7, SOI


def _jpeg_size(data: bytes) -> tuple[int, int]:
    """Width, height from the first SOF marker, walking the segments after SOI."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            break
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte before a marker
            i += 1
            continue
        if marker in _JPEG_NO_LENGTH:
            i += 2
            continue
        if marker in _JPEG_SOF and i + 9 <= len(data):
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return w, h
        if marker in (0xD9, 0xDA):  # EOI or start of scan before any frame header
            break
        i += 2 + struct.unpack(">H", data[i + 2:i + 4])[0]
    raise InputImageError("corrupt JPEG header: no frame (SOF) marker before the image data")


def _bmp_size(data: bytes) -> tuple[int, int]:
    """Width, height from a BMP's DIB header (negative height: rows stored top-down)."""
    if len(data) < 26:
        raise InputImageError("corrupt BMP header: file too short")
    if struct.unpack("<I", data[14:18])[0] == 12:  # BITMAPCOREHEADER: 16-bit sizes
        w, h = struct.unpack("<HH", data[18:22])
    else:
        w, h = struct.unpack("<ii", data[18:26])
    return abs(w), abs(h)


def _tiff_size(data: bytes) -> tuple[int, int]:
    """Width, height from the first IFD's ImageWidth (256) and ImageLength (257) tags."""
    e = "<" if data[:2] == b"II" else ">"
    try:
        (ifd,) = struct.unpack(e + "I", data[4:8])
        (n,) = struct.unpack(e + "H", data[ifd:ifd + 2])
        tags: dict[int, int] = {}
        for k in range(n):
            tag, kind = struct.unpack(e + "HH", data[ifd + 2 + 12 * k:ifd + 6 + 12 * k])
            value = data[ifd + 10 + 12 * k:ifd + 14 + 12 * k]
            short = kind == 3  # SHORT; otherwise LONG
            tags[tag] = struct.unpack(e + ("H" if short else "I"), value[:2 if short else 4])[0]
        return tags[256], tags[257]
    except (struct.error, KeyError):
        raise InputImageError("corrupt TIFF header: no image width and length in the first "
                              "directory") from None


def _webp_size(data: bytes) -> tuple[int, int]:
    """Width, height from a WebP's first chunk (lossy VP8, lossless VP8L or extended VP8X)."""
    chunk = data[12:16]
    if chunk == b"VP8 " and len(data) >= 30:
        w, h = struct.unpack("<HH", data[26:30])
        return w & 0x3FFF, h & 0x3FFF
    if chunk == b"VP8L" and len(data) >= 25:
        (bits,) = struct.unpack("<I", data[21:25])
        return 1 + (bits & 0x3FFF), 1 + ((bits >> 14) & 0x3FFF)
    if chunk == b"VP8X" and len(data) >= 30:
        return (1 + int.from_bytes(data[24:27], "little"),
                1 + int.from_bytes(data[27:30], "little"))
    raise InputImageError("corrupt WebP header: no VP8, VP8L or VP8X chunk")


def _pnm_size(data: bytes) -> tuple[int, int]:
    """Width, height from a PBM/PGM/PPM header (ASCII tokens, ``#`` comments)."""
    tokens = re.sub(rb"#[^\n]*", b" ", data[:1024]).split()
    if len(tokens) < 3 or not (tokens[1].isdigit() and tokens[2].isdigit()):
        raise InputImageError("corrupt PNM header: no width and height after the magic number")
    return int(tokens[1]), int(tokens[2])


_HEADERS: tuple[tuple[Callable[[bytes], bool], Callable[[bytes], tuple[int, int]]], ...] = (
    (lambda d: d[:8] == b"\x89PNG\r\n\x1a\n", _png_size),
    (lambda d: d[:3] == b"\xff\xd8\xff", _jpeg_size),
    (lambda d: d[:2] == b"BM", _bmp_size),
    (lambda d: d[:4] in (b"II*\x00", b"MM\x00*"), _tiff_size),
    (lambda d: d[:4] == b"RIFF" and d[8:12] == b"WEBP", _webp_size),
    (lambda d: re.match(rb"P[1-6]\s", d[:3]) is not None, _pnm_size),
)


def image_header_size(data: bytes) -> tuple[int, int] | None:
    """An image's ``(width, height)`` read from its file header, without decoding pixels.

    The format is told by its magic number, not the file name: PNG (IHDR), JPEG (the first
    SOF0-SOF15 marker), BMP, TIFF (first directory), WebP and PBM/PGM/PPM.

    Parameters
    ----------
    data : bytes
        The file's bytes (at least its header).

    Returns
    -------
    (int, int) or None
        Width and height, pixels; None for another format (the caller decodes it with OpenCV and
        checks the size afterwards).

    Raises
    ------
    InputImageError
        When the magic number is known but the header is corrupt (a PNG whose IHDR checksum
        does not match, a JPEG with no frame marker, ...); the message does not name the file.

    Examples
    --------
    >>> import cv2, numpy as np
    >>> image_header_size(cv2.imencode(".png", np.zeros((3, 5), np.uint8))[1].tobytes())
    (5, 3)
    """
    for matches, parse in _HEADERS:
        if matches(data):
            return parse(data)
    return None
