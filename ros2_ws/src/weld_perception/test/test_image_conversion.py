"""image_conversion: Image / CompressedImage <-> numpy round trips, and clear errors."""

import numpy as np
import pytest
from sensor_msgs.msg import CompressedImage, Image

from weld_perception.errors import ImageConversionError
from weld_perception.image_conversion import (compressed_to_array, fill_compressed_msg,
                                              fill_image_msg, image_to_array, to_8bit,
                                              to_bgr8, to_mono8)

RNG = np.random.default_rng(3)


@pytest.mark.parametrize('encoding, shape, dtype', [
    ('mono8', (1024, 1280), np.uint8), ('bgr8', (1024, 1280, 3), np.uint8),
    ('rgb8', (48, 64, 3), np.uint8), ('bgra8', (48, 64, 4), np.uint8),
    ('mono16', (48, 64), np.uint16)])
def test_round_trip_is_exact(encoding, shape, dtype):
    pixels = RNG.integers(0, np.iinfo(dtype).max, shape, dtype=dtype)
    msg = fill_image_msg(Image(), pixels, encoding)
    assert (msg.height, msg.width, msg.encoding) == (shape[0], shape[1], encoding)
    back = image_to_array(msg)
    assert back.dtype == dtype and back.shape == shape
    assert np.array_equal(back, pixels)


def test_array_is_a_view_of_the_message_buffer():
    pixels = RNG.integers(0, 255, (64, 80, 3), dtype=np.uint8)
    msg = fill_image_msg(Image(), pixels, 'bgr8')
    view = image_to_array(msg)
    view_bytes = np.frombuffer(msg.data, np.uint8)
    assert np.shares_memory(view, view_bytes)


def test_padded_rows_are_cropped():
    pixels = RNG.integers(0, 255, (10, 7), dtype=np.uint8)
    padded = np.zeros((10, 12), np.uint8)
    padded[:, :7] = pixels
    msg = Image(height=10, width=7, encoding='mono8', step=12, data=padded.tobytes())
    assert np.array_equal(image_to_array(msg), pixels)


def test_colour_conversions():
    bgr = RNG.integers(0, 255, (8, 9, 3), dtype=np.uint8)
    rgb = bgr[:, :, ::-1].copy()
    assert np.array_equal(to_bgr8(rgb, 'rgb8'), bgr)
    assert to_mono8(bgr, 'bgr8').shape == (8, 9)
    assert np.array_equal(to_mono8(np.full((2, 2), 0xF234, np.uint16), 'mono16'),
                          np.full((2, 2), 0xF2, np.uint8))


def test_16_bit_pixels_keep_their_contrast_whatever_bits_the_camera_fills():
    scene = RNG.integers(0, 256, (6, 7)).astype(np.uint16)
    scene[0, 0] = 255                                   # the brightest pixel: full scale
    for bits in (16, 12, 10, 8):
        pixels = scene << (bits - 8) | RNG.integers(0, 1 << (bits - 8), scene.shape,
                                                    dtype=np.uint16)
        assert np.array_equal(to_8bit(pixels), scene.astype(np.uint8)), bits
        assert np.array_equal(to_mono8(pixels, 'mono16'), scene.astype(np.uint8))
    colour = RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)
    assert to_8bit(colour) is colour
    with pytest.raises(ImageConversionError, match='pixel type float32'):
        to_8bit(np.zeros((4, 4), np.float32))


@pytest.mark.parametrize('fields, match', [
    (dict(height=4, width=4, encoding='yuv422', step=8, data=bytes(32)), 'unsupported'),
    (dict(height=0, width=4, encoding='mono8', step=4, data=b''), 'empty image'),
    (dict(height=4, width=4, encoding='bgr8', step=12, data=bytes(40)), 'truncated image: 40 B'),
    (dict(height=4, width=4, encoding='bgr8', step=8, data=bytes(48)), 'step 8 B'),
])
def test_bad_messages_name_the_problem(fields, match):
    with pytest.raises(ImageConversionError, match=match):
        image_to_array(Image(**fields))


@pytest.mark.parametrize('fmt', ['png', 'jpeg'])
def test_compressed_round_trip(fmt):
    base = np.tile(np.linspace(0, 255, 64, dtype=np.uint8), (48, 1))
    bgr = np.dstack([base, base[::-1], base.T[:48, :48].repeat(2, axis=1)[:, :64]])
    msg = fill_compressed_msg(CompressedImage(), bgr, fmt)
    assert msg.format == fmt
    back = compressed_to_array(msg)
    tol = 0 if fmt == 'png' else 12
    assert back.shape == bgr.shape
    assert np.abs(back.astype(int) - bgr).mean() <= tol


def test_bad_compressed_data():
    with pytest.raises(ImageConversionError, match='empty compressed'):
        compressed_to_array(CompressedImage(format='jpeg', data=b''))
    good = fill_compressed_msg(CompressedImage(), np.zeros((16, 16), np.uint8), 'jpeg')
    broken = CompressedImage(format='jpeg', data=bytes(good.data)[:20])
    with pytest.raises(ImageConversionError, match='cannot decode'):
        compressed_to_array(broken)
