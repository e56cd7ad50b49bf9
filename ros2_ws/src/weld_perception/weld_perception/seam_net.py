"""The learned seam map: a small fully convolutional network that marks the joint (pure).

The classical searches (gap_search, line_search, boundary_search) measure a joint they can see
as a dark gap, a dark line or a sharp step. Where two plates touch with no gap, or a fillet's
corner is only where one surface meets another, the joint is a change of texture, brightness
and direction of the brushing, and a model of it in a few hand-made measures gave few right
answers (see boundary_search). This network is trained on the renderer's photo-like scenes
(``training/``, seeded; never on the hard set the benchmark scores) to give, per pixel of a
small copy of the image, the probability that the joint passes there.

At run time it needs OpenCV alone (``cv2.dnn`` reads the ONNX file); ``net_input`` is the one
preprocessing, shared by the training data export and the detector:

- grey, area-reduced to a long side of ``NET_SIDE`` px (so every size from 640x480 to 4K gives
  the network the same scale of plates and table);
- the log of the grey level (a contrast in dim light and in bright light is the same ratio),
  less its mean over the image, over its standard deviation (the exposure drops out);
- padded (reflected) to a multiple of ``PAD_MULTIPLE`` px for the network's three halvings.

The model file is ``config/seam_net.onnx`` beside ``config/seam_net.json`` (what it was trained
on, how, its input size): ``load_seam_net`` checks that the two belong together.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import threading

import cv2
import numpy as np

from weld_perception.camera_model import config_dir
from weld_perception.errors import PerceptionError
from weld_perception.seam_result import to_gray

NET_SIDE = 320              # [px] long side of the image the network sees
PAD_MULTIPLE = 8            # the network halves its input three times
_LOG_OFFSET = 12.0          # [grey] added before the log: a level in the black is noise
_MIN_STD = 0.05             # [log] floor of the spread the input is divided by (a flat image)
MODEL_FILE = 'seam_net.onnx'   # in the package's config folder (camera_model.config_dir)


class SeamNetError(PerceptionError):
    """The network's model file is missing, corrupt or does not match its description."""


def net_input(image: np.ndarray) -> tuple[np.ndarray, float]:
    """The network's input for one image (mono8 or bgr8, any size) and the factor from its
    pixels to the image's (image px = factor x input px, about; pixel centres kept).

    :return: (H, W) float32, long side NET_SIDE (smaller images are not enlarged), not padded
    """
    gray = to_gray(image)
    h, w = gray.shape
    factor = max(h, w) / float(NET_SIDE)
    if factor > 1.0:
        size = (max(8, int(round(w / factor))), max(8, int(round(h / factor))))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
        factor = 0.5 * (w / size[0] + h / size[1])
    else:
        factor = 1.0
    x = np.log(gray.astype(np.float32) + _LOG_OFFSET)
    x -= float(x.mean())
    x /= max(float(x.std()), _MIN_STD)
    return x, factor


def padded(x: np.ndarray) -> np.ndarray:
    """x reflected at its bottom and right to a multiple of PAD_MULTIPLE px a side."""
    h, w = x.shape
    ph, pw = (-h) % PAD_MULTIPLE, (-w) % PAD_MULTIPLE
    if ph == 0 and pw == 0:
        return x
    return cv2.copyMakeBorder(x, 0, ph, 0, pw, cv2.BORDER_REFLECT_101)


@dataclasses.dataclass
class SeamNet:
    """The loaded network: ``probability(image)`` is its map of the joint. One forward pass at
    a time: a cv2.dnn.Net run from two threads at once fails (net_search.MapOnThread runs it
    beside the caller's thread)."""

    net: cv2.dnn.Net
    info: dict
    _lock: threading.Lock = dataclasses.field(default_factory=threading.Lock, repr=False,
                                              compare=False)

    def probability(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """P(the joint passes here) per pixel of net_input(image), and net_input's factor.

        :return: (H, W) float32 in [0, 1] (the input's size, padding removed), factor
        """
        x, factor = net_input(image)
        h, w = x.shape
        blob = padded(x)[None, None].astype(np.float32)
        with self._lock:
            self.net.setInput(blob)
            logits = self.net.forward()[0, 0, :h, :w]
        return (1.0 / (1.0 + np.exp(-logits))).astype(np.float32), factor


def load_seam_net(path: str | pathlib.Path | None = None) -> SeamNet:
    """The network in path (default config/seam_net.onnx) and its description (.json beside).

    :raises SeamNetError: naming the file, when either is missing or unreadable, or when the
        description's input size is not this module's
    """
    onnx = pathlib.Path(path) if path else config_dir() / MODEL_FILE
    meta = onnx.with_suffix('.json')
    for f in (onnx, meta):
        if not f.is_file():
            raise SeamNetError(f'seam network: {f} does not exist (train it with '
                               '`make seam-net`, see training/README.md)')
    try:
        info = json.loads(meta.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SeamNetError(f'seam network: {meta} is not readable JSON: {exc}') from exc
    if info.get('net_side') != NET_SIDE or info.get('pad_multiple') != PAD_MULTIPLE:
        raise SeamNetError(f'seam network: {meta} describes an input of net_side '
                           f'{info.get("net_side")}, pad_multiple {info.get("pad_multiple")}; '
                           f'this code gives {NET_SIDE}, {PAD_MULTIPLE}: retrain it')
    try:
        net = cv2.dnn.readNetFromONNX(str(onnx))
    except cv2.error as exc:
        raise SeamNetError(f'seam network: {onnx} is not a model OpenCV can read: '
                           f'{str(exc).strip().splitlines()[-1]}') from exc
    net.setPreferableBackend(cv2.dnn.DNN_BACKEND_OPENCV)
    net.setPreferableTarget(cv2.dnn.DNN_TARGET_CPU)
    return SeamNet(net=net, info=info)
