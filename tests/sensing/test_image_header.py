import struct

import cv2
import numpy as np
import pytest

from lasercal.errors import ConfigError, InputImageError
from lasercal.sensing.image_header import ImageLimits, image_header_size
from tests.sensing.test_images import _png_bytes


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tif", ".webp", ".ppm", ".pgm"])
def test_image_header_size_reads_what_opencv_wrote(ext):
    img = np.zeros((30, 70), np.uint8) if ext == ".pgm" else np.zeros((30, 70, 3), np.uint8)
    assert image_header_size(cv2.imencode(ext, img)[1].tobytes()) == (70, 30)


def test_image_header_size_patched_png_and_refusals():
    assert image_header_size(_png_bytes(40000, 40000)) == (40000, 40000)
    # a bad IHDR checksum is refused, as libpng refuses it, rather than trusted or ignored
    with pytest.raises(InputImageError, match="IHDR checksum mismatch"):
        image_header_size(_png_bytes(40000, 40000, fix_crc=False))
    with pytest.raises(InputImageError, match="no frame .SOF. marker"):
        image_header_size(b"\xff\xd8\xff\xd9" + bytes(8))
    assert image_header_size(b"GIF89a" + bytes(20)) is None  # another format: OpenCV decides


def test_image_header_size_jpeg_skips_app_segments_to_sof2():
    # SOI, APP0 (16 bytes), SOF2 (progressive) 640x480
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + bytes(14)
    sof2 = b"\xff\xc2" + struct.pack(">HBHHB", 11, 8, 480, 640, 3) + bytes(2)
    assert image_header_size(b"\xff\xd8" + app0 + sof2) == (640, 480)


def test_limits_refuse_too_many_pixels_or_too_long_a_side():
    limits = ImageLimits(max_pixels=100, max_side_px=20)
    limits.check("ok.png", 10, 10)
    with pytest.raises(InputImageError, match="big.png: image is 11x10"):
        limits.check("big.png", 11, 10)
    with pytest.raises(InputImageError, match="long.png: image is 21x1"):
        limits.check("long.png", 21, 1)
    with pytest.raises(ConfigError, match="max_pixels"):
        ImageLimits(max_pixels=0)
