"""The dataset's PNG encoders against two independent decoders (OpenCV's libpng, Pillow)."""

import io
import zlib

import cv2
import numpy as np
import pytest
from PIL import Image

from synth.dataset.png_rgb import encode_png_gray16, encode_png_labels8, encode_png_rgb8


@pytest.mark.parametrize("shape", [(480, 640, 3), (7, 1, 3), (1, 5, 3), (33, 17, 3)])
def test_round_trip_through_libpng_and_pillow(shape):
    rng = np.random.default_rng(sum(shape))
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    img[: shape[0] // 2] = img[: shape[0] // 2] // 16 * 16  # runs and wrap-around in Sub
    data = encode_png_rgb8(img)
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(bgr[..., ::-1].reshape(shape), img)
    with Image.open(io.BytesIO(data)) as im:
        assert im.mode == "RGB" and im.size == (shape[1], shape[0])
        np.testing.assert_array_equal(np.asarray(im), img)
    assert encode_png_rgb8(img) == data  # same image, same bytes


def test_a_strided_view_encodes_its_pixels():
    img = np.random.default_rng(1).integers(0, 256, (20, 30, 4), dtype=np.uint8)
    data = encode_png_rgb8(img[::2, ::3, :3])
    with Image.open(io.BytesIO(data)) as im:
        np.testing.assert_array_equal(np.asarray(im), img[::2, ::3, :3])


_BAD = [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 3), np.uint16), np.zeros((0, 4, 3), np.uint8)]


@pytest.mark.parametrize("bad", _BAD)
def test_refuses_what_is_not_8_bit_rgb(bad):
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        encode_png_rgb8(bad)


def test_camera_frames_deflate_to_the_bytes_stdlib_zlib_gives():
    """zlib-ng's Huffman-only stream is zlib's: the set's bytes do not depend on which of
    the two deflated them (a noisy frame, as the sensor model makes them)."""
    rng = np.random.default_rng(7)
    base = np.linspace(0, 200, 640 * 3).reshape(1, 640, 3)
    img = np.clip(base + rng.normal(0, 6, (480, 640, 3)), 0, 255).astype(np.uint8)
    data = encode_png_rgb8(img)
    start = data.index(b"IDAT") + 4
    n = int.from_bytes(data[start - 8 : start - 4], "big")
    raw = zlib.decompress(data[start : start + n])
    z = zlib.compressobj(1, zlib.DEFLATED, 15, 9, zlib.Z_HUFFMAN_ONLY)
    assert z.compress(raw) + z.flush() == data[start : start + n]


@pytest.mark.parametrize("shape", [(480, 640), (1, 1), (7, 3), (240, 320)])
def test_labels_and_depth_round_trip_through_libpng_and_pillow(shape):
    rng = np.random.default_rng(sum(shape))
    labels = rng.integers(0, 5, shape, dtype=np.uint8)
    labels[: shape[0] // 2] = 255  # long runs, as masks have
    depth = rng.integers(0, 65536, shape, dtype=np.uint16)
    depth[: shape[0] // 2] = np.arange(shape[1], dtype=np.uint16) * 300  # wraps in Sub
    for img, data in ((labels, encode_png_labels8(labels)), (depth, encode_png_gray16(depth))):
        back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert back.dtype == img.dtype
        np.testing.assert_array_equal(back.reshape(shape), img)
        with Image.open(io.BytesIO(data)) as im:
            assert im.size == (shape[1], shape[0])
            np.testing.assert_array_equal(np.asarray(im).astype(img.dtype).reshape(shape), img)


@pytest.mark.parametrize(
    "encode, bad",
    [
        (encode_png_labels8, np.zeros((4, 4), np.uint16)),
        (encode_png_labels8, np.zeros((4, 4, 3), np.uint8)),
        (encode_png_gray16, np.zeros((4, 4), np.uint8)),
        (encode_png_gray16, np.zeros((0, 4), np.uint16)),
    ],
)
def test_single_channel_encoders_refuse_other_images(encode, bad):
    with pytest.raises(ValueError, match="HxW"):
        encode(bad)
