"""Benchmark of weld_perception's seam detector against the paper's pipeline, same frames.

Frames: the renderer's standard scenes (1280 x 1024, the paper's camera size), FRAMES per scene
(--frames), processed as the node does on a still scene: a full search (coarse pyramid search +
full-resolution refinement) on a scene's first frame, then tracking (profiles along the last
seam only; a full search again by itself when the seam is no longer confirmed). Per frame the
detector, a full search on the same frame (cold) and the straight implementation of the paper's
sequence (PaperPipeline) are timed (median of --repeat runs, wall clock and process CPU time,
one OpenCV thread: one core), and scored against the exact ground truth on the plate in
base_link (seam_metrics: centreline error across the joint, end-point error). Then every frame
of the recorded bags in bags/ (JPEG) is scored the same way (bag_* keys), and both detectors
are scored on the labelled real photographs in ../shared/real_seams beside the repository when
it is there (real_* and paper_real_* keys; "real_set": "absent" otherwise). The last line is
one JSON object.

  tools/env.sh python bench/perception.py [--frames 4] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import time

import cv2
import numpy as np
from tqdm import tqdm

from weld_sim import scene_renderer as sr
from weld_perception.camera_model import load_camera_model
from weld_perception.paper_pipeline import PaperPipeline
from weld_perception.seam_detector import SeamDetector
from weld_perception.seam_metrics import seam_error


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
    /ground_truth/seam: as a stream (search, then tracking) and frame by frame (cold)."""
    from weld_perception.image_conversion import compressed_to_array, image_to_array
    from weld_bags import BagReader
    out = dict(bag_frames=0, bag_positive_frames=0, bag_found_stream=0, bag_found_cold=0,
               bag_false_seams_stream=0, bag_false_seams_cold=0)
    rms, mx, ends, ends_cold, mx_cold = [], [], [], [], []
    for path in tqdm(sorted(bag_dir.glob('*.mcap')), desc='bags', unit='bag'):
        images, truth = {}, {}
        for m, msg in BagReader(path).read_messages():
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            if m.topic == '/camera/image_raw/compressed':
                images[stamp] = compressed_to_array(msg)
            elif m.topic == '/camera/image_raw':
                images[stamp] = image_to_array(msg)
            elif m.topic == '/ground_truth/seam':
                truth[stamp] = msg
        prior = None
        for stamp in sorted(images):
            gt = truth.get(stamp)
            if gt is None:
                continue
            image = images[stamp]
            stream = detector.detect(image) if prior is None else detector.track(image, prior)
            prior = stream if stream.found else None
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
        bag_detection_rate=round(out.pop('bag_found_stream') / pos, 4),
        bag_detection_rate_cold=round(out.pop('bag_found_cold') / pos, 4),
        bag_rms_mm=round(float(np.sqrt(np.mean(np.square(rms)))), 4) if rms else None,
        bag_max_mm=round(max(mx), 4) if mx else None,
        bag_max_mm_cold=round(max(mx_cold), 4) if mx_cold else None,
        bag_end_mm_max=round(max(ends), 3) if ends else None,
        bag_end_mm_p95_cold=round(float(np.percentile(ends_cold, 95)), 3) if ends_cold
        else None)
    return out


def line_error_px(endpoints: np.ndarray, label: list) -> tuple[float, float]:
    """Largest distance [px] of the two labelled points from the detected line, and the angle
    between them [deg] (the rule of ../shared/real_seams/score.py)."""
    x1, y1, x2, y2 = (float(v) for v in endpoints)
    n = max(float(np.hypot(x2 - x1, y2 - y1)), 1e-9)
    dist = max(abs((x2 - x1) * (y1 - py) - (x1 - px) * (y2 - y1)) / n
               for px, py in ((label[0], label[1]), (label[2], label[3])))
    ang = np.degrees(np.arctan2(y2 - y1, x2 - x1) - np.arctan2(label[3] - label[1],
                                                                label[2] - label[0]))
    return dist, float(abs((ang + 90.0) % 180.0 - 90.0))


