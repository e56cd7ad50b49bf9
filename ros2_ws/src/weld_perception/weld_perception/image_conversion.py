"""sensor_msgs/Image and CompressedImage <-> numpy arrays, without per-element copies.

Pure module (no rclpy): it reads and fills message objects by duck typing, so it works on the
generated ``sensor_msgs.msg`` classes and on anything with the same fields. Arrays share the
message buffer where they can (``np.frombuffer``); a 1280 x 1024 bgr8 frame converts in a fraction
of a millisecond. Arrays are (H, W) for one channel and (H, W, C) otherwise, in the message's own
channel order unless a conversion is asked for.
"""

from __future__ import annotations

import array

import cv2
import numpy as np

from weld_perception.errors import ImageConversionError

# encoding -> (channels, numpy dtype)
ENCODINGS: dict[str, tuple[int, np.dtype]] = {
    'mono8': (1, np.dtype(np.uint8)),
    '8UC1': (1, np.dtype(np.uint8)),
    'mono16': (1, np.dtype(np.uint16)),
    '16UC1': (1, np.dtype(np.uint16)),
    'bgr8': (3, np.dtype(np.uint8)),
    'rgb8': (3, np.dtype(np.uint8)),
    '8UC3': (3, np.dtype(np.uint8)),
    'bgra8': (4, np.dtype(np.uint8)),
    'rgba8': (4, np.dtype(np.uint8)),
}

_TO_BGR = {
    'rgb8': cv2.COLOR_RGB2BGR,
    'bgra8': cv2.COLOR_BGRA2BGR,
    'rgba8': cv2.COLOR_RGBA2BGR,
}
_TO_GRAY = {
    'bgr8': cv2.COLOR_BGR2GRAY,
    '8UC3': cv2.COLOR_BGR2GRAY,
    'rgb8': cv2.COLOR_RGB2GRAY,
    'bgra8': cv2.COLOR_BGRA2GRAY,
    'rgba8': cv2.COLOR_RGBA2GRAY,
}


def image_to_array(msg) -> np.ndarray:
    """The pixels of a ``sensor_msgs/Image`` as an array in the message's encoding.

    The array is a read-only view of ``msg.data`` when the rows are unpadded (no copy).

    :param msg: a sensor_msgs/Image (fields height, width, encoding, is_bigendian, step, data)
    :return: (H, W) or (H, W, C) array, dtype uint8 or uint16
    :raises ImageConversionError: naming the encoding, size or byte count that is wrong
    """
    encoding = str(msg.encoding)
    if encoding not in ENCODINGS:
        raise ImageConversionError(f'unsupported encoding {encoding!r}; supported: '
                                   f'{", ".join(sorted(ENCODINGS))}')
    channels, dtype = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ImageConversionError(f'empty image: {width}x{height} {encoding}')
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ImageConversionError(f'step {step} B is less than one {encoding} row of width '
                                   f'{width} ({row_bytes} B)')
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size < step * height:
        raise ImageConversionError(f'truncated image: {buf.size} B of data for {width}x{height} '
                                   f'{encoding} with step {step} (expected {step * height} B)')
    rows = buf[:step * height].reshape(height, step)
    if step != row_bytes:
        rows = rows[:, :row_bytes]                      # a strided view, still no copy
    if dtype.itemsize > 1:
        order = '>' if msg.is_bigendian else '<'
        rows = np.ascontiguousarray(rows).view(dtype.newbyteorder(order)).astype(dtype)
    pixels = rows.reshape(height, width) if channels == 1 else rows.reshape(height, width,
                                                                            channels)
    return pixels


