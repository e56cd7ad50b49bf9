"""Benchmark of weld_perception's seam detector against the paper's pipeline, same frames.

Frames: the renderer's standard scenes (1280 x 1024, the paper's camera size), FRAMES per scene
(--frames), processed as the node does on a still scene: a full search (coarse pyramid search +
full-resolution refinement) on a scene's first frame, then tracking (profiles along the last
seam only; a full search again by itself when the seam is no longer confirmed). Per frame the
detector, a full search on the same frame (cold) and the straight implementation of the paper's
sequence (PaperPipeline) are timed (median of --repeat runs, wall clock and process CPU time,
one OpenCV thread; the detector's full search runs the network on a thread of its own beside
the gap and line searches (DetectorConfig.net_thread), so its wall clock is that of two cores
and its CPU time one core's work; the same full search with the network after them, on one
core: cold_search_ms_median_serial; once more with OpenCV's default threads, as the node runs
it: cold_search_ms_median_node_threads), and scored against the exact ground truth on
the plate in base_link (seam_metrics: centreline error across the joint, end-point error). Then
every frame of the recorded bags in bags/ (JPEG) is scored the same way (bag_* keys), and both
detectors are scored on the labelled real photographs in ../shared/real_seams beside the
repository when it is there (real_* and paper_real_* keys; "real_set": "absent" otherwise;
real_changed_* for the same photos changed as another camera, lens or lamp would change them),
and on the seeded hard set of weld_sim.hard_scenes (hard_* and paper_hard_* keys, a reliability
table of the confidence; --hard-seams 0 --hard-negatives 0 skips it; --hard-seed 13, or any
seed but the fitting and training scenes', scores a set of the same mix that no choice of ours
was made on, where seed 12's has guided many). Photos and the hard set
are scored by seam_metrics.line_match, the rule of ../shared/real_seams/score.py
(hard_net_found and hard_net_right count the answers of the seam network's search). The last
line is one JSON object.

Refits (written to weld_perception/config/confidence_map.yaml, then scored with):
--fit-confidence (all models), --fit-boundary, --fit-net (after `make seam-net`).

  tools/env.sh python bench/perception.py [--frames 4] [--repeat 5] [--hard-seams 200]
      [--hard-overlays /tmp/hard-overlays]   # a PNG of each wrong hard-set answer
      [--hard-rows /tmp/hard-rows.json]      # one JSON row per hard-set image
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import statistics
import time

import cv2
import numpy as np
from tqdm import tqdm

from weld_sim import scene_renderer as sr
from weld_sim.errors import SceneError
from weld_perception import boundary_search, net_search
from weld_perception.camera_model import load_camera_model
from weld_perception.paper_pipeline import PaperPipeline
from weld_perception.seam_detector import SeamDetector, work_image
from weld_perception.seam_metrics import (detection_correct, line_match, precision_at,
                                          reliability_table, seam_error)
from weld_perception.seam_result import rescaled
from weld_perception.seam_stream import SeamStream

HARD_SEED = 12      # weld_sim.hard_scenes.HARD_SET_SEED (the set's default seed)
BOUNDARY_L2 = 3.0   # L2 penalty of the boundary model's fit (few right candidates to fit on)
NET_L2 = 1.0        # L2 penalty of the net search model's fit
FIT_SEED = 1013     # the scenes every evidence model is fitted on (the hard set: 12, the
FIT_SEAMS, FIT_NEGATIVES = 800, 160  # network's training scenes: 1012)
NET_TRAIN_SEED = 1012  # training/seam_net_data.TRAIN_SEED
FIT_WIDE_SEED, FIT_WIDE_GAPS = 1015, 120  # and butt joints with wide gaps (wide_gap_set)
MAP_COMMENT = ('written by tools/env.sh python bench/perception.py --fit-confidence (or '
               '--fit-boundary: the boundary model only); refit after a detector change')
CONFIDENCE_MAP = pathlib.Path(__file__).resolve().parent.parent / 'ros2_ws' / 'src' \
    / 'weld_perception' / 'config' / 'confidence_map.yaml'


def timed(fn, repeat: int):
    """(result, median wall time [s], median CPU time of this process [s]) of repeat calls."""
    wall, cpu = [], []
    result = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return result, statistics.median(wall), statistics.median(cpu)


def bag_scores(bag_dir: pathlib.Path, camera, detector) -> dict:
    """The detector on every frame of the recorded bags (JPEG q85 frames), against their
    /ground_truth/seam: as the node runs it (seam_stream: search, tracking, temporal filter)
    and frame by frame (cold). Each frame is decoded just before the stream's step, as the
    node does with each message: bag_fps is the median stream step, bag_decode_ms_median the
    decoding (one OpenCV thread)."""
    from weld_perception.image_conversion import compressed_to_array, image_to_array
    from weld_bags import BagReader
    out = dict(bag_frames=0, bag_positive_frames=0, bag_found_stream=0, bag_found_cold=0,
               bag_false_seams_stream=0, bag_false_seams_cold=0)
    rms, mx, ends, ends_cold, mx_cold, step_ms, decode_ms = [], [], [], [], [], [], []
    for path in tqdm(sorted(bag_dir.glob('*.mcap')), desc='bags', unit='bag'):
        frames, truth = {}, {}
        for m, msg in BagReader(path).read_messages():
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            if m.topic == '/camera/image_raw/compressed':
                frames[stamp] = (compressed_to_array, msg)
            elif m.topic == '/camera/image_raw':
                frames[stamp] = (image_to_array, msg)
            elif m.topic == '/ground_truth/seam':
                truth[stamp] = msg
        player = SeamStream(detector)           # the node's policy over the bag's frames
        for stamp in sorted(frames):
            gt = truth.get(stamp)
            if gt is None:
                continue
            convert, msg = frames[stamp]
            t0 = time.perf_counter()
            image = convert(msg)
            t1 = time.perf_counter()
            stream = player.feed(image, stamp[0] + stamp[1] * 1e-9, camera).result
            decode_ms.append((t1 - t0) * 1e3)
            step_ms.append((time.perf_counter() - t1) * 1e3)
            cold = detector.detect(image)
            out['bag_frames'] += 1
            if not gt.found:
                out['bag_false_seams_stream'] += int(stream.found)
                out['bag_false_seams_cold'] += int(cold.found)
                continue
            out['bag_positive_frames'] += 1
            base = np.array([[p.x, p.y, p.z] for p in gt.points])
            if stream.found:
                out['bag_found_stream'] += 1
                err = seam_error(stream.polyline_px, base, camera)
                rms.append(err.rms_m * 1e3)
                mx.append(err.max_m * 1e3)
                ends.append(err.end_m * 1e3)
            if cold.found:
                out['bag_found_cold'] += 1
                err = seam_error(cold.polyline_px, base, camera)
                mx_cold.append(err.max_m * 1e3)
                ends_cold.append(err.end_m * 1e3)
    pos = max(out['bag_positive_frames'], 1)
    out.update(
        bag_fps=round(1e3 / statistics.median(step_ms), 1) if step_ms else None,
        bag_stream_ms_median=round(statistics.median(step_ms), 3) if step_ms else None,
        bag_decode_ms_median=round(statistics.median(decode_ms), 3) if decode_ms else None,
        bag_detection_rate=round(out.pop('bag_found_stream') / pos, 4),
        bag_detection_rate_cold=round(out.pop('bag_found_cold') / pos, 4),
        bag_rms_mm=round(float(np.sqrt(np.mean(np.square(rms)))), 4) if rms else None,
        bag_max_mm=round(max(mx), 4) if mx else None,
        bag_max_mm_cold=round(max(mx_cold), 4) if mx_cold else None,
        bag_end_mm_max=round(max(ends), 3) if ends else None,
        bag_end_mm_p95_cold=round(float(np.percentile(ends_cold, 95)), 3) if ends_cold
        else None)
    return out


def real_photos(real_dir: pathlib.Path) -> list[tuple[dict, np.ndarray]] | None:
    """(label, bgr8 image) of each labelled real photograph in real_dir (labels.json), None
    when the folder has no labels."""
    labels_file = real_dir / 'labels.json'
    if not labels_file.is_file():
        return None
    return [(lab, cv2.imread(str(real_dir / lab['file']), cv2.IMREAD_COLOR))
            for lab in json.loads(labels_file.read_text())['images']]


def real_scores(real_dir: pathlib.Path, photos, detector, paper) -> dict:
    """Both detectors on the labelled real photographs (../shared/real_seams, not in the repo):
    a positive is detected when both labelled points are within 5 px (at a 1280 px long side)
    of the detected line and the direction within 5 deg; a false seam is one found on a
    negative. Median error over the positives found; the confident answers' precision, and
    the share of positives found right at confidence >= 0.5 (what the stack would weld).
    photos: real_photos(real_dir)."""
    if photos is None:
        return {'real_set': 'absent'}
    labels = [lab for lab, _ in photos]
    out = {'real_set': str(real_dir.resolve()), 'real_images': len(labels)}
    for key, det in (('real', detector), ('paper_real', paper)):
        ok, errors, false_seams, confident, times = 0, [], 0, [], []
        for lab, image in photos:
            result, wall, _ = timed(lambda: det.detect(image), 1)
            times.append(wall)
            if not lab['seam_present']:
                false_seams += int(result.found)
                continue
            right = False
            if result.found:
                match = line_match(result.endpoints_px, lab['line_px'],
                                   (image.shape[1], image.shape[0]))
                errors.append(match.dist_px)
                right = match.ok
                ok += right
                if result.confidence >= 0.5:
                    confident.append(right)
        positives = sum(lab['seam_present'] for lab in labels)
        out[f'{key}_detection_rate'] = round(ok / positives, 4) if positives else None
        out[f'{key}_median_error_px'] = round(statistics.median(errors), 2) if errors else None
        out[f'{key}_false_seams'] = false_seams
        out[f'{key}_ms_median'] = round(statistics.median(times) * 1e3, 2)
        if key == 'real':
            out['real_positives'] = positives
            out['real_confident_precision'] = round(float(np.mean(confident)), 4) \
                if confident else None
            # what the stack would weld: right at anfis_ik's default min_confidence (0.5)
            out['real_weldable_rate'] = round(sum(confident) / positives, 4) \
                if positives else None
    return out


def _resized(image: np.ndarray, line, f: float):
    out = cv2.resize(image, None, fx=f, fy=f,
                     interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_CUBIC)
    return out, None if line is None else [(v + 0.5) * f - 0.5 for v in line]


def _turned(image: np.ndarray, line):
    h = image.shape[0]
    out = cv2.rotate(image, cv2.ROTATE_90_CLOCKWISE)
    return out, None if line is None else [h - 1 - line[1], line[0], h - 1 - line[3], line[2]]


def _graded(image: np.ndarray, gain, offset: float = 0.0) -> np.ndarray:
    return np.clip(image.astype(np.float32) * gain + offset, 0, 255).astype(np.uint8)


def _ramp(image: np.ndarray) -> np.ndarray:
    r = np.linspace(0.3, 1.3, image.shape[1], dtype=np.float32)[None, :, None]
    return _graded(image, r)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    _, data = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


def _noisy(image: np.ndarray, sigma: float) -> np.ndarray:
    noise = np.random.default_rng(0).normal(0.0, sigma, image.shape)
    return _graded(image + noise.astype(np.float32), 1.0)


def _blurred(image: np.ndarray, sigma_at_1280: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), sigma_at_1280 * max(image.shape[:2]) / 1280.0)


def _smeared(image: np.ndarray, length_at_1280: float) -> np.ndarray:
    """Motion blur along the image's rows (the camera or the part moving during exposure)."""
    n = max(3, int(length_at_1280 * max(image.shape[:2]) / 1280.0)) | 1
    kernel = np.zeros((n, n), np.float32)
    kernel[n // 2, :] = 1.0 / n
    return cv2.filter2D(image, -1, kernel)


def _cropped(image: np.ndarray, line, x0: int, y0: int, x1: int, y1: int):
    """image[y0:y1, x0:x1] and the label line clipped to it (None for a negative; a seam
    that leaves the crop is cut at its border)."""
    out = image[y0:y1, x0:x1].copy()
    if line is None:
        return out, None
    p = np.asarray(line, float).reshape(2, 2) - (x0, y0)
    d = p[1] - p[0]
    t0, t1 = 0.0, 1.0
    for k, hi in ((0, out.shape[1] - 1.0), (1, out.shape[0] - 1.0)):
        if abs(d[k]) > 1e-9:
            a, b = -p[0][k] / d[k], (hi - p[0][k]) / d[k]
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return out, np.concatenate([p[0] + t0 * d, p[0] + t1 * d]).tolist()


def _zoomed(image: np.ndarray, line):
    """The middle half of the photo each way (a lens of twice the focal length, or the camera
    at half the distance): the plates fill the frame."""
    h, w = image.shape[:2]
    return _cropped(image, line, w // 4, h // 4, w - w // 4, h - h // 4)


def _keystoned(image: np.ndarray, line, inset: float = 0.2):
    """Seen from a camera tilted about the image's x axis: the top edge narrowed by inset x
    the width at each end (a homography, the label mapped through it), then the middle
    columns every row of which holds the photo."""
    h, w = image.shape[:2]
    d = inset * w
    src = np.float32([[0, 0], [w, 0], [w, h], [0, h]])
    dst = np.float32([[d, 0], [w - d, 0], [w, h], [0, h]])
    homography = cv2.getPerspectiveTransform(src, dst)
    out = cv2.warpPerspective(image, homography, (w, h), flags=cv2.INTER_LINEAR)
    if line is not None:
        pts = np.asarray(line, np.float32).reshape(1, 2, 2)
        line = cv2.perspectiveTransform(pts, homography).ravel().tolist()
    x0 = int(math.ceil(d))
    return _cropped(out, line, x0, 0, w - x0, h)


# what another camera, lens or lamp does to the same photo: (image bgr8, label line or None)
# -> (image, label line in its pixels)
PHOTO_CHANGES = {
    'mono': lambda im, ln: (cv2.cvtColor(im, cv2.COLOR_BGR2GRAY), ln),
    'x0.625': lambda im, ln: _resized(im, ln, 0.625),
    '3840 wide': lambda im, ln: _resized(im, ln, 3840.0 / im.shape[1]),
    'jpeg q20': lambda im, ln: (_jpeg(im, 20), ln),
    'turned 90 deg': _turned,
    'dim x0.35': lambda im, ln: (_graded(im, 0.35), ln),
    'bright x1.8 + 20': lambda im, ln: (_graded(im, 1.8, 20.0), ln),
    'light ramp 0.3-1.3': lambda im, ln: (_ramp(im), ln),
    'noise sigma 8': lambda im, ln: (_noisy(im, 8.0), ln),
    'defocus sigma 4 px': lambda im, ln: (_blurred(im, 4.0), ln),
    'motion blur 15 px': lambda im, ln: (_smeared(im, 15.0), ln),
    'zoomed x2': _zoomed,
    'keystone, top 0.6': _keystoned,
}


def real_change_scores(found, detector, paper) -> tuple[dict, list[str]]:
    """Both detectors on the real photographs changed as another camera, lens or lamp would
    change them (PHOTO_CHANGES, labels mapped too), scored as real_scores does: the share of
    positives right and (ours) right at confidence >= 0.5, false seams on the negatives, over
    every change; and a line per change. found: real_photos of the photos' folder."""
    if found is None:
        return {}, []
    photos = [(image, lab['line_px'] if lab['seam_present'] else None) for lab, image in found]
    positives = sum(line is not None for _, line in photos)
    total = {'real': [0, 0, 0], 'paper_real': [0, 0, 0]}   # right, weldable, false seams
    lines = ['real photos changed (right / right at >= 0.5 of the positives, false seams; '
             'paper pipeline right, false seams):']
    for name, change in tqdm(PHOTO_CHANGES.items(), desc='real photos changed', unit='change'):
        counts = {'real': [0, 0, 0], 'paper_real': [0, 0, 0]}
        for image, line in photos:
            changed, truth = change(image, line)
            size = (changed.shape[1], changed.shape[0])
            for key, det in (('real', detector), ('paper_real', paper)):
                result = det.detect(changed)
                if truth is None:
                    counts[key][2] += int(result.found)
                elif detection_correct(result, np.asarray(truth), size):
                    counts[key][0] += 1
                    counts[key][1] += int(result.confidence >= 0.5)
        for key in total:
            total[key] = [a + b for a, b in zip(total[key], counts[key])]
        r, p = counts['real'], counts['paper_real']
        lines.append(f'  {name:20s} {r[0]:2d} / {r[1]:2d} of {positives}, {r[2]} false; '
                     f'paper {p[0]:2d}, {p[2]} false')
    n = max(1, positives * len(PHOTO_CHANGES))
    out = {'real_changed_detection_rate': round(total['real'][0] / n, 4),
           'real_changed_weldable_rate': round(total['real'][1] / n, 4),
           'real_changed_false_seams': total['real'][2],
           'paper_real_changed_detection_rate': round(total['paper_real'][0] / n, 4),
           'paper_real_changed_false_seams': total['paper_real'][2]}
    return out, lines


def write_overlay(folder: pathlib.Path, name: str, image: np.ndarray, truth, result) -> None:
    """A PNG of one hard-set answer (long side 1000 px): the true seam green, the answer red,
    kind, confidence, detector and reason written on it."""
    img = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    thick = max(2, max(img.shape[:2]) // 400)
    if truth is not None and len(truth) == 4:
        pts = np.round(np.asarray(truth, float).reshape(2, 2)).astype(np.int32)
        cv2.polylines(img, [pts], False, (0, 255, 0), thick)
    if result.found:
        cv2.polylines(img, [np.round(result.polyline_px).astype(np.int32)], False, (0, 0, 255),
                      thick)
    scale = 1000.0 / max(img.shape[:2])
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    text = (f'{name} found={result.found} conf={result.confidence:.2f} {result.detector}',
            result.reason[:120])
    for k, line in enumerate(text):
        cv2.putText(img, line, (4, 16 + 16 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1,
                    cv2.LINE_AA)
    cv2.imwrite(str(folder / f'{name}.png'), img)


def hard_scores(detector, paper, n_seams: int, n_negatives: int,
                cache: str = '', overlays: str = '', rows_file: str = '',
                seed: int = HARD_SEED) -> tuple[dict, list[str]]:
    """Both detectors, cold (one full search per image, as on a first frame), on the seeded
    hard set (weld_sim.hard_scenes: photo-like seams and negatives, 640x480 to 4K), scored by
    seam_metrics.detection_correct (the rule of ../shared/real_seams/score.py). Returns the
    keys and the lines of the reliability table (confidence bins of the found answers).

    The detector's evidence models (weld_perception.confidence) are fitted on scenes of another
    seed (fit_frames): the whole set is held out, and the *_train_half (even indices) and
    *_eval_half (odd) keys split it in two for the isotonic-map check. With cache, rendered
    scenes are kept there
    (hard_set_files.cached_render: the same bytes, keyed by the rendering code). With overlays,
    a PNG of each wrong answer (a false or wrong seam, a missed one) is written there; with
    rows_file, one JSON row per image (index, kind, size, found, right, confidence, detector,
    reason, ms) for analysis. seed: the set's (HARD_SEED, the one the goals are stated on; any
    other gives a set of the same mix that no choice was made on)."""
    from weld_sim import hard_scenes as hs
    from weld_sim import hard_set_files as hf
    specs = hs.hard_set(n_seams, n_negatives, seed=seed)
    rows = []
    folder = pathlib.Path(overlays) if overlays else None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    for spec in tqdm(specs, desc='hard set', unit='image'):
        frame = hf.cached_render(spec, cache) if cache else hs.render_hard(spec)
        size = (frame.image.shape[1], frame.image.shape[0])
        truth = frame.line_px if frame.has_seam else None
        ours, wall, _ = timed(lambda: detector.detect(frame.image), 1)
        base = paper.detect(frame.image)
        rows.append(dict(index=spec.index, kind=spec.kind, has_seam=frame.has_seam,
                         found=ours.found, boundary=ours.detector == boundary_search.NAME,
                         confidence=float(ours.confidence) if ours.found else 0.0,
                         ok=detection_correct(ours, truth, size), ms=wall * 1e3,
                         paper_found=base.found, paper_ok=detection_correct(base, truth, size),
                         size=size, detector=ours.detector, reason=ours.reason))
        if folder is not None and not rows[-1]['ok']:
            write_overlay(folder, f'{spec.name}_{"wrong" if ours.found else "missed"}',
                          frame.image, truth, ours)
    if rows_file:
        pathlib.Path(rows_file).write_text(json.dumps(
            [{**r, 'ok': bool(r['ok']), 'paper_ok': bool(r['paper_ok'])} for r in rows],
            indent=0))
    seams = [r for r in rows if r['has_seam']]
    negatives = [r for r in rows if not r['has_seam']]
    found = [r for r in rows if r['found']]
    conf = np.array([r['confidence'] for r in found])
    right = np.array([r['ok'] for r in found], bool)
    table = reliability_table(conf, right)
    lines = ['hard set reliability (found answers by confidence):',
             f'{"confidence":>12s} {"count":>6s} {"correct":>8s} {"mean conf":>9s}']
    for b in table:
        frac = '-' if b['fraction_correct'] is None else f'{b["fraction_correct"]:.3f}'
        mean = '-' if b['mean_confidence'] is None else f'{b["mean_confidence"]:.3f}'
        lines.append(f'{b["lo"]:5.2f}-{b["hi"]:<5.2f}  {b["count"]:6d} {frac:>8s} {mean:>9s}')
    by_kind = {}
    for kind in hs.KINDS:
        sub = [r for r in rows if r['kind'] == kind]
        if sub:
            by_kind[kind] = round(float(np.mean([r['ok'] for r in sub])), 3)
    out = {
        'hard_seed': seed,
        'hard_images': len(rows), 'hard_seams': len(seams), 'hard_negatives': len(negatives),
        'hard_detection_rate': round(float(np.mean([r['ok'] for r in seams])), 4)
        if seams else None,
        'hard_false_seams': sum(r['found'] for r in negatives),
        'confidence_precision_at_0_5': precision_at(conf, right, 0.5),
        'hard_found_wrong': int(sum(r['found'] and not r['ok'] for r in seams)),
        'hard_correct_by_kind': by_kind,
        'hard_found_wrong_by_kind': {kind: int(sum(r['found'] and not r['ok'] for r in rows
                                                   if r['kind'] == kind))
                                     for kind in hs.KINDS if any(r['kind'] == kind
                                                                 for r in rows)},
        'hard_boundary_found': int(sum(r['found'] and r['boundary'] for r in rows)),
        'hard_boundary_right': int(sum(r['ok'] and r['boundary'] for r in rows)),
        'hard_net_found': int(sum(r['found'] and r['detector'] == net_search.NAME
                                  for r in rows)),
        'hard_net_right': int(sum(r['ok'] and r['detector'] == net_search.NAME for r in rows)),
        'hard_reliability': [{k: b[k] for k in ('lo', 'hi', 'count', 'fraction_correct')}
                             for b in table],
        'hard_ms_median': round(statistics.median(r['ms'] for r in rows), 2) if rows else None,
        'paper_hard_detection_rate': round(float(np.mean([r['paper_ok'] for r in seams])), 4)
        if seams else None,
        'paper_hard_false_seams': sum(r['paper_found'] for r in negatives),
    }
    for name, part in (('train', 0), ('eval', 1)):
        half_seams = [r for r in seams if r['index'] % 2 == part]
        half_neg = [r for r in negatives if r['index'] % 2 == part]
        out[f'hard_detection_rate_{name}_half'] = round(float(np.mean(
            [r['ok'] for r in half_seams])), 4) if half_seams else None
        out[f'hard_false_seams_{name}_half'] = sum(r['found'] for r in half_neg)
    out.update(confidence_map_scores(found, len(specs), seed))
    return out, lines


def fit_frames(cache: str, desc: str, skipped: list):
    """The scenes every evidence model is fitted on: photo-like scenes of seed FIT_SEED
    (weld_sim.hard_scenes, FIT_SEAMS seams and FIT_NEGATIVES negatives) and FIT_WIDE_GAPS butt
    joints with wide gaps of seed FIT_WIDE_SEED (not the hard set the bench scores, nor the
    network's training scenes), rendered or from cache, with a progress bar. A scene no camera
    placement shows is skipped and appended to skipped."""
    from weld_sim import hard_scenes as hs
    from weld_sim import hard_set_files as hf
    specs = hs.hard_set(FIT_SEAMS, FIT_NEGATIVES, seed=FIT_SEED) \
        + hs.wide_gap_set(FIT_WIDE_GAPS, FIT_WIDE_SEED)
    for spec in tqdm(specs, desc=desc, unit='image'):
        try:
            yield hf.cached_render(spec, cache) if cache else hs.render_hard(spec)
        except SceneError:
            skipped.append(spec.name)


def fit_what(skipped: list) -> str:
    """What fitted_on says about the fitting scenes."""
    wide = f' and {FIT_WIDE_GAPS} wide-gap butt joints of seed {FIT_WIDE_SEED}' \
        if FIT_WIDE_GAPS else ''
    return (f'photo-like scenes of seed {FIT_SEED} ({FIT_SEAMS} seams, {FIT_NEGATIVES} '
            f'negatives{wide}, {len(skipped)} of them not placeable; not the hard set)')


def fit_boundary(cache: str, evidence, net_evidence, l2: float = BOUNDARY_L2):
    """Fit the boundary search's evidence model on the fitting scenes (fit_frames): on each
    image where the gap, line and net searches (the latter with net_evidence) give no seam
    (where the detector runs the boundary search), every boundary candidate with its evidence,
    right or not; logistic fit of right on confidence.BOUNDARY_MODEL_FEATURES."""
    from weld_perception.confidence import BOUNDARY_MODEL_FEATURES, fit_evidence_model
    from weld_perception.seam_detector import DetectorConfig
    detector = SeamDetector(DetectorConfig(boundary_search=False), evidence=evidence,
                            net_evidence=net_evidence)
    samples, right, images, skipped = [], [], 0, []
    for frame in fit_frames(cache, f'fit boundary (seed {FIT_SEED})', skipped):
        work, factor = work_image(frame.image, detector.config.work_max_side)
        if detector._search(work).found:
            continue
        images += 1
        size = (frame.image.shape[1], frame.image.shape[0])
        truth = frame.line_px if frame.has_seam else None
        for result, ev in detector.boundary_candidates(work):
            samples.append(ev)
            right.append(detection_correct(rescaled(result, factor), truth, size))
    what = (f'{fit_what(skipped)}: {len(right)} boundary candidates on the {images} images '
            f'the boundary search runs on, {sum(right)} right (l2 {l2})')
    return fit_evidence_model(samples, right, what, l2=l2, features=BOUNDARY_MODEL_FEATURES)


def refit_boundary(cache: str, path: pathlib.Path, l2: float = BOUNDARY_L2):
    """Refit only the boundary model; the other models and the map in path are kept."""
    from weld_perception.confidence import (NET_KEY, load_confidence_map, load_evidence_model,
                                            save_confidence_map)
    evidence = load_evidence_model(path)
    net = load_evidence_model(path, key=NET_KEY)
    boundary = fit_boundary(cache, evidence, net, l2)
    save_confidence_map(load_confidence_map(path), path, comment=MAP_COMMENT,
                        evidence=evidence, boundary=boundary, net=net)
    return evidence, boundary, net


def fit_net(cache: str, evidence, l2: float = NET_L2):
    """Fit the net search's evidence model on the fitting scenes (fit_frames): on each image
    where the gap and line searches give no seam the evidence model accepts or one the network
    marks no ridge along (where the detector runs the net search), each of its contending
    lines, and on each where they do and the network prefers another line (net_search.check),
    that line (SeamDetector.net_candidates); each with its evidence, right or not; logistic fit
    of right on confidence.NET_MODEL_FEATURES."""
    from weld_perception.confidence import NET_MODEL_FEATURES, fit_evidence_model
    from weld_perception.seam_detector import DetectorConfig
    from weld_perception.seam_net import load_seam_net
    detector = SeamDetector(DetectorConfig(net_search=False, boundary_search=False),
                            evidence=evidence)
    net = load_seam_net()
    samples, right, images, skipped = [], [], 0, []
    for frame in fit_frames(cache, f'fit net (seed {FIT_SEED})', skipped):
        work, factor = work_image(frame.image, detector.config.work_max_side)
        found = detector.net_candidates(work, net)
        if found is None:
            continue
        images += 1
        size = (frame.image.shape[1], frame.image.shape[0])
        truth = frame.line_px if frame.has_seam else None
        for result, ev in found:
            samples.append(ev)
            right.append(detection_correct(rescaled(result, factor), truth, size))
    what = (f'{fit_what(skipped)}: the net search\'s contending lines and the lines it '
            f'prefers to the other searches\' on the {images} images where it gives one or the '
            f'other, {len(right)} lines, {sum(right)} right (l2 {l2}); network trained on '
            f'{net.info["data"]["scenes"]} scenes of seed {net.info["data"]["scene_seed"]} '
            f'(data sha256 {net.info["data"]["sha256"][:12]})')
    return fit_evidence_model(samples, right, what, l2=l2, features=NET_MODEL_FEATURES)


def refit_net(cache: str, path: pathlib.Path):
    """Refit only the net search's model; the other models and the map in path are kept."""
    from weld_perception.confidence import (BOUNDARY_KEY, load_confidence_map,
                                            load_evidence_model, save_confidence_map)
    evidence = load_evidence_model(path)
    boundary = load_evidence_model(path, key=BOUNDARY_KEY)
    net = fit_net(cache, evidence)
    save_confidence_map(load_confidence_map(path), path, comment=MAP_COMMENT,
                        evidence=evidence, boundary=boundary, net=net)
    return evidence, boundary, net


def fit_confidence(cache: str, path: pathlib.Path, l2: float = 1.0):
    """Fit every evidence model (weld_perception.confidence) on the fitting scenes (fit_frames),
    so that the whole hard set stays held out: the detector without the models on each image,
    seam_evidence of each found answer, logistic fit of right on it, and the isotonic map of
    its P(right) on the same answers; then the net search's model (fit_net) and the boundary
    search's (fit_boundary), each given the ones before. All written to path; the models
    returned."""
    from weld_perception.confidence import (fit_evidence_model, fit_isotonic,
                                            save_confidence_map, seam_evidence)
    from weld_perception.seam_detector import DetectorConfig
    # the main model is fitted on the gap and line searches' answers
    raw_detector = SeamDetector(DetectorConfig(evidence_model=False, boundary_search=False))
    evidence, right, skipped = [], [], []
    for frame in fit_frames(cache, f'fit (seed {FIT_SEED})', skipped):
        work, factor = work_image(frame.image, raw_detector.config.work_max_side)
        found = raw_detector._detect_native(work)
        if not found.found:
            continue
        size = (frame.image.shape[1], frame.image.shape[0])
        truth = frame.line_px if frame.has_seam else None
        evidence.append(seam_evidence(work, found))
        right.append(detection_correct(rescaled(found, factor), truth, size))
    what = f'{fit_what(skipped)}: {len(right)} found answers, {sum(right)} right (l2 {l2})'
    model = fit_evidence_model(evidence, right, what, l2=l2)
    p = [model.probability(e) for e in evidence]
    cmap = fit_isotonic(p, right, what + ' (isotonic map of the evidence model\'s P)')
    net = fit_net(cache, model)
    boundary = fit_boundary(cache, model, net)
    save_confidence_map(cmap, path, comment=MAP_COMMENT, evidence=model, boundary=boundary,
                        net=net)
    return model, boundary, net


def confidence_map_scores(found: list[dict], n_images: int, seed: int) -> dict:
    """Precision at 0.5 of the detector's confidence on each half of the hard set (even
    indices "train", odd "eval"; the evidence models saw neither: fit_frames), and whether a
    map of the confidence fitted on hard-set answers would help: an isotonic map fitted on the
    even half, scored on the odd one."""
    from weld_perception.confidence import ConfidenceMapError, fit_isotonic
    train = [r for r in found if r['index'] % 2 == 0]
    test = [r for r in found if r['index'] % 2 == 1]
    halves = {}
    for name, part in (('train', train), ('eval', test)):
        c = np.array([r['confidence'] for r in part])
        ok = np.array([r['ok'] for r in part], bool)
        halves[f'confidence_precision_at_0_5_{name}_half'] = precision_at(c, ok, 0.5)
        halves[f'confidence_found_at_0_5_{name}_half'] = int(np.sum(c >= 0.5))
    try:
        cmap = fit_isotonic([r['confidence'] for r in train], [r['ok'] for r in train],
                            f'hard set seed {seed}, even indices of {n_images} '
                            f'images: {len(train)} found answers')
    except ConfidenceMapError as exc:
        return {'confidence_map': f'not fitted: {exc}', **halves}
    raw = np.array([r['confidence'] for r in test])
    right = np.array([r['ok'] for r in test], bool)
    return {**halves, 'confidence_map_knots': len(cmap.raw),
            'confidence_precision_at_0_5_eval_half_raw': precision_at(raw, right, 0.5),
            'confidence_precision_at_0_5_eval_half_mapped':
                precision_at(cmap.apply(raw) if len(raw) else raw, right, 0.5),
            'confidence_found_at_0_5_eval_half_raw': int(np.sum(raw >= 0.5)),
            'confidence_found_at_0_5_eval_half_mapped':
                int(np.sum(cmap.apply(raw) >= 0.5)) if len(raw) else 0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=4, help='frames per scene')
    parser.add_argument('--repeat', type=int, default=5, help='timed runs per frame')
    parser.add_argument('--bags', default=str(pathlib.Path(__file__).resolve().parent.parent
                                              / 'bags'),
                        help="folder of the recorded bags to score too ('' to skip)")
    parser.add_argument('--real', default=str(pathlib.Path(__file__).resolve().parent.parent
                                              / '..' / 'shared' / 'real_seams'),
                        help='folder of the labelled real photographs (labels.json); '
                             "'real_set': 'absent' in the JSON when it is not there")
    parser.add_argument('--real-changes', type=int, default=1,
                        help='also score the real photos changed as another camera, lens or '
                             f'lamp would ({", ".join(PHOTO_CHANGES)}; real_changed_* keys; '
                             '0 skips it)')
    parser.add_argument('--hard-seams', type=int, default=200,
                        help='scenes with a seam from the seeded hard set (0 with '
                             '--hard-negatives 0 skips it)')
    parser.add_argument('--hard-negatives', type=int, default=40,
                        help='scenes without a seam from the hard set')
    parser.add_argument('--hard-seed', type=int, default=HARD_SEED,
                        help=f'seed of the hard set ({HARD_SEED}: the set the goals are stated '
                             f'on; another, e.g. 13: a set of the same mix that no choice was '
                             f'made on; not {FIT_SEED} or {NET_TRAIN_SEED}, the fitting and '
                             'training scenes)')
    parser.add_argument('--hard-cache', default=str(pathlib.Path(__file__).resolve().parent.parent
                                                    / 'out' / 'hardset-cache'),
                        help='folder that keeps the rendered hard set between runs (keyed by '
                             "the rendering code; '' renders every time)")
    parser.add_argument('--hard-overlays', default='',
                        help='folder for a PNG of each wrong hard-set answer (truth green, '
                             "answer red, reason written on it; '' writes none)")
    parser.add_argument('--hard-rows', default='',
                        help="JSON file for one row per hard-set image (kind, found, right, "
                             "confidence, detector, reason, ms; '' writes none)")
    parser.add_argument('--fit-confidence', action='store_true',
                        help='fit every evidence model and the confidence map on the fitting '
                             f'scenes (seed {FIT_SEED}, not the hard set) and write them to '
                             'weld_perception/config/confidence_map.yaml, then score with it')
    parser.add_argument('--fit-boundary', action='store_true',
                        help='fit only the boundary search\'s evidence model (same scenes), '
                             'keep the rest of confidence_map.yaml, then score with it')
    parser.add_argument('--fit-net', action='store_true',
                        help='fit only the net search\'s evidence model (same scenes), keep '
                             'the rest of confidence_map.yaml, then score with it (after '
                             'training the network: training/README.md)')
    args = parser.parse_args()
    if args.hard_seed in (FIT_SEED, NET_TRAIN_SEED):
        parser.error(f'--hard-seed {args.hard_seed}: the scenes the evidence models are fitted '
                     f'on ({FIT_SEED}) or the network is trained on ({NET_TRAIN_SEED}) are not '
                     'held out; take another seed')
    node_threads = cv2.getNumThreads()     # the node leaves OpenCV at its default
    cv2.setNumThreads(1)
    camera = load_camera_model()
    fit = fit_confidence if args.fit_confidence else refit_boundary if args.fit_boundary \
        else refit_net if args.fit_net else None
    if fit is not None:
        evidence, boundary, net = fit(args.hard_cache, CONFIDENCE_MAP)
        detector = SeamDetector(evidence=evidence, boundary_evidence=boundary,
                                net_evidence=net)
    else:
        detector = SeamDetector()
    # the same detector with the network after the classical searches, not beside them on a
    # second thread (net_thread): one core's work, the baseline of the full search's wall clock
    serial = SeamDetector(dataclasses.replace(detector.config, net_thread=False),
                          evidence=detector.evidence, boundary_evidence=detector.boundary_evidence,
                          net=detector.net, net_evidence=detector.net_evidence)
    paper = PaperPipeline()
    rows = []
    jobs = [(spec, i) for spec in sr.standard_scenes() for i in range(args.frames)]
    stream = None
    for spec, index in tqdm(jobs, desc='frames', unit='frame'):
        frame = sr.render_frame(spec, index)
        if index == 0:
            stream = SeamStream(detector)       # a new scene: the node's policy from scratch
        # What the node does (seam_stream): a full search on a scene's first frame, then
        # tracking along the last seam, the temporal filter over both. The stream keeps state,
        # so its step is timed once; a cold search on the same frame is timed besides.
        step, t_ours, c_ours = timed(lambda: stream.feed(frame.image, frame.time_s, camera), 1)
        ours = step.result
        if step.action == 'tracked':
            _, t_cold, c_cold = timed(lambda: detector.detect(frame.image),
                                      max(1, args.repeat // 2))
            cold = (t_cold, c_cold)
        else:
            cold = (t_ours, c_ours)
        # the same full search with OpenCV's threads as the node has them (wall clock)
        cv2.setNumThreads(node_threads)
        _, t_node, _ = timed(lambda: detector.detect(frame.image), max(1, args.repeat // 2))
        cv2.setNumThreads(1)
        _, t_serial, _ = timed(lambda: serial.detect(frame.image), max(1, args.repeat // 2))
        base, t_paper, c_paper = timed(lambda: paper.detect(frame.image),
                                       max(1, args.repeat // 2))
        row = dict(scene=spec.name, frame=index, flash=frame.flash, has_seam=frame.has_seam,
                   action=step.outcome,
                   ms=t_ours * 1e3, cpu_ms=c_ours * 1e3, cold_ms=cold[0] * 1e3,
                   cold_cpu_ms=cold[1] * 1e3, cold_node_ms=t_node * 1e3,
                   cold_serial_ms=t_serial * 1e3,
                   paper_ms=t_paper * 1e3,
                   paper_cpu_ms=c_paper * 1e3, found=ours.found,
                   paper_found=base.found, reason=ours.reason)
        if frame.has_seam and ours.found:
            err = seam_error(ours.polyline_px, frame.seam_base, camera)
            row.update(rms_mm=err.rms_m * 1e3, max_mm=err.max_m * 1e3, end_mm=err.end_m * 1e3,
                       joint_ok=ours.joint_type == frame.joint_type,
                       orientation_ok=ours.orientation == frame.orientation)
        if frame.has_seam and base.found:
            err = seam_error(base.polyline_px, frame.seam_base, camera)
            row.update(paper_rms_mm=err.rms_m * 1e3, paper_max_mm=err.max_m * 1e3)
        rows.append(row)

    print(f'{"scene":12s} {"frame":>5s} {"ms":>7s} {"cold":>7s} {"paper":>7s} {"rms mm":>7s} '
          f'{"max mm":>7s} {"end mm":>7s} {"paper max":>9s}  note')
    for r in rows:
        print(f'{r["scene"]:12s} {r["frame"]:5d} {r["ms"]:7.2f} {r["cold_ms"]:7.2f} '
              f'{r["paper_ms"]:7.2f} '
              f'{r.get("rms_mm", float("nan")):7.3f} {r.get("max_mm", float("nan")):7.3f} '
              f'{r.get("end_mm", float("nan")):7.2f} {r.get("paper_max_mm", float("nan")):9.2f}'
              f'  {"flash " if r["flash"] else ""}{r["reason"]}')
    hard, hard_lines = ({}, []) if args.hard_seams + args.hard_negatives == 0 else \
        hard_scores(detector, paper, args.hard_seams, args.hard_negatives, args.hard_cache,
                    args.hard_overlays, args.hard_rows, args.hard_seed)
    photos = real_photos(pathlib.Path(args.real))
    changed, changed_lines = real_change_scores(photos, detector, paper) \
        if args.real and args.real_changes else ({}, [])
    for line in hard_lines + changed_lines:
        print(line)
    positives = [r for r in rows if r['has_seam']]
    negatives = [r for r in rows if not r['has_seam']]
    scored = [r for r in positives if 'rms_mm' in r]
    paper_scored = [r for r in positives if 'paper_rms_mm' in r]
    ms = [r['ms'] for r in rows]
    cpu = [r['cpu_ms'] for r in rows]
    cold = [r['cold_ms'] for r in rows]
    cold_cpu = [r['cold_cpu_ms'] for r in rows]
    cold_node = [r['cold_node_ms'] for r in rows]
    cold_serial = [r['cold_serial_ms'] for r in rows]
    paper_ms = [r['paper_ms'] for r in rows]
    paper_cpu = [r['paper_cpu_ms'] for r in rows]
    per_scene_max = {}
    for r in scored:
        per_scene_max[r['scene']] = max(per_scene_max.get(r['scene'], 0.0), r['max_mm'])
    summary = {
        'frames': len(rows), 'image_size': [camera.width, camera.height],
        'mode': 'stream (seam_stream, as the node): full search on the first frame of a '
                'scene, then tracking, temporal filter',
        'fps': round(1e3 / statistics.median(ms), 1),
        'ms_median': round(statistics.median(ms), 3),
        'ms_mean': round(statistics.mean(ms), 3),
        'ms_p95': round(float(np.percentile(ms, 95)), 3),
        'fps_cpu': round(1e3 / statistics.median(cpu), 1),
        'cpu_ms_median': round(statistics.median(cpu), 3),
        'cold_search_ms_median': round(statistics.median(cold), 3),
        'cold_search_cpu_ms_median': round(statistics.median(cold_cpu), 3),
        'fps_cold_search': round(1e3 / statistics.median(cold), 1),
        'cold_search_ms_median_node_threads': round(statistics.median(cold_node), 3),
        'node_threads': node_threads,
        'cold_search_ms_median_serial': round(statistics.median(cold_serial), 3),
        'net_thread': detector.config.net_thread,
        'paper_ms_median': round(statistics.median(paper_ms), 3),
        'paper_cpu_ms_median': round(statistics.median(paper_cpu), 3),
        'ratio_vs_paper_pipeline': round(statistics.median(paper_ms) / statistics.median(ms),
                                         2),
        'ratio_cold_search_vs_paper': round(statistics.median(paper_ms)
                                            / statistics.median(cold), 2),
        'rms_mm': round(float(np.sqrt(np.mean([r['rms_mm'] ** 2 for r in scored]))), 4)
        if scored else None,
        'max_mm': round(max(r['max_mm'] for r in scored), 4) if scored else None,
        'per_scene_max_mm': {k: round(v, 4) for k, v in per_scene_max.items()},
        'end_mm_median': round(statistics.median(r['end_mm'] for r in scored), 3)
        if scored else None,
        'end_mm_max': round(max(r['end_mm'] for r in scored), 3) if scored else None,
        'detection_rate': round(len(scored) / len(positives), 4) if positives else None,
        'false_seams': sum(r['found'] for r in negatives),
        'joint_type_correct': round(float(np.mean([r['joint_ok'] for r in scored])), 4)
        if scored else None,
        'orientation_correct': round(float(np.mean([r['orientation_ok'] for r in scored])), 4)
        if scored else None,
        'paper_detection_rate': round(len(paper_scored) / len(positives), 4)
        if positives else None,
        'paper_rms_mm': round(float(np.sqrt(np.mean(
            [r['paper_rms_mm'] ** 2 for r in paper_scored]))), 3)
        if paper_scored else None,
        'paper_false_seams': sum(r['paper_found'] for r in negatives),
        **(bag_scores(pathlib.Path(args.bags), camera, detector)
           if args.bags and pathlib.Path(args.bags).is_dir() else {}),
        **real_scores(pathlib.Path(args.real), photos, detector, paper),
        **changed,
        **hard,
        'threads': 1,            # every timing but the *_node_threads one
        'note': 'shared 2-core machine with other jobs running: timings are noisy',
    }
    print(json.dumps(summary))


if __name__ == '__main__':
    main()
