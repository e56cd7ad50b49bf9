"""Confidence that means something: a monotone map from a detector's raw confidence to the
probability that its answer is right (pure numpy, no rclpy).

A detector's confidence is evidence, not a probability: on the hard set a raw 0.9 can be right
half the time. ``ConfidenceMap`` is an isotonic (pool-adjacent-violators) fit of "right" (the
line criterion of seam_metrics) against the raw confidence of the found answers, piecewise
linear between the pooled blocks, fitted on the seeded training half of the hard set
(weld_sim.hard_scenes.training_half: even indices) and checked on the other half. The knots
live in config/confidence_map.yaml, written by

  tools/env.sh python bench/perception.py --fit-confidence     # refit after a detector change

which the detector (or any caller) applies with ``load_confidence_map().apply(raw)`` at the end
of a detection. It is fitted on what ``SeamDetector.detect`` returns, so it is stale after a
detector change (refit it); ``fitted_on`` in the file says what it was fitted on.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np
import yaml

from weld_perception.camera_model import config_dir
from weld_perception.errors import PerceptionError

MAP_FILE = 'confidence_map.yaml'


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


def save_confidence_map(cmap: ConfidenceMap, path: str | pathlib.Path, comment: str = '') \
        -> pathlib.Path:
    """Write a map as YAML (what load_confidence_map reads)."""
    path = pathlib.Path(path)
    header = ''.join(f'# {line}\n' for line in comment.splitlines())
    path.write_text(header + yaml.safe_dump(cmap.to_dict(), sort_keys=False))
    return path


def load_confidence_map(path: str | pathlib.Path | None = None) -> ConfidenceMap:
    """Read a confidence map (default: this package's config/confidence_map.yaml)."""
    path = pathlib.Path(path) if path is not None else config_dir() / MAP_FILE
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfidenceMapError(f'cannot read {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ConfidenceMapError(f'{path} is not valid YAML: {exc}') from None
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
