"""Find the weld seam (the joint line between two plates) in one camera image.

Pure module (OpenCV and numpy, no rclpy); the node, the CLI and the benchmark call it.
``SeamDetector`` returns a ``SeamResult`` (seam_result); it never raises on a bad scene:
``found`` is False and ``reason`` says why. Its stages live in their own modules:

- ``gap_search``: the coarse search for a dark gap between plates of like brightness (a clean,
  lit scene: the rendered scenes and bags), and ``seam_profiles``: its sub-pixel refinement at
  full resolution only across the seam (profiles perpendicular to the joint; the two plate
  edges located by a parabola through the gradient; the centreline their midpoint). Tried
  first: where it confirms a joint, its answer is the most accurate.
- ``line_search``: the general model for photographs (dim, uneven or over-exposed light, rust,
  touching plates, fillet joints seen in perspective, clutter): multi-scale valley evidence on
  the log image, a Hough transform over oriented evidence, and verification by profiles along
  each candidate line. Used when the gap search confirms nothing.
- ``net_search``: the learned map (``seam_net``: a small network, trained on rendered scenes,
  run by cv2.dnn) of where the joint passes, and its straight ridge, checked against the image
  (``net_search.refine``: the image's own step or line there) and against a line drawn on one
  plate; reported when its P(right) under its own evidence model is at least
  ``min_net_evidence`` and no other of its lines is a rival (``net_rival_evidence``: which of
  two likely lines is the joint is not known). Used when neither search above gives a seam the
  evidence model accepts: touching plates, fillet corners, gaps blurred below a pixel. The
  same map (the network runs once a search) checks the answer of the searches above
  (``net_check``): a straight line it marks no ridge along is not taken; where it marks
  another line longer and more strongly (the gap or line search took a plate's outer edge
  against the table or a fillet's upright plate top edge for the joint), that line is
  reported instead when its P(right) is at least ``min_net_evidence``, and no seam when it is
  not.
- ``boundary_search``: touching plates and fillet corners, where the joint is no dark line but
  a straight sharp step of brightness between two surfaces. Used when none of the searches
  above gives a seam; of its candidates the one with the highest P(right)
  under its own evidence model (the table's holes beside it, the likeness of the sides, where
  its ends lie, the step's size and straightness) is reported, when that is at least
  ``min_boundary_evidence`` and no other reaches it (a plate's outer edge against the table
  is a boundary too).
- ``SeamDetector.track``: for a still scene, re-measures a known seam along itself only (no
  search), falling back to ``detect`` when the seam is no longer confirmed.

The paper's pipeline, the baseline, is ``paper_pipeline.PaperPipeline``.
Pixel coordinates: ``u`` right, ``v`` down, origin at the centre of the top-left pixel [px].
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
from weld_geometry import polyline

from weld_perception import boundary_search, gap_search, line_search, net_search
from weld_perception.confidence import (BOUNDARY_KEY, NET_KEY, EvidenceModel,
                                        load_evidence_model, seam_evidence)
from weld_perception.seam_net import SeamNet, load_seam_net
from weld_perception.seam_profiles import (ProfileMeasure, extend_joint, fit_line, joint_type_of,
                                           longest_run, reject_outliers, stations_along)
from weld_perception.seam_result import (JOINT_UNKNOWN, SeamResult, classify_orientation,
                                         no_seam, order_start_to_end, rescaled)

# a second candidate is a rival of the first only with at least this share of its P(right)
# too (a line at 0.41 beside a clear joint at 0.95 is none)
_RIVAL_SHARE = 0.5


@dataclasses.dataclass(frozen=True)
class DetectorConfig:
    """Parameters of ``SeamDetector`` (lengths in full-resolution pixels unless named)."""

    polarity: str = 'dark'            # 'dark': the gap is darker than the plates; 'bright'
    coarse_size: int = 640            # [px] the coarse image's long side is at most this
    max_gap_px: float = 20.0          # [px] widest gap expected
    min_length_frac: float = 0.25     # [1] shortest joint, as a fraction of the image's short side
    min_contrast: float = 0.25        # [1] gap darker than the plates by at least this fraction
    coarse_contrast: float = 0.3      # [1] line-strength threshold in the coarse search
    station_step_px: float = 8.0      # [px] spacing of the full-resolution profiles
    bridge_frac: float = 0.12         # [1] longest bridged stretch (tack welds), of short side
    straight_tol_px: float = 1.2      # [px] a seam whose stations stay this close is straight
    min_valid_frac: float = 0.5       # [1] stations that must show the gap along the joint
    max_candidates: int = 3           # [1] candidate joints checked at full resolution
    seed_length_frac: float = 0.4     # [1] shortest coarse candidate, of the minimum length
    track_search_px: float = 4.0      # [px] search window across a known seam when tracking
    min_track_frac: float = 0.6       # [1] profiles that must still show the gap to track
    work_max_side: int = 1600         # [px] larger images are halved until they fit
    # the general line search (line_search), when the gap search confirms no joint
    line_search: bool = True          # try it at all
    line_work_size: int = 640         # [px] long side of the image it works on
    line_sigmas: tuple[float, ...] = (1.0, 2.5)   # [work px] scales of the valley evidence
    line_evidence: float = 0.02       # [log] valley strength that votes in the Hough transform
    line_min_depth: float = 0.15      # [log] dip below the darker side (0.15 = 14 % darker)
    line_max_side_ratio: float = 2.2  # [1] brighter side at most this times the darker
    line_min_confirm: float = 0.6     # [1] profiles along the joint that must confirm it
    line_min_flank_ratio: float = 0.25  # [1] a profile's gentler flank at least this steep
    line_min_flank_median: float = 0.45  # [1] the same, median along the joint
    # what a found seam must show to be reported (confidence.EvidenceModel, fitted on scenes
    # of seed 1013, not the hard set): its P(right) becomes the confidence
    evidence_model: bool = True       # apply the model of config/confidence_map.yaml at all
    min_evidence: float = 0.2         # [0..1] a seam with a lower P(right) is not reported
    # the boundary search (boundary_search: touching plates, fillet corners), when neither the
    # gap nor the line search gives a seam the evidence model accepts
    boundary_search: bool = True      # try it at all (needs the evidence model's boundary part)
    boundary_min_step: float = 0.06   # [log] step of the grey level across it (0.06 = 6 %)
    min_boundary_evidence: float = 0.5  # [0..1] a boundary with a lower P(right) is not reported,
    # nor one when a second distinct boundary reaches it too (which is the joint is not known)
    # the learned map (seam_net, net_search), when the gap and line searches give no seam the
    # evidence model accepts; before the boundary search
    net_search: bool = True           # try it at all (needs config/seam_net.onnx)
    net_check: bool = True            # the network checks the gap and line searches' answer
    # (net_search.check): a line it prefers replaces it, or no seam when that line is weak
    net_thread: bool = True           # the network runs on a second thread beside the gap and
    # line searches when net_check needs its map anyway (net_search.MapOnThread: the same map)
    net_min_p: float = 0.5            # [0..1] a map pixel with this P(joint) is on the seam
    min_net_evidence: float = 0.6     # [0..1] a ridge with a lower P(right) is not reported
    net_rival_evidence: float = 0.4   # [0..1] nor any, when a second distinct ridge's P(right)
    # is at least this (and half the first's): two lines each look like the joint (a fillet's
    # corner and its upright plate's top edge), which one is, is not known


class SeamDetector:
    """The improved seam detector: coarse search, full-resolution sub-pixel refinement."""

    name = 'seam_detector'

    def __init__(self, config: DetectorConfig | None = None,
                 evidence: EvidenceModel | None = None,
                 boundary_evidence: EvidenceModel | None = None,
                 net: SeamNet | None = None, net_evidence: EvidenceModel | None = None):
        """:param evidence: the model of P(right); default: config/confidence_map.yaml's
            (none when ``config.evidence_model`` is False: the raw confidence is reported)
        :param boundary_evidence: the model of P(right) of a boundary (boundary_search);
            default: the file's ``boundary_evidence``. Without one (or with
            ``config.boundary_search`` or ``config.evidence_model`` False) no boundary search:
            a boundary is reported only with evidence that it is a joint.
        :param net: the seam network (seam_net); default: config/seam_net.onnx
        :param net_evidence: the model of P(right) of its ridge (net_search); default: the
            file's ``net_evidence``. Without one (or with ``config.net_search`` or
            ``config.evidence_model`` False) no net search.
        :raises confidence.ConfidenceMapError: when that file cannot be read
        :raises seam_net.SeamNetError: when the network's cannot
        """
        self.config = config or DetectorConfig()
        if evidence is None and self.config.evidence_model:
            evidence = load_evidence_model()
        self.evidence = evidence if self.config.evidence_model else None
        use_boundary = self.config.evidence_model and self.config.boundary_search
        if boundary_evidence is None and use_boundary:
            boundary_evidence = load_evidence_model(key=BOUNDARY_KEY)
        self.boundary_evidence = boundary_evidence if use_boundary else None
        use_net = self.config.evidence_model and self.config.net_search
        if net_evidence is None and use_net:
            net_evidence = load_evidence_model(key=NET_KEY)
        self.net_evidence = net_evidence if use_net else None
        if net is None and self.net_evidence is not None:
            net = load_seam_net()
        self.net = net if self.net_evidence is not None else None

    def detect(self, image: np.ndarray) -> SeamResult:
        """Find the seam in one image (mono8 (H, W) or bgr8 (H, W, 3), any size).

        Images larger than ``work_max_side`` (a phone photo) are first reduced by 2 x 2 area
        halvings, so that pixel parameters keep their meaning; the result is in the input
        image's pixels.
        """
        image = np.asarray(image)
        if image.size == 0 or image.ndim not in (2, 3):
            return no_seam(f'not an image: shape {image.shape}', self.name)
        if image.dtype != np.uint8:
            return no_seam(f'expected 8-bit pixels, got {image.dtype}', self.name)
        h, w = image.shape[:2]
        if min(h, w) < 32:
            return no_seam(f'image {w}x{h} is too small (at least 32 px a side)', self.name)
        work, factor = work_image(image, self.config.work_max_side)
        return rescaled(self._search(work), factor)

    def _search(self, image: np.ndarray) -> SeamResult:
        """The gap and line searches, verified and checked by the network; then the net
        search; the boundary search when they all give nothing. With net_check every search
        runs the network, so with net_thread it starts first, on a thread of its own."""
        pending = None
        if self.net is not None and self.config.net_check and self.config.net_thread:
            pending = net_search.MapOnThread(image, self.net, self.config)
        result = self._verified(image, self._detect_native(image))
        the_map = None if pending is None else pending.result()
        if result.found:
            if not self.config.net_check or self.net is None:
                return result
            if the_map is None:
                the_map = net_search.net_map(image, self.net, self.config)
            checked = net_search.check(image, the_map, result, self.config)
            if checked.seen:
                return self._checked(result, checked)
            # a straight line only one search sees is not taken for the joint (on the hard
            # set none such was right); the net and boundary searches may still find it
            result = no_seam(f'{_doubted(result)} marks no straight ridge along it (P >= '
                             f'net_min_p {self.config.net_min_p}): a line only one search '
                             'sees is not taken for the joint', self.name)
        if self.net is not None:
            learned = self._learned(image, the_map)
            if learned.found:
                return learned
            result = no_seam(f'{result.reason}; net search: {learned.reason}', self.name)
        if self.boundary_evidence is None:
            return result
        boundary = self._boundary(image)
        if boundary.found:
            return boundary
        return no_seam(f'{result.reason}; boundary search: {boundary.reason}', self.name)

    def net_candidates(self, image: np.ndarray, net: SeamNet | None = None
                       ) -> list[tuple[SeamResult, dict]] | None:
        """The lines the net search's evidence model weighs in an image of at most
        ``work_max_side`` px, each with its evidence (what that model is fitted on): the line
        the network prefers to the gap or line search's (net_search.check), or, where those
        give no seam or one the network marks no ridge along, the net search's contending
        lines. None where the model weighs none (the network agrees with the classical line,
        or the line it prefers runs into a plate past one end).

        :param net: the seam network; default: this detector's
        """
        net = net or self.net
        result = self._verified(image, self._detect_native(image))
        the_map = net_search.net_map(image, net, self.config)
        if result.found:
            checked = net_search.check(image, the_map, result, self.config)
            if checked.seen:
                preferred = checked.preferred
                return [preferred] if preferred is not None and preferred[0].found else None
        return net_search.candidates(image, the_map, self.config)[0]

    def _learned(self, image: np.ndarray, the_map: net_search.NetMap | None = None
                 ) -> SeamResult:
        """Of the seam network's lines, the one with the highest P(right), when that is at
        least min_net_evidence and no other of them is its rival (P(right) at least
        net_rival_evidence and half its own); the_map: the network's map of the image when the
        search has it already (the network runs once a search)."""
        if the_map is None:
            the_map = net_search.net_map(image, self.net, self.config)
        found, reason = net_search.candidates(image, the_map, self.config)
        return self._most_likely(found, self.net_evidence, 'min_net_evidence',
                                 'net_rival_evidence', 'lines of the seam network', reason)

    def _checked(self, result: SeamResult, checked: net_search.Check) -> SeamResult:
        """The gap or line search's answer, weighed against the line the seam network
        prefers to it (net_search.check; a plate's outer edge or a fillet's upright plate
        top edge is often the darkest, longest line in view): that line when its P(right) is
        at least min_net_evidence, else no seam (which one is the joint is not known); no
        seam too when that line runs into a plate past one end (a marker line, or a joint
        that ends where one plate does). The answer when the network prefers no line."""
        if checked.preferred is None:
            return result
        found, evidence = checked.preferred
        doubt = f'{_doubted(result)} marks another line longer and more strongly'
        if not found.found:
            return no_seam(f'{doubt}, and that one runs into a plate past one end (a joint '
                           'that ends where one plate does, or a marker line): which one is '
                           'the joint is not known', self.name)
        p = self.net_evidence.probability(evidence)
        if p < self.config.min_net_evidence:
            return no_seam(f'{doubt}, whose evidence is weak too: P(right) {p:.2f} < '
                           f'min_net_evidence {self.config.min_net_evidence}; which one is '
                           'the joint is not known', self.name)
        return dataclasses.replace(found, confidence=p,
                                   reason=f'{found.reason}; preferred to the line '
                                          f'{result.detector} found (P(right) '
                                          f'{result.confidence:.2f})')

    def boundary_candidates(self, image: np.ndarray) -> list[tuple[SeamResult, dict]]:
        """The boundary search's candidates in an image of at most ``work_max_side`` px, each
        with its evidence (confidence.seam_evidence and boundary_search.boundary_features):
        what the boundary model weighs (and is fitted on)."""
        return self._boundary_candidates(image)[0]

    def _boundary_candidates(self, image: np.ndarray
                             ) -> tuple[list[tuple[SeamResult, dict]], str]:
        found, reason = boundary_search.find_boundaries(image, self.config)
        out = []
        for cand in found:
            evidence = seam_evidence(image, cand.result)
            evidence.update(cand.features)
            out.append((cand.result, evidence))
        return out, reason

    def _boundary(self, image: np.ndarray) -> SeamResult:
        """The boundary with the highest P(right), when that is at least
        min_boundary_evidence and no other distinct boundary's is."""
        found, reason = self._boundary_candidates(image)
        return self._most_likely(found, self.boundary_evidence, 'min_boundary_evidence',
                                 'min_boundary_evidence', 'straight boundaries between surfaces',
                                 reason)

    def _most_likely(self, found: list[tuple[SeamResult, dict]], model: EvidenceModel,
                     least: str, rival: str, what: str, reason: str) -> SeamResult:
        """Of a search's candidates (each with its evidence), the one with the highest P(right)
        under model, when that is at least the config's ``least`` and no other's reaches its
        ``rival`` and half the first's (names of DetectorConfig fields): only one can be the
        joint (a fillet's corner and its upright plate's top edge look alike, as do a joint and
        a plate's outer edge), which one is not known, and a wrong one is welded bare plate."""
        if not found:
            return no_seam(reason, self.name)
        threshold, rival_p = getattr(self.config, least), getattr(self.config, rival)
        scored = sorted(((model.probability(ev), r) for r, ev in found), key=lambda s: -s[0])
        p, best = scored[0]
        if p < threshold:
            return no_seam(f'{what}: {len(found)} found, but the evidence that one is a '
                           f'joint is weak: best P(right) {p:.2f} < {least} {threshold} (a '
                           'plate edge against the table or a shading boundary looks so)',
                           self.name)
        if len(scored) > 1 and scored[1][0] >= max(rival_p, _RIVAL_SHARE * p):
            return no_seam(f'two distinct {what} each look like a joint (P(right) {p:.2f}, '
                           f'and {scored[1][0]:.2f}: at least {rival} {rival_p} and half the '
                           'first\'s): which one is the joint is not known', self.name)
        return dataclasses.replace(best, confidence=p)

    def _verified(self, image: np.ndarray, result: SeamResult) -> SeamResult:
        """The found seam with confidence = the evidence model's P(right), or no seam when
        that is below ``min_evidence`` (a plate's outer edge against the table, a line on one
        plate: an arc struck there would weld bare plate)."""
        if not result.found or self.evidence is None:
            return result
        p = self.evidence.probability(seam_evidence(image, result))
        if p < self.config.min_evidence:
            return no_seam(f'a dark line was found ({result.detector}, raw confidence '
                           f'{result.confidence:.2f}) but the evidence that it is a joint is '
                           f'weak: P(right) {p:.2f} < min_evidence {self.config.min_evidence}'
                           ' (a plate edge against the table or a line on one plate looks so)',
                           self.name)
        return dataclasses.replace(result, confidence=p)

    def _detect_native(self, image: np.ndarray) -> SeamResult:
        """The gap search and its refinement; the general line search when it finds nothing."""
        result = self._gap_search(image)
        if result.found or not self.config.line_search:
            return result
        general = line_search.find_seam(image, self.config)
        if general.found:
            return general
        return no_seam(f'{result.reason}; line search: {general.reason}', self.name)

    def _gap_search(self, image: np.ndarray) -> SeamResult:
        cfg = self.config
        h, w = image.shape[:2]
        small, scale = gap_search.coarse_gray(image, cfg.coarse_size)
        if float(small.std()) < 2.0:
            return no_seam(f'image is uniform (grey level std {small.std():.1f}): no plates or '
                           'no light', self.name)
        short_side = float(min(h, w))
        min_len = cfg.min_length_frac * short_side
        segments = gap_search.segments(cfg, small, scale)
        if not segments:
            return no_seam('no dark line-like structure in the image', self.name)
        chains = gap_search.chains(segments, cfg.bridge_frac * short_side / scale)
        # Screen the candidates cheaply at full resolution (every other station), then refine
        # the most convincing one; the next only if it fails.
        screened, reasons = [], []
        for chain in chains[:cfg.max_candidates]:
            chain_len = sum(s.extent for s in chain) * scale
            # The coarse chain is only a seed (tack welds and glare break it); the joint's
            # length is checked after it has been followed at full resolution.
            if chain_len < cfg.seed_length_frac * min_len:
                reasons.append(f'longest line-like structure is {chain_len:.0f} px, too short '
                               f'to seed a joint of at least {min_len:.0f} px')
                continue
            coarse = gap_search.chain_centreline(chain, step=max(2.0, cfg.station_step_px / scale))
            coarse_full = (coarse + 0.5) * scale - 0.5
            score = self._screen(image, coarse_full, scale)
            if score > 0:
                screened.append((score, coarse_full))
            else:
                reasons.append('candidate not confirmed at full resolution: no profile shows '
                               'two plate edges with a gap between')
        screened.sort(key=lambda c: -c[0])
        best = None
        for _, coarse_full in screened[:2]:
            result = self._refine(image, coarse_full, scale, min_len, short_side)
            if not result.found:
                reasons.insert(0, result.reason)
            elif best is None or result.length_px * result.confidence > \
                    best.length_px * best.confidence:
                best = result
        if best is not None:
            return best
        return no_seam(reasons[0] if reasons else 'no candidate joint', self.name)

    def _screen(self, image: np.ndarray, coarse: np.ndarray, scale: int) -> float:
        """Quick score of a candidate: valid profile length x mean contrast [px]."""
        step = 2.0 * self.config.station_step_px
        stations, normals = stations_along(coarse, step)
        if len(stations) < 3:
            return 0.0
        measure = ProfileMeasure(image, self.config, search=2.0 * scale + 2)
        _, _, contrast, valid, _ = measure(stations, normals)
        if valid.sum() < 3:
            return 0.0
        return float(valid.sum() * step * np.mean(contrast[valid]) * valid.mean())

    def _refine(self, image: np.ndarray, coarse: np.ndarray, scale: int, min_len: float,
                short_side: float) -> SeamResult:
        cfg = self.config
        step = cfg.station_step_px
        stations, normals = stations_along(coarse, step)
        if len(stations) < 3:
            return no_seam('candidate too short to measure', self.name)
        measure = ProfileMeasure(image, cfg, search=2.0 * scale + 2)
        centres, gap, contrast, valid, sides = measure(stations, normals)
        n_valid = int(valid.sum())
        if n_valid < 3:
            return no_seam(f'candidate not confirmed at full resolution: {n_valid} of '
                           f'{len(stations)} profiles show two plate edges with a gap between',
                           self.name)
        max_break = int(cfg.bridge_frac * short_side / step)
        lo, hi = longest_run(valid, max_break=max_break)
        sel = np.arange(lo, hi + 1)
        frac = float(valid[sel].mean())
        if frac < cfg.min_valid_frac:
            return no_seam(f'gap seen at only {frac:.0%} of the stations along the candidate',
                           self.name)
        keep = sel[valid[sel]]
        # The joint keeps its width and has plate on both sides all along: stations that
        # differ from the run's median (a plate edge running on past the joint with the table
        # beside it, a shadow) are not the joint.
        w_med = float(np.median(gap[keep]))
        s_med = np.median(sides[keep], axis=0)
        same = (np.abs(gap[keep] - w_med) <= max(2.0, 0.4 * w_med)) & \
            np.all(sides[keep] >= 0.6 * s_med[None, :], axis=1)
        if same.sum() >= 3:
            keep = keep[same]
        pts, gaps, cons = centres[keep], gap[keep], contrast[keep]
        # Orient each side level along the candidate's own station order.
        side_levels = sides[keep]
        # Follow the joint past the coarse candidate's ends (parts the coarse search missed,
        # or a curve), then locate each end to a pixel.
        n_checked = len(sel)
        for forward in (False, True):
            ref = side_levels[-8:] if forward else side_levels[:8]
            ref_gap = float(np.median(gaps[-8:] if forward else gaps[:8]))
            sides_ref = np.median(ref, axis=0) if forward else np.median(ref, axis=0)[::-1]
            ext = extend_joint(measure, pts if forward else pts[::-1], step, max_break,
                               image.shape, sides_ref, ref_gap)
            e_pts, e_gap, e_con, checked = ext
            n_checked += checked
            if len(e_pts):
                if forward:
                    pts = np.vstack([pts, e_pts])
                    gaps, cons = np.concatenate([gaps, e_gap]), np.concatenate([cons, e_con])
                else:
                    pts = np.vstack([e_pts[::-1], pts])
                    gaps = np.concatenate([e_gap[::-1], gaps])
                    cons = np.concatenate([e_con[::-1], cons])
        return self._finish(pts, gaps, cons, image.shape, min_len,
                            lambda poly, gap_px: joint_type_of(measure, poly, gap_px))

    def _finish(self, pts, gaps, cons, shape, min_len: float, joint_of) -> SeamResult:
        """The result from measured centres: outliers out, straight or polyline fit, scores."""
        cfg = self.config
        step = cfg.station_step_px
        pts, gaps, cons, resid = reject_outliers(pts, gaps, cons)
        if len(pts) < 3:
            return no_seam('too few profiles show the gap', self.name)
        length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        if length < min_len:
            return no_seam(f'gap confirmed over {length:.0f} px only (minimum joint length '
                           f'{min_len:.0f} px)', self.name)
        frac = min(1.0, len(pts) * step / max(length + step, 1.0))
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        direction = vt[0]
        dev = (pts - centre) @ np.array([-direction[1], direction[0]])
        if np.percentile(np.abs(dev), 95) <= cfg.straight_tol_px:
            poly = fit_line(pts)
        else:
            poly = polyline.smooth(pts, window=5)
        poly = order_start_to_end(poly)
        poly[:, 0] = np.clip(poly[:, 0], 0.0, shape[1] - 1.0)
        poly[:, 1] = np.clip(poly[:, 1], 0.0, shape[0] - 1.0)
        mean_contrast = float(np.mean(cons))
        rms_resid = float(np.sqrt(np.mean(resid ** 2)))
        confidence = float(np.clip(frac, 0, 1) * np.clip(mean_contrast / 0.4, 0, 1)
                           * np.clip(1.25 - rms_resid / 2.0, 0, 1))
        orientation = classify_orientation(poly, straight_tol_px=max(2.0, cfg.straight_tol_px))
        gap_px = float(np.median(gaps))
        pn = polyline.normals(poly)
        edges = (poly - pn * gap_px / 2, poly + pn * gap_px / 2)
        joint = joint_of(poly, gap_px)
        if joint == JOINT_UNKNOWN:
            return no_seam('a dark line that ends inside the plate at both ends (plate on both '
                           'sides past its ends): a marker or scratch line, not a joint',
                           self.name)
        note = '' if frac > 0.95 else f'gap bridged or hidden at {1 - frac:.0%} of the joint'
        return SeamResult(found=True, reason=note, polyline_px=poly, gap_px=gap_px,
                          orientation=orientation, joint_type=joint,
                          confidence=min(1.0, confidence), edges_px=edges, detector=self.name)

    def track(self, image: np.ndarray, prior: SeamResult) -> SeamResult:
        """Re-measure a known seam in a new frame of the same still scene (no coarse search).

        Profiles are taken only along the prior seam, at full resolution, with a narrow search
        window. When fewer than ``min_track_frac`` of them still show the gap (the plates were
        moved, a hand covers them, the light changed) this falls back to ``detect``. A seam
        the line search found is re-verified along itself by ``line_search.track_seam``, one
        of the net search by ``net_search.track_seam`` (no network run).
        """
        image = np.asarray(image)
        if not prior.found or len(prior.polyline_px) < 2 or image.ndim not in (2, 3) or \
                image.dtype != np.uint8 or min(image.shape[:2]) < 32:
            return self.detect(image)
        if prior.detector == boundary_search.NAME:
            work, factor = work_image(image, self.config.work_max_side)
            tracked = boundary_search.track_boundary(work, rescaled(prior, 1.0 / factor),
                                                     self.config)
            return self._kept_confidence(rescaled(tracked, factor), prior) if tracked.found \
                else self.detect(image)
        if prior.detector in (line_search.NAME, net_search.NAME):
            module = line_search if prior.detector == line_search.NAME else net_search
            tracked = module.track_seam(image, prior, self.config)
            return self._kept_confidence(tracked, prior) if tracked.found else \
                self.detect(image)
        work, factor = work_image(image, self.config.work_max_side)
        if factor == 1:
            return self._track_native(image, prior)
        tracked = self._track_native(work, rescaled(prior, 1.0 / factor))
        return rescaled(tracked, factor)

    def _kept_confidence(self, tracked: SeamResult, prior: SeamResult) -> SeamResult:
        """A seam re-measured along a verified prior keeps the prior's P(right) (the evidence
        model is not run on every tracked frame); a fresh search is verified by detect."""
        if self.evidence is None or not tracked.found:
            return tracked
        return dataclasses.replace(tracked, confidence=prior.confidence)

    def _track_native(self, image: np.ndarray, prior: SeamResult) -> SeamResult:
        cfg = self.config
        stations, normals = stations_along(np.asarray(prior.polyline_px, float),
                                           cfg.station_step_px)
        if len(stations) < 3:
            return self._search(image)
        measure = ProfileMeasure(image, cfg, search=cfg.track_search_px)
        centres, gap, contrast, valid, _ = measure(stations, normals)
        if valid.mean() < cfg.min_track_frac:
            return self._search(image)
        # keep the prior's end points: the ends of a still joint do not move
        keep = np.nonzero(valid)[0]
        pts = centres[keep]
        ends = np.array([stations[0], stations[-1]])
        moved = centres[keep[[0, -1]]] - stations[keep[[0, -1]]]
        pts = np.vstack([ends[0] + moved[0], pts, ends[1] + moved[1]])
        gaps = np.concatenate([gap[keep[:1]], gap[keep], gap[keep[-1:]]])
        cons = np.concatenate([contrast[keep[:1]], contrast[keep], contrast[keep[-1:]]])
        min_len = cfg.min_length_frac * float(min(image.shape[:2]))
        result = self._finish(pts, gaps, cons, image.shape, min_len,
                              lambda poly, gap_px: prior.joint_type)
        if result.found:
            return self._kept_confidence(result, prior)
        return self._search(image)