def to_bgr8(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """A (H, W, 3) bgr8 array from an array in ``encoding`` (a view when it already is bgr8)."""
    if encoding in ('bgr8', '8UC3'):
        return pixels
    if encoding in _TO_BGR:
        return cv2.cvtColor(pixels, _TO_BGR[encoding])
    return cv2.cvtColor(to_mono8(pixels, encoding), cv2.COLOR_GRAY2BGR)


def to_mono8(pixels: np.ndarray, encoding: str) -> np.ndarray:
    """A (H, W) uint8 array from an array in ``encoding``; 16-bit images by ``to_8bit``."""
    if encoding in ('mono8', '8UC1'):
        return pixels
    if encoding in ('mono16', '16UC1'):
        return to_8bit(pixels)
    if encoding in _TO_GRAY:
        return cv2.cvtColor(pixels, _TO_GRAY[encoding])
    raise ImageConversionError(f'unsupported encoding {encoding!r}')


def fill_image_msg(msg, pixels: np.ndarray, encoding: str | None = None):
    """Fill a ``sensor_msgs/Image`` with an array (one memcpy); header is left as it is.

    :param pixels: (H, W) or (H, W, C) uint8/uint16 array
    :param encoding: ROS encoding; default mono8 for (H, W) and bgr8 for (H, W, 3)
    :return: msg
    """
    pixels = np.asarray(pixels)
    if pixels.ndim not in (2, 3) or pixels.size == 0:
        raise ImageConversionError(f'expected a non-empty (H, W) or (H, W, C) array, got shape '
                                   f'{pixels.shape}')
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    if encoding is None:
        encoding = {1: 'mono8', 3: 'bgr8', 4: 'bgra8'}.get(channels)
        if pixels.dtype == np.uint16 and channels == 1:
            encoding = 'mono16'
    if encoding not in ENCODINGS:
        raise ImageConversionError(f'unsupported encoding {encoding!r}')
    want_channels, dtype = ENCODINGS[encoding]
    if want_channels != channels or pixels.dtype != dtype:
        raise ImageConversionError(f'array {pixels.shape} {pixels.dtype} does not match '
                                   f'encoding {encoding} ({want_channels} x {dtype})')
    pixels = np.ascontiguousarray(pixels)
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(pixels.shape[1] * channels * dtype.itemsize)
    data = array.array('B')
    data.frombytes(pixels.reshape(-1).view(np.uint8).data)   # one memcpy, no per-element work
    msg.data = data
    return msg


def compressed_to_array(msg, mono: bool = False) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (jpeg/png) into bgr8 (or mono8 when mono).

    :raises ImageConversionError: empty data or bytes the decoder cannot read
    """
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    if buf.size == 0:
        raise ImageConversionError(f'empty compressed image (format {msg.format!r})')
    flag = cv2.IMREAD_GRAYSCALE if mono else cv2.IMREAD_COLOR
    pixels = cv2.imdecode(buf, flag)
    if pixels is None:
        raise ImageConversionError(f'cannot decode {buf.size} B of compressed image data '
                                   f'(format {msg.format!r}): truncated or not jpeg/png')
    return pixels


def fill_compressed_msg(msg, pixels: np.ndarray, fmt: str = 'jpeg', quality: int = 95):
    """Encode a bgr8 or mono8 array into a ``sensor_msgs/CompressedImage`` (format jpeg/png)."""
    ext = {'jpeg': '.jpg', 'jpg': '.jpg', 'png': '.png'}.get(fmt)
    if ext is None:
        raise ImageConversionError(f'unsupported compressed format {fmt!r}; use jpeg or png')
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if ext == '.jpg' else []
    ok, encoded = cv2.imencode(ext, np.asarray(pixels), params)
    if not ok:
        raise ImageConversionError(f'cannot encode array {np.shape(pixels)} as {fmt}')
    msg.format = 'jpeg' if ext == '.jpg' else 'png'
    data = array.array('B')
    data.frombytes(encoded.data)
    msg.data = data
    return msg


def to_8bit(pixels: np.ndarray) -> np.ndarray:
    """uint8 pixels from uint8 (as they are) or uint16 ones, any channels. 16-bit pixels are
    shifted right by the bits the brightest one needs, less 8: true 16-bit data is divided by
    256, and 10- or 12-bit data in 16-bit pixels (a mono12 camera, its PNGs) by 4 or 16, not by
    256 into a black image of 16 grey levels.

    :raises ImageConversionError: another pixel type (float, 32-bit), named
    """
    if pixels.dtype == np.uint8:
        return pixels
    if pixels.dtype != np.uint16:
        raise ImageConversionError(f'unsupported pixel type {pixels.dtype} (8- or 16-bit '
                                   'unsigned integers only)')
    shift = max(0, int(pixels.max()).bit_length() - 8)
    return (pixels >> shift).astype(np.uint8)
