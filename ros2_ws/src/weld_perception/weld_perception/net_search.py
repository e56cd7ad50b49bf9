"""The seam from the learned map (seam_net): the straight ridge of P(joint) it draws (pure).

1. *Map*: ``SeamNet.probability`` on the image (long side seam_net.NET_SIDE).
2. *Proposals*: the ridges of the map (line_search's oriented Hough on -P, one scale).
3. *Verification* along each proposed line, a station per map pixel: across it, the largest P
   within ``_ACROSS`` px and the centroid of P around it. A station is *on* when that largest
   P is at least ``net_min_p``; the seam is the longest run of stations on (breaks up to
   ``bridge_frac`` of the short side), refitted twice (Huber) through the centroids of the run.
4. *Contenders*: the strongest ridge by length x mean P on the run, and every distinct ridge
   with at least _RIVAL of its score; a ridge shorter than the minimum joint is refused.
   ``net_features`` (among them n_rival: the strongest other ridge's score over this one's)
   are what the detector's evidence model weighs to choose among them: only one can be the
   joint, and when two each look like it the detector reports none.
5. *The image's own line*: the map is coarse (a map pixel is several image pixels), so the
   steepest step and the deepest dark line near the ridge are located in the image itself
   (``refine``) and the straighter of the two replaces the map's line; a line with the same
   surface on both sides past both ends (a marker or scratch on one plate) is refused.
6. *Check of another search's answer* (``check``): whether the line the gap or line search
   found lies on a ridge of the map at all, and when another ridge beats that one both in
   length x mean P and in mean P, the map prefers that other line (a plate's outer edge or a
   fillet's upright plate top edge taken for the joint); its seam is returned for the
   detector to weigh.

Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses
import math
import threading

import cv2
import numpy as np

from weld_perception import line_search
from weld_perception.confidence import seam_evidence
from weld_perception.line_search import (clip_to_image, distinct_lines, hough_peaks,
                                         valley_evidence, work_gray)
from weld_perception.seam_net import SeamNet
from weld_perception.seam_profiles import line_maps, longest_run
from weld_perception.seam_result import (JOINT_UNKNOWN, ORIENTATION_CURVED, SeamResult,
                                         classify_orientation, no_seam, order_start_to_end)

NAME = 'seam_detector/net_search'
_ACROSS = 3                 # [map px] half width of the profile across a proposed line
_SIGMA = 1.0                # [map px] scale of the ridge evidence
_EVIDENCE = 0.02            # ridge strength that votes in the Hough transform
_PEAKS = 8                  # Hough peaks verified
_REFINE_SEARCH = 1.5        # [map px] the image's own line is looked for this far across
_TRACK_SEARCH = 2.0         # [work px] how far a still seam is looked for across itself
_RIVAL = 0.6                # a distinct ridge with this share of the best's evidence contends
_SAME_DEG = 4.0             # [deg] a found line within this angle of a ridge ...
_SAME_FRAC = 0.02           # [1] ... and this near it (of the map's long side) lies on it


@dataclasses.dataclass
class Ridge:
    """A verified ridge of the map in map pixels."""

    p0: np.ndarray          # (2,) start of the run
    p1: np.ndarray          # (2,) end of the run
    mean_p: float           # [0..1] mean of the largest P across, over the run's stations
    frac: float             # [1] stations on, in the run
    rms: float              # [map px] RMS distance of the centroids from the line
    width: float            # [map px] median width of P >= 0.5 across

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.p1 - self.p0)))

    @property
    def score(self) -> float:
        return self.length * self.mean_p * self.frac


def _profiles(prob: np.ndarray, p0: np.ndarray, p1: np.ndarray):
    """Per station (one per map px) along p0 -> p1: stations, largest P across, centroid."""
    length = float(np.hypot(*(p1 - p0)))
    d = (p1 - p0) / max(length, 1e-9)
    n = np.array([-d[1], d[0]])
    k = np.arange(0.0, length + 1e-6, 1.0)
    stations = p0 + k[:, None] * d
    offs = np.arange(-_ACROSS, _ACROSS + 0.25, 0.5, dtype=np.float32)   # half-pixel steps
    prof = cv2.remap(prob, *line_maps(stations, n, offs), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    peak = prof.max(axis=1)
    w = np.maximum(prof - 0.5 * peak[:, None], 0.0)
    centroid = (w * offs[None, :]).sum(axis=1) / np.maximum(w.sum(axis=1), 1e-9)
    width = 0.5 * (prof >= 0.5).sum(axis=1).astype(float)
    return stations, peak, stations + centroid[:, None] * n[None, :], width


def verify(prob: np.ndarray, point: np.ndarray, direction: np.ndarray, min_p: float,
           max_break: int) -> Ridge | None:
    """The ridge along the line (point, direction), refitted twice on its own centroids."""
    h, w = prob.shape
    last = None         # what the last refit measured: its Ridge is made once, at the end
    for _ in range(3):
        seg = clip_to_image(point, direction, w, h, 1.0)
        if seg is None:
            break
        stations, peak, centres, width = _profiles(prob, seg[0], seg[1])
        on = peak >= min_p
        run = longest_run(on, max_break)
        if run is None or run[1] - run[0] < 3:
            break
        sel = np.arange(run[0], run[1] + 1)
        good = sel[on[sel]]
        vx, vy, x0, y0 = cv2.fitLine(centres[good].astype(np.float32), cv2.DIST_HUBER, 0,
                                     0.01, 0.01).ravel()
        new_dir = np.array([vx, vy], float)
        if new_dir @ direction < 0:
            new_dir = -new_dir
        origin = np.array([x0, y0], float)
        last = (origin, new_dir, centres[good], peak[sel], on[sel], width[good])
        point, direction = origin, new_dir
    return None if last is None else _ridge_of(*last)


def _ridge_of(origin: np.ndarray, direction: np.ndarray, centres: np.ndarray,
              peak: np.ndarray, on: np.ndarray, width: np.ndarray) -> Ridge:
    """The Ridge of a refit: its line (origin, direction) from the first to the last of the
    centres of the run's stations on, their RMS distance from it and median width; the mean
    of the largest P across and the fraction on over all the run's stations."""
    t = (centres - origin) @ direction
    resid = (centres - origin) @ np.array([-direction[1], direction[0]])
    return Ridge(p0=origin + t.min() * direction, p1=origin + t.max() * direction,
                 mean_p=float(peak.mean()), frac=float(on.mean()),
                 rms=float(np.sqrt(np.mean(resid ** 2))), width=float(np.median(width)))


