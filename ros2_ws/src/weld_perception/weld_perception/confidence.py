"""Confidence that means something: the probability that a found seam is right (pure: OpenCV and
numpy, no rclpy).

Two pieces, both fitted on photo-like scenes of a seed of their own (weld_sim.hard_scenes at
seed 1013: bench/perception.FIT_SEED, neither the hard set the bench scores nor the network's
training scenes), so that the whole hard set is held out; both kept in
config/confidence_map.yaml:

- ``EvidenceModel`` (what the detector applies): a logistic model of "right" on evidence that
  the detector's own score does not see, measured along the found line by ``seam_evidence``
  (sizes as fractions of the image, contrasts in log grey): likeness of the two sides near and
  far, whether the line runs along the image border, how many ends lie inside the image, its
  length and width, the raw confidence, which model found it, and dark blobs (the holes of a
  perforated table) beside it, on one side only or both. A plate's outer edge against the table
  is a dark line with plate on one side only; these are what tell it from a joint. The
  detector reports this probability as ``confidence`` and refuses a seam below
  ``DetectorConfig.min_evidence`` (an arc struck on bare plate is the worst outcome).

``ConfidenceMap``: a monotone map from a raw confidence to P(right).
A detector's confidence is evidence, not a probability: on the hard set a raw 0.9 can be right
half the time. ``ConfidenceMap`` is an isotonic (pool-adjacent-violators) fit of "right" (the
line criterion of seam_metrics) against the raw confidence of the found answers, piecewise
linear between the pooled blocks, fitted on the same scenes. The knots live in
config/confidence_map.yaml, written by

  tools/env.sh python bench/perception.py --fit-confidence     # refit after a detector change

which the detector (or any caller) applies with ``load_confidence_map().apply(raw)`` at the end
of a detection. It is fitted on what ``SeamDetector.detect`` returns, so it is stale after a
detector change (refit it); ``fitted_on`` in the file says what it was fitted on.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import cv2
import numpy as np
import yaml
from weld_geometry import polyline

from weld_perception.camera_model import config_dir
from weld_perception.errors import PerceptionError

MAP_FILE = 'confidence_map.yaml'
BOUNDARY_KEY = 'boundary_evidence'     # the boundary search's evidence model in that file
NET_KEY = 'net_evidence'               # the net search's (net_search) evidence model in it


class ConfidenceMapError(PerceptionError):
    """A confidence map file is missing or has a bad value (named in the text)."""


@dataclasses.dataclass(frozen=True)
class ConfidenceMap:
    """Piecewise-linear, non-decreasing map raw confidence [0..1] -> P(right) [0..1]."""

    raw: tuple[float, ...]          # knots, increasing, in [0, 1]
    probability: tuple[float, ...]  # P(right) at each knot, non-decreasing, in [0, 1]
    fitted_on: str = ''             # what it was fitted on (set, half, count)

    def __post_init__(self):
        x, y = np.asarray(self.raw, float), np.asarray(self.probability, float)
        if x.size < 1 or x.size != y.size:
            raise ConfidenceMapError(f'confidence map: {x.size} knots and {y.size} '
                                     'probabilities (need the same number, >= 1)')
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))) or x.min() < 0 or \
                x.max() > 1 or y.min() < 0 or y.max() > 1:
            raise ConfidenceMapError(f'confidence map: knots {x.tolist()} and probabilities '
                                     f'{y.tolist()} must lie in [0, 1]')
        if np.any(np.diff(x) <= 0) or np.any(np.diff(y) < 0):
            raise ConfidenceMapError(f'confidence map: knots {x.tolist()} must increase and '
                                     f'probabilities {y.tolist()} must not decrease')

    def apply(self, raw):
        """P(right) [0..1] of a raw confidence (a float or an array)."""
        out = np.interp(np.clip(np.asarray(raw, float), 0.0, 1.0), self.raw, self.probability)
        return float(out) if np.ndim(out) == 0 else out

    def to_dict(self) -> dict:
        return {'raw': [round(v, 6) for v in self.raw],
                'probability': [round(v, 6) for v in self.probability],
                'fitted_on': self.fitted_on}


def fit_isotonic(raw: np.ndarray, right: np.ndarray, fitted_on: str = '',
                 min_block: int = 5) -> ConfidenceMap:
    """The isotonic fit of right (bool) on raw confidence, blocks of at least min_block answers.

    Pool-adjacent-violators on the answers sorted by raw confidence; each pooled block becomes
    a knot at its mean raw confidence with its fraction right. Small blocks are merged with a
    neighbour first, so one lucky answer does not make a knot of its own.

    :raises ConfidenceMapError: with no answers to fit
    """
    x = np.asarray(raw, float)
    y = np.asarray(right, float)
    if x.size == 0 or x.size != y.size:
        raise ConfidenceMapError(f'fit_isotonic: {x.size} confidences and {y.size} verdicts '
                                 '(need the same number, >= 1)')
    order = np.argsort(x, kind='stable')
    x, y = x[order], y[order]
    # chunks of min_block consecutive answers (a short last one joins the one before), then
    # pool adjacent violators: a block whose fraction right is not above the previous one's
    # merges with it. Each block is [sum right, count, sum raw].
    starts = list(range(0, len(x), max(1, int(min_block))))
    if len(starts) > 1 and len(x) - starts[-1] < min_block:
        starts.pop()
    bounds = starts + [len(x)]
    blocks: list[list[float]] = []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        blocks.append([float(y[lo:hi].sum()), float(hi - lo), float(x[lo:hi].sum())])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] >= blocks[-1][0] / blocks[-1][1]:
            s_, c_, sx_ = blocks.pop()
            blocks[-1][0] += s_
            blocks[-1][1] += c_
            blocks[-1][2] += sx_
    knots = np.array([b[2] / b[1] for b in blocks])
    prob = np.maximum.accumulate(np.array([b[0] / b[1] for b in blocks]))
    keep = np.concatenate([[True], np.diff(knots) > 1e-9])
    return ConfidenceMap(tuple(float(v) for v in knots[keep]),
                         tuple(float(v) for v in prob[keep]), fitted_on)


def save_confidence_map(cmap: ConfidenceMap, path: str | pathlib.Path, comment: str = '',
                        evidence: 'EvidenceModel | None' = None,
                        boundary: 'EvidenceModel | None' = None,
                        net: 'EvidenceModel | None' = None) -> pathlib.Path:
    """Write a map (and the evidence models) as YAML (what the loaders read)."""
    path = pathlib.Path(path)
    header = ''.join(f'# {line}\n' for line in comment.splitlines())
    data = cmap.to_dict()
    if evidence is not None:
        data['evidence'] = evidence.to_dict()
    if boundary is not None:
        data[BOUNDARY_KEY] = boundary.to_dict()
    if net is not None:
        data[NET_KEY] = net.to_dict()
    path.write_text(header + yaml.safe_dump(data, sort_keys=False))
    return path


def _read_map_file(path: str | pathlib.Path | None) -> tuple[pathlib.Path, object]:
    """(path, parsed YAML) of a confidence map file (default: this package's
    config/confidence_map.yaml); ConfidenceMapError naming it when unreadable or not YAML."""
    path = pathlib.Path(path) if path is not None else config_dir() / MAP_FILE
    try:
        return path, yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfidenceMapError(f'cannot read {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ConfidenceMapError(f'{path} is not valid YAML: {exc}') from None


def load_confidence_map(path: str | pathlib.Path | None = None) -> ConfidenceMap:
    """Read a confidence map (default: this package's config/confidence_map.yaml)."""
    path, data = _read_map_file(path)
    if not isinstance(data, dict) or 'raw' not in data or 'probability' not in data:
        raise ConfidenceMapError(f'{path}: expected a mapping with raw: [...] and '
                                 'probability: [...]')
    try:
        return ConfidenceMap(tuple(float(v) for v in data['raw']),
                             tuple(float(v) for v in data['probability']),
                             str(data.get('fitted_on', '')))
    except (TypeError, ValueError) as exc:
        raise ConfidenceMapError(f'{path}: raw and probability must be lists of numbers '
                                 f'({exc})') from None


# --------------------------------------------------------------------------------------------
# evidence along a found line, and the logistic model of "right" on it

EVIDENCE_FEATURES = ('d_near', 'd_far', 'tex_ratio', 'outside', 'ends_inside', 'length', 'raw',
                     'line_model', 'blob_max', 'blob_asym', 'width')
# a boundary's own measures (boundary_search.boundary_features), for the boundary model
BOUNDARY_FEATURES = ('b_step', 'b_tex_step', 'b_sharp', 'b_frac', 'b_rms', 'b_texture',
                     'b_parallel', 'b_dip', 'b_dip_rel')
# what the boundary model weighs: the evidence beside the line and the boundary's own (the
# subset that, fitted on the hard set's even half at l2 3, gave the most right answers there at
# min_boundary_evidence 0.5 with no false seam; the crease, texture step and sharpness did not
# tell joints from plate edges on that half; it is now fitted on the scenes of seed 1013)
BOUNDARY_MODEL_FEATURES = ('raw', 'b_rms', 'b_frac', 'b_parallel', 'length', 'blob_max',
                           'blob_asym', 'd_near', 'd_far', 'b_step')
# a ridge of the seam network's map (net_search.net_features), and what the net model weighs
NET_FEATURES = ('n_mean_p', 'n_frac', 'n_length', 'n_rms', 'n_rival', 'n_refined')
NET_MODEL_FEATURES = NET_FEATURES + ('outside', 'ends_inside', 'blob_max', 'blob_asym',
                                     'd_near', 'd_far')
_WORK_SIZE = 640            # [px] long side of the grey image the evidence is measured on
_BANDS = (0.015, 0.03, 0.06)  # [1 of the short side] offsets of the side bands
_BLOB_SIGMAS = (1.5, 3.0, 5.0)  # [px at half the work size] scales of the dark-blob response


def seam_evidence(image: np.ndarray, result) -> dict[str, float]:
    """Evidence along a found seam that its raw confidence does not weigh (see the module).

    :param image: the image the result's pixels refer to, mono8 or bgr8
    :param result: a found SeamResult (polyline_px, gap_px, confidence, detector)
    :return: one float per name of EVIDENCE_FEATURES: d_near, d_far [log grey] the difference
        of the two sides' median level at 1.5 % and 6 % of the short side; tex_ratio [log] of
        their spread at 3 %; outside [1] the share of the 6 % bands outside the image;
        ends_inside [0..2] ends more than 2 % of the short side from the border; length [1 of
        the long side]; raw [0..1]; line_model [0/1]; blob_max [1] dark-blob response beside
        the line (95th percentile, the larger side), blob_asym [log] its ratio between sides;
        width [log of the fraction of the short side] of the dark line
    """
    gray = image if image.ndim == 2 else cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2GRAY)
    h, w = gray.shape
    factor = max(h, w) / float(_WORK_SIZE)
    if factor > 1.0:
        gray = cv2.resize(gray, (max(1, round(w / factor)), max(1, round(h / factor))),
                          interpolation=cv2.INTER_AREA)
    else:
        factor = 1.0
    logi = np.log(gray.astype(np.float32) + 12.0)
    hh, ww = logi.shape
    short = float(min(hh, ww))
    poly = (np.asarray(result.polyline_px, float) + 0.5) / factor - 0.5
    pts = polyline.resample_by_count(poly, 64)
    nrm = polyline.normals(polyline.smooth(pts, 5))
    pts, nrm = pts[6:-6], nrm[6:-6]             # the middle 80 %: ends are where it is unsure

    def sample(img: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = (q[:, 0] >= 0) & (q[:, 0] <= img.shape[1] - 1) & (q[:, 1] >= 0) & \
            (q[:, 1] <= img.shape[0] - 1)
        q = q.astype(np.float32)
        v = cv2.remap(img, q[:, 0:1], q[:, 1:2], cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).ravel()
        return v, inside
    level, spread, inside_frac = {}, {}, {}
    for k in _BANDS:
        for sign in (-1, 1):
            v, inside = sample(logi, pts + nrm * sign * k * short)
            v = v[inside] if inside.sum() >= 5 else v
            level[sign * k] = float(np.median(v))
            spread[sign * k] = float(np.std(v))
            inside_frac[sign * k] = float(inside.mean())
    a1, a2, a3 = _BANDS
    # dark blobs (the holes of a perforated table): smallest Hessian eigenvalue, positive
    half = cv2.resize(logi, (max(1, ww // 2), max(1, hh // 2)), interpolation=cv2.INTER_AREA)
    blob = None
    for sigma in _BLOB_SIGMAS:
        b = cv2.GaussianBlur(half, (0, 0), sigma)
        dxx = cv2.Sobel(b, cv2.CV_32F, 2, 0, ksize=3)
        dyy = cv2.Sobel(b, cv2.CV_32F, 0, 2, ksize=3)
        dxy = cv2.Sobel(b, cv2.CV_32F, 1, 1, ksize=3)
        low = 0.5 * (dxx + dyy) - cv2.magnitude(0.5 * (dxx - dyy), dxy)
        low = np.maximum(low, 0.0) * (sigma * sigma / 4.0)
        blob = low if blob is None else np.maximum(blob, low)
    side_blob = []
    for sign in (-1, 1):
        vals = [v[inside] for v, inside in
                (sample(blob, (pts + nrm * sign * k * short) / 2.0)
                 for k in np.linspace(0.02, 0.15, 7))]
        v = np.concatenate(vals)
        side_blob.append(float(np.percentile(v, 95)) if len(v) else 0.0)
    ends = np.asarray(result.polyline_px, float)[[0, -1]] / factor
    margin = 0.02 * short
    ends_inside = sum(bool(margin < e[0] < ww - 1 - margin and margin < e[1] < hh - 1 - margin)
                      for e in ends)
    return {
        'd_near': abs(level[a1] - level[-a1]), 'd_far': abs(level[a3] - level[-a3]),
        'tex_ratio': abs(math.log((spread[a2] + 1e-3) / (spread[-a2] + 1e-3))),
        'outside': 1.0 - min(inside_frac[a3], inside_frac[-a3]),
        'ends_inside': float(ends_inside),
        'length': float(polyline.arc_length(poly)) / max(hh, ww),
        'raw': float(result.confidence), 'line_model': float('line_search' in result.detector),
        'blob_max': max(side_blob),
        'blob_asym': abs(math.log((side_blob[0] + 0.01) / (side_blob[1] + 0.01))),
        'width': math.log(max(float(result.gap_px), 0.3) / float(min(image.shape[:2]))),
    }


@dataclasses.dataclass(frozen=True)
class EvidenceModel:
    """P(right) = 1 / (1 + exp(-(bias + sum(weights * (x - mean) / scale)))) of seam_evidence."""

    features: tuple[str, ...]
    mean: tuple[float, ...]
    scale: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    fitted_on: str = ''

    def __post_init__(self):
        n = len(self.features)
        sizes = (len(self.mean), len(self.scale), len(self.weights))
        if n < 1 or any(s != n for s in sizes):
            raise ConfidenceMapError(f'evidence model: {n} features but mean, scale, weights '
                                     f'of {sizes} (need the same number, >= 1)')
        known = EVIDENCE_FEATURES + BOUNDARY_FEATURES + NET_FEATURES
        unknown = sorted(set(self.features) - set(known))
        if unknown:
            raise ConfidenceMapError(f'evidence model: unknown features {unknown} (known: '
                                     f'{list(known)})')
        values = (*self.mean, *self.scale, *self.weights, self.bias)
        if not all(math.isfinite(v) for v in values) or min(self.scale) <= 0:
            raise ConfidenceMapError(f'evidence model: mean {list(self.mean)}, scale '
                                     f'{list(self.scale)}, weights {list(self.weights)}, bias '
                                     f'{self.bias} must be finite, scales > 0')

    def probability(self, evidence: dict[str, float]) -> float:
        """P(right) [0..1] of one answer's evidence (a dict with every feature)."""
        x = np.array([evidence[k] for k in self.features], float)
        z = self.bias + float(np.dot(self.weights, (x - self.mean) / np.asarray(self.scale)))
        return float(1.0 / (1.0 + math.exp(-min(max(z, -50.0), 50.0))))

    def to_dict(self) -> dict:
        return {'features': list(self.features),
                'mean': [round(v, 6) for v in self.mean],
                'scale': [round(v, 6) for v in self.scale],
                'weights': [round(v, 6) for v in self.weights],
                'bias': round(self.bias, 6), 'fitted_on': self.fitted_on}


def fit_evidence_model(evidence: list[dict[str, float]], right, fitted_on: str = '',
                       l2: float = 1.0, features: tuple[str, ...] = EVIDENCE_FEATURES
                       ) -> EvidenceModel:
    """Logistic regression of right (bool) on the standardised features, L2 penalty l2 on the
    weights (not the bias), by Newton's method.

    :raises ConfidenceMapError: with fewer than 4 answers or only one outcome
    """
    y = np.asarray(right, float)
    if len(evidence) < 4 or len(evidence) != len(y) or y.min() == y.max():
        raise ConfidenceMapError(f'fit_evidence_model: {len(evidence)} answers, {int(y.sum())} '
                                 'right (need >= 4 answers with both outcomes)')
    x = np.array([[e[k] for k in features] for e in evidence], float)
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    z = np.column_stack([(x - mean) / scale, np.ones(len(x))])
    penalty = np.diag(np.r_[np.full(len(features), float(l2)), 0.0])
    w = np.zeros(z.shape[1])
    for _ in range(100):
        p = 1.0 / (1.0 + np.exp(-np.clip(z @ w, -50, 50)))
        grad = z.T @ (p - y) + penalty @ w
        hess = z.T @ (z * (p * (1 - p))[:, None]) + penalty + 1e-9 * np.eye(len(w))
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    return EvidenceModel(tuple(features), tuple(float(v) for v in mean),
                         tuple(float(v) for v in scale), tuple(float(v) for v in w[:-1]),
                         float(w[-1]), fitted_on)


def load_evidence_model(path: str | pathlib.Path | None = None,
                        key: str = 'evidence') -> EvidenceModel | None:
    """An evidence model of a confidence map file (``evidence:``, or the boundary search's
    ``boundary_evidence:``, the net search's ``net_evidence:``), None when it has none."""
    path, data = _read_map_file(path)
    ev = data.get(key) if isinstance(data, dict) else None
    if ev is None:
        return None
    try:
        return EvidenceModel(tuple(str(v) for v in ev['features']),
                             tuple(float(v) for v in ev['mean']),
                             tuple(float(v) for v in ev['scale']),
                             tuple(float(v) for v in ev['weights']), float(ev['bias']),
                             str(ev.get('fitted_on', '')))
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfidenceMapError(f'{path}: {key} needs features, mean, scale, weights (lists) '
                                 f'and bias ({type(exc).__name__}: {exc})') from None