def real_scores(real_dir: pathlib.Path, detector, paper) -> dict:
    """Both detectors on the labelled real photographs (../shared/real_seams, not in the repo):
    a positive is detected when both labelled points are within 5 px (at a 1280 px long side)
    of the detected line and the direction within 5 deg; a false seam is one found on a
    negative. Median error over the positives found; the confident answers' precision."""
    labels_file = real_dir / 'labels.json'
    if not labels_file.is_file():
        return {'real_set': 'absent'}
    labels = json.loads(labels_file.read_text())['images']
    out = {'real_set': str(real_dir.resolve()), 'real_images': len(labels)}
    for key, det in (('real', detector), ('paper_real', paper)):
        ok, errors, false_seams, confident, times = 0, [], 0, [], []
        for lab in labels:
            image = cv2.imread(str(real_dir / lab['file']), cv2.IMREAD_COLOR)
            result, wall, _ = timed(lambda: det.detect(image), 1)
            times.append(wall)
            if not lab['seam_present']:
                false_seams += int(result.found)
                continue
            right = False
            if result.found:
                dist, dang = line_error_px(result.endpoints_px, lab['line_px'])
                errors.append(dist)
                right = dist <= 5.0 * max(image.shape[:2]) / 1280.0 and dang <= 5.0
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
    return out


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
    args = parser.parse_args()
    cv2.setNumThreads(1)
    camera = load_camera_model()
    detector, paper = SeamDetector(), PaperPipeline()
    rows = []
    jobs = [(spec, i) for spec in sr.standard_scenes() for i in range(args.frames)]
    prior = None
    for spec, index in tqdm(jobs, desc='frames', unit='frame'):
        frame = sr.render_frame(spec, index)
        if index == 0:
            prior = None
        # As the node runs on a still scene: a full search on a scene's first frame, then
        # tracking along the previous frame's seam (falls back to a full search by itself).
        if prior is None:
            ours, t_ours, c_ours = timed(lambda: detector.detect(frame.image), args.repeat)
            cold = (t_ours, c_ours)
        else:
            p = prior
            ours, t_ours, c_ours = timed(lambda: detector.track(frame.image, p), args.repeat)
            _, t_cold, c_cold = timed(lambda: detector.detect(frame.image),
                                      max(1, args.repeat // 2))
            cold = (t_cold, c_cold)
        prior = ours if ours.found else None
        base, t_paper, c_paper = timed(lambda: paper.detect(frame.image),
                                       max(1, args.repeat // 2))
        row = dict(scene=spec.name, frame=index, flash=frame.flash, has_seam=frame.has_seam,
                   ms=t_ours * 1e3, cpu_ms=c_ours * 1e3, cold_ms=cold[0] * 1e3,
                   cold_cpu_ms=cold[1] * 1e3, paper_ms=t_paper * 1e3,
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
    positives = [r for r in rows if r['has_seam']]
    negatives = [r for r in rows if not r['has_seam']]
    scored = [r for r in positives if 'rms_mm' in r]
    paper_scored = [r for r in positives if 'paper_rms_mm' in r]
    ms = [r['ms'] for r in rows]
    cpu = [r['cpu_ms'] for r in rows]
    cold = [r['cold_ms'] for r in rows]
    cold_cpu = [r['cold_cpu_ms'] for r in rows]
    paper_ms = [r['paper_ms'] for r in rows]
    paper_cpu = [r['paper_cpu_ms'] for r in rows]
    per_scene_max = {}
    for r in scored:
        per_scene_max[r['scene']] = max(per_scene_max.get(r['scene'], 0.0), r['max_mm'])
    summary = {
        'frames': len(rows), 'image_size': [camera.width, camera.height],
        'mode': 'stream: full search on the first frame of a scene, then tracking',
        'fps': round(1e3 / statistics.median(ms), 1),
        'ms_median': round(statistics.median(ms), 3),
        'ms_mean': round(statistics.mean(ms), 3),
        'ms_p95': round(float(np.percentile(ms, 95)), 3),
        'fps_cpu': round(1e3 / statistics.median(cpu), 1),
        'cpu_ms_median': round(statistics.median(cpu), 3),
        'cold_search_ms_median': round(statistics.median(cold), 3),
        'cold_search_cpu_ms_median': round(statistics.median(cold_cpu), 3),
        'fps_cold_search': round(1e3 / statistics.median(cold), 1),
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
        'paper_rms_mm': round(float(np.sqrt(np.mean([r['paper_rms_mm'] ** 2
                                                      for r in paper_scored]))), 3)
        if paper_scored else None,
        'paper_false_seams': sum(r['paper_found'] for r in negatives),
        **(bag_scores(pathlib.Path(args.bags), camera, detector)
           if args.bags and pathlib.Path(args.bags).is_dir() else {}),
        **real_scores(pathlib.Path(args.real), detector, paper),
        'threads': 1,
        'note': 'shared 2-core machine with other jobs running: timings are noisy',
    }
    print(json.dumps(summary))


if __name__ == '__main__':
    main()