def ridges(prob: np.ndarray, min_p: float, bridge_frac: float) -> list[Ridge]:
    """Verified, distinct ridges of the map, most evidence first."""
    h, w = prob.shape
    evidence = valley_evidence(-prob, _SIGMA)
    max_break = max(1, int(bridge_frac * min(h, w)))
    found = []
    for theta, rho in hough_peaks(evidence, _EVIDENCE, _PEAKS):
        normal = np.array([math.cos(theta), math.sin(theta)])
        ridge = verify(prob, rho * normal, np.array([-normal[1], normal[0]]), min_p, max_break)
        if ridge is not None:
            found.append(ridge)
    return distinct_lines(found)


def refine(logi: np.ndarray, p0: np.ndarray, p1: np.ndarray, search: float
           ) -> tuple[np.ndarray, np.ndarray, float, str] | None:
    """The line the image itself shows within ``search`` [px] of p0 -> p1 (the map's line,
    in the pixels of logi, line_search.log_image of the work image): per station (every 2
    px), across the line, the position of the steepest step of the log grey level and of the
    deepest dark line; a Huber line through each; the one whose positions scatter least
    about their line. None when neither is straight to a pixel (then the map's line stands).

    :return: (start, end) on the refined line, the RMS scatter [px] and 'step' or 'line'
    """
    length = float(np.hypot(*(p1 - p0)))
    d = (p1 - p0) / max(length, 1e-9)
    n = np.array([-d[1], d[0]])
    k = np.arange(0.0, length + 1e-6, 2.0)
    stations = p0 + k[:, None] * d
    offs = np.arange(-search - 2.0, search + 2.0 + 1e-6, 0.25, dtype=np.float32)
    along = np.arange(-2, 3, dtype=np.float32)
    prof = cv2.remap(logi, *line_maps(stations, n, offs, d, along), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REFLECT)
    prof = prof.reshape(len(along), len(stations), len(offs)).mean(axis=0)
    prof = cv2.GaussianBlur(prof, (0, 0), sigmaX=4.0, sigmaY=0.01)   # 1 px across
    d1 = np.gradient(prof, axis=1)
    d2 = np.gradient(d1, axis=1)
    inside = np.abs(offs) <= search
    best = None
    for kind, score in (('step', np.abs(d1)), ('line', d2)):
        at = np.argmax(np.where(inside[None, :], score, -np.inf), axis=1)
        strength = score[np.arange(len(stations)), at]
        keep = strength > 0.5 * np.median(strength)
        if keep.sum() < 8:
            continue
        pts = (stations + offs[at][:, None] * n)[keep].astype(np.float32)
        vx, vy, x0, y0 = cv2.fitLine(pts, cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        dd, origin = np.array([vx, vy], float), np.array([x0, y0], float)
        resid = (pts - origin) @ np.array([-dd[1], dd[0]])
        rms = float(np.sqrt(np.mean(np.minimum(resid ** 2, 4.0))))
        if best is None or rms < best[2]:
            ends = origin + ((np.array([p0, p1]) - origin) @ dd)[:, None] * dd
            best = (ends[0], ends[1], rms, kind)
    if best is None or best[2] > 1.0:
        return None
    return best


def net_features(ridge: Ridge, runner_up: Ridge | None, map_shape: tuple[int, int]
                 ) -> dict[str, float]:
    """What the evidence model weighs of a ridge: n_mean_p, n_frac [1], n_length [1 of the
    map's long side], n_rms [map px], n_rival [1] the strongest other distinct ridge's score
    over this one's (0 without one; above 1 when that one is stronger). seam_of adds
    n_refined [0/1]: whether the image's own step or line replaced the map's line
    (``refine``)."""
    return {'n_mean_p': ridge.mean_p, 'n_frac': ridge.frac,
            'n_length': ridge.length / float(max(map_shape)), 'n_rms': ridge.rms,
            'n_rival': runner_up.score / ridge.score if runner_up is not None else 0.0}


@dataclasses.dataclass
class NetMap:
    """The network's map of one image and its verified ridges (``net_map``): what the net
    search and the check of another search's answer both read."""

    prob: np.ndarray        # (H, W) P(joint) per map px (SeamNet.probability)
    factor: float           # image px per map px
    ridges: list[Ridge]     # ``ridges`` of prob, most evidence first


def net_map(image: np.ndarray, net: SeamNet, cfg) -> NetMap:
    """The network run once on an image (mono8 or bgr8), and the ridges of its map."""
    return _with_ridges(*net.probability(image), cfg)


def _with_ridges(prob: np.ndarray, factor: float, cfg) -> NetMap:
    return NetMap(prob, factor, ridges(prob, cfg.net_min_p, cfg.bridge_frac))


class MapOnThread:
    """``net_map`` of an image with the network's forward pass begun on a thread of its own,
    so that it (cv2.dnn lets go of the GIL) runs on a second core beside the gap and line
    searches instead of after them; ``result`` waits for it and finds the map's ridges (numpy
    and Python: on the caller's thread, not contending for the GIL). The same map, bit for
    bit; the wall clock of a full search is shorter where a second core is free, its CPU time
    somewhat longer (the two threads slow each other down)."""

    def __init__(self, image: np.ndarray, net: SeamNet, cfg):
        self._cfg = cfg
        self._out: dict[str, object] = {}
        self._thread = threading.Thread(target=self._run, args=(image, net),
                                        name='seam_net_forward', daemon=True)
        self._thread.start()

    def _run(self, image: np.ndarray, net: SeamNet) -> None:
        try:
            self._out['prob'] = net.probability(image)
        except BaseException as exc:    # raised again in the caller's thread (result)
            self._out['error'] = exc

    def result(self) -> NetMap:
        """The map (the forward pass's exception, raised here, when it failed)."""
        self._thread.join()
        if 'error' in self._out:
            raise self._out['error']
        return _with_ridges(*self._out['prob'], self._cfg)


def find_seams(image: np.ndarray, the_map: NetMap, cfg
               ) -> tuple[list[tuple[SeamResult, dict[str, float]]], str]:
    """The seams the map of one image (mono8 or bgr8) may mark, in the image's pixels, each
    with its net_features, and why there is none when the list is empty: the strongest
    ridge and every distinct ridge with at least _RIVAL of its score (length x mean P), each
    at least the minimum joint long and not drawn on one plate (``seam_of``). Which of
    several is the joint is for the evidence model to weigh (n_rival)."""
    prob, factor, cands = the_map.prob, the_map.factor, the_map.ridges
    if not cands:
        return [], f'the seam network marks no straight line (P >= {cfg.net_min_p})'
    min_len = _min_joint(prob, cfg)
    if cands[0].length < min_len:
        return [], (f'the seam network\'s longest straight line is '
                    f'{cands[0].length * factor:.0f} px, shorter than the minimum joint '
                    f'({min_len * factor:.0f} px)')
    found, reason, line = [], '', _ImageLine(image, cfg)
    for ridge in cands:
        if ridge.score < _RIVAL * cands[0].score or ridge.length < min_len:
            continue
        strongest_other = next((c for c in cands if c is not ridge), None)
        seam, features = seam_of(line, ridge, strongest_other, prob.shape, factor)
        if seam.found:
            found.append((seam, features))
        else:
            reason = reason or seam.reason
    return found, reason


def _min_joint(prob: np.ndarray, cfg) -> float:
    """[map px] the shortest joint (min_length_frac of the map's short side)."""
    return cfg.min_length_frac * min(prob.shape)


class _ImageLine:
    """The image as the line search sees it (line_search.LineSearch on its grey work image
    of ``line_work_size``), for the lines of several ridges."""

    def __init__(self, image: np.ndarray, cfg):
        gray, self.work = work_gray(image, cfg.line_work_size)
        self.search = line_search.LineSearch(gray, cfg)


def seam_of(line: _ImageLine, ridge: Ridge, runner_up: Ridge | None,
            map_shape: tuple[int, int], factor: float, ends_may_lie_on_plate=True
            ) -> tuple[SeamResult, dict[str, float]]:
    """The seam a ridge of the map (``factor`` image px per map px) marks, on the image's own
    step or line (``refine``), and its net_features; no seam when that line has the same
    surface on both sides past both ends (past either end unless ends_may_lie_on_plate: a
    ridge often stops short of the joint's end where glare hides it, but a line to replace
    another search's must not)."""
    work = line.work
    # the map's pixel centres: full = (map + 0.5) x factor - 0.5
    ends = (np.array([ridge.p0, ridge.p1]) + 0.5) * factor - 0.5
    # the map is coarse (a map pixel is several image pixels): the line the image shows there
    fine = refine(line.search.logi, (ends[0] + 0.5) / work - 0.5, (ends[1] + 0.5) / work - 0.5,
                  max(2.0, _REFINE_SEARCH * factor / work))
    if fine is not None:
        ends = (np.array(fine[:2]) + 0.5) * work - 0.5
    w_ends = (ends + 0.5) / work - 0.5
    on_plate = line.search.ends_on_plate(line_search.line_candidate(w_ends[0], w_ends[1],
                                                                    sigma=1.0))
    if on_plate == 2:
        return no_seam('the seam network marks a line with the same surface on both sides '
                       'past both ends: a marker or scratch line on one plate, not a joint',
                       NAME), {}
    if on_plate and not ends_may_lie_on_plate:
        return no_seam('the seam network marks a line with the same surface on both sides '
                       'past one end: a marker line, or a joint that ends where one plate '
                       'does', NAME), {}
    poly = order_start_to_end(ends)
    length = float(np.hypot(*(poly[1] - poly[0])))
    features = net_features(ridge, runner_up, map_shape)
    features['n_refined'] = 0.0 if fine is None else 1.0
    result = SeamResult(
        found=True, polyline_px=poly, gap_px=0.0, orientation=classify_orientation(poly),
        joint_type=JOINT_UNKNOWN, confidence=float(ridge.mean_p * ridge.frac),
        edges_px=(poly, poly), detector=NAME,
        reason=f'the seam network marks a straight line over {length:.0f} px (mean P '
               f'{ridge.mean_p:.2f}); joint type not determined')
    return result, features


def own_ridge(cands: list[Ridge], answer: SeamResult, factor: float,
              map_shape: tuple[int, int]) -> Ridge | None:
    """The ridge a found answer (image px; ``factor`` image px per map px) lies on: within
    _SAME_DEG, its middle within _SAME_FRAC of the map's long side; None when it lies on none
    (the map does not mark it)."""
    a = (np.asarray(answer.polyline_px, float)[[0, -1]] + 0.5) / factor - 0.5
    da = (a[1] - a[0]) / max(float(np.hypot(*(a[1] - a[0]))), 1e-9)
    mid = a.mean(axis=0)
    for c in cands:
        dc = (c.p1 - c.p0) / max(c.length, 1e-9)
        if abs(da @ dc) >= math.cos(math.radians(_SAME_DEG)) and \
                abs((mid - c.p0) @ np.array([-dc[1], dc[0]])) <= _SAME_FRAC * max(map_shape):
            return c
    return None


def preferred_ridge(cands: list[Ridge], own: Ridge) -> Ridge | None:
    """The ridge the map prefers to own (a found answer's): the strongest that beats it both
    in score (length x mean P) and in mean P; None when none does."""
    return next((c for c in cands if c.score > own.score and c.mean_p > own.mean_p), None)


@dataclasses.dataclass
class Check:
    """The network's view of another search's answer (``check``)."""

    seen: bool              # the answer lies on a ridge of the map (a curved one: always)
    # the line the map prefers to it, with its evidence (as ``candidates``; not found when
    # that line ends inside a plate); None when it prefers none
    preferred: tuple[SeamResult, dict[str, float]] | None = None


def check(image: np.ndarray, the_map: NetMap, answer: SeamResult, cfg) -> Check:
    """The network's view of another search's answer in the same image: whether its map
    marks a ridge along it (a curved answer counts as seen: the map's ridges are straight),
    and the line it prefers to it (``preferred_ridge``; none when that one is shorter than
    the minimum joint: it is no joint), whose seam may not run into a plate past either end
    (the answer's ridge is its runner-up)."""
    prob, factor, cands = the_map.prob, the_map.factor, the_map.ridges
    own = own_ridge(cands, answer, factor, prob.shape)
    if own is None:
        return Check(seen=answer.orientation == ORIENTATION_CURVED)
    ridge = preferred_ridge(cands, own)
    if ridge is None or ridge.length < _min_joint(prob, cfg):
        return Check(seen=True)
    return Check(seen=True, preferred=_with_evidence(image, *seam_of(
        _ImageLine(image, cfg), ridge, own, prob.shape, factor, ends_may_lie_on_plate=False)))


def candidates(image: np.ndarray, the_map: NetMap, cfg
               ) -> tuple[list[tuple[SeamResult, dict[str, float]]], str]:
    """find_seams' seams, each with its evidence: confidence.seam_evidence and net_features,
    what the detector's net model weighs (and is fitted on); and why there is none."""
    found, reason = find_seams(image, the_map, cfg)
    return [_with_evidence(image, seam, features) for seam, features in found], reason


def _with_evidence(image: np.ndarray, found: SeamResult, features: dict[str, float]
                   ) -> tuple[SeamResult, dict[str, float]]:
    if not found.found:
        return found, {}
    evidence = seam_evidence(image, found)
    evidence.update(features)
    return found, evidence


def track_seam(image: np.ndarray, prior: SeamResult, cfg) -> SeamResult:
    """Re-measure a seam the net search found, along itself only (a still scene; no network
    run): the image's own line within _TRACK_SEARCH [work px] of the prior (``refine``), its
    extent kept. Not found when the image shows no straight line there (the caller searches
    again)."""
    gray, work = work_gray(image, cfg.line_work_size)
    p0, p1 = ((np.asarray(p, float) + 0.5) / work - 0.5 for p in prior.polyline_px[[0, -1]])
    fine = refine(line_search.log_image(gray), p0, p1, _TRACK_SEARCH)
    if fine is None:
        return no_seam('seam no longer seen along itself (no straight step or line within '
                       f'{_TRACK_SEARCH} px of it)', NAME)
    ends = (np.array(fine[:2]) + 0.5) * work - 0.5
    return dataclasses.replace(prior, polyline_px=order_start_to_end(ends),
                               orientation=classify_orientation(ends), edges_px=(ends, ends))