def _doubted(result: SeamResult) -> str:
    return (f'{result.detector} found a line (P(right) {result.confidence:.2f}), but the seam '
            'network')


def work_image(image: np.ndarray, max_side: int) -> tuple[np.ndarray, int]:
    """The image reduced by 2 x 2 area halvings until its long side is <= max_side."""
    factor = 1
    while max(image.shape[:2]) > max_side:
        h, w = image.shape[:2]
        image = cv2.resize(image[:h - h % 2, :w - w % 2], (w // 2, h // 2),
                           interpolation=cv2.INTER_AREA)
        factor *= 2
    return image, factor


def seam_in_base(result: SeamResult, camera) -> tuple[np.ndarray, float]:
    """The seam on the plate plane in base_link: points (N, 3) [m] and gap width [m].

    :param camera: a weld_perception.camera_model.CameraModel; pixels are undistorted and
        intersected with the plate plane, so lens distortion and a tilted camera are handled
    """
    if not result.found or len(result.polyline_px) == 0:
        return np.zeros((0, 3)), 0.0
    points = camera.pixel_to_plate(result.polyline_px)
    mid = len(result.polyline_px) // 2
    normal = polyline.normals(result.polyline_px)[mid]
    centre = result.polyline_px[mid]
    across = camera.pixel_to_plate(np.array([centre - normal * result.gap_px / 2,
                                             centre + normal * result.gap_px / 2]))
    return points, float(np.linalg.norm(across[1] - across[0]))
