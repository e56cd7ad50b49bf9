"""weld-seam: find seams in image files, and calibrate the camera, from the command line.

  weld-seam detect IMAGE... [--calibration FILE] [--overlay OUT.png] [--json] [--paper]
  weld-seam detect VIDEO.mp4 | --sequence IMAGE... [--fps 5] [--redetect-period 300] [--json]
  weld-seam calibrate rectangle IMAGE --dx-mm 100 --dy-mm 60 --dz-mm 500
  weld-seam calibrate checkerboard IMAGE... --cols 9 --rows 6 --square-mm 25 --out info.yaml
  weld-seam calibrate plate --camera-info info.yaml --points refs.yaml --out calibration.yaml

Images of any size and format OpenCV reads; JPEG EXIF orientation is applied (cv2.imread does
it by default), so a phone photo is analysed the way it is shown. A missing, truncated (a JPEG
without its end marker, a PNG without IEND) or undecodable file is an error, never a partial
seam: `detect` reports it for that image (with --json as {"image", "found": false, "error"})
and goes on with the others, and exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys

import cv2
import numpy as np
import yaml
from tqdm import tqdm

from weld_perception.calibration import (calibrate_checkerboard, calibration_report, plate_pose,
                                         rectangle_scale, write_camera_info)
from weld_perception.camera_model import (CameraModel, CameraModelError, load_calibration,
                                          load_camera_model, save_calibration)
from weld_perception.errors import ImageConversionError, PerceptionError
from weld_perception.image_conversion import to_8bit
from weld_perception.overlay import draw_overlay
from weld_perception.paper_pipeline import PaperPipeline
from weld_perception.seam_detector import DetectorConfig, SeamDetector, seam_in_base
from weld_perception.seam_stream import REDETECT_PERIOD, SeamStream
from weld_perception.temporal_filter import TemporalFilter

VIDEO_SUFFIXES = ('.mp4', '.avi', '.mkv', '.mov', '.webm', '.m4v', '.mpg', '.mpeg')


def incomplete_image(data: bytes) -> str:
    """Why an encoded JPEG or PNG file is cut short ('' when complete or another format).

    OpenCV decodes a truncated JPEG without an error (the missing rows come out grey), so a
    file cut in half would give half a seam: a JPEG must end its last scan (SOS) with the
    end-of-image marker (FF D9; an EXIF thumbnail has its own, before the main image's SOS),
    a PNG must have its IEND chunk.
    """
    if data[:2] == b'\xff\xd8':
        if data.rfind(b'\xff\xd9') < data.rfind(b'\xff\xda'):
            return 'JPEG file is truncated (no end-of-image marker after the last scan)'
    elif data[:8] == b'\x89PNG\r\n\x1a\n':
        if b'IEND' not in data[-64:]:
            return 'PNG file is truncated (no IEND chunk)'
    return ''


def _imread_8bit(path: str) -> np.ndarray | None:
    """cv2.imread as bgr8 with EXIF orientation applied (IMREAD_UNCHANGED would not apply it),
    16-bit pixels to 8 by their bit depth (image_conversion.to_8bit); None when OpenCV cannot
    decode the file.

    :raises ImageConversionError: another pixel type
    """
    image = cv2.imread(path, cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH)   # 16-bit stays 16-bit
    return None if image is None else to_8bit(image)


def read_image(path: str) -> np.ndarray:
    """A bgr8 image from a file, EXIF orientation applied, 16-bit pixels to 8 by their bit
    depth (image_conversion.to_8bit); PerceptionError when unreadable, truncated, corrupt or
    of another pixel type."""
    try:
        data = pathlib.Path(path).read_bytes()
    except OSError as exc:
        raise PerceptionError(f'{path}: cannot read the file ({exc.strerror})') from None
    problem = incomplete_image(data)
    if problem:
        raise PerceptionError(f'{path}: {problem}')
    try:
        image = _imread_8bit(path)
    except ImageConversionError as exc:
        raise PerceptionError(f'{path}: {exc}') from None
    if image is None:
        raise PerceptionError(f'{path}: cannot decode the image (corrupt, or not a format '
                              'OpenCV reads)')
    return image


def _overlay_path(pattern: str, image_path: str, count: int) -> pathlib.Path:
    out = pathlib.Path(pattern)
    if count == 1:
        return out
    return out.with_name(f'{out.stem}_{pathlib.Path(image_path).stem}{out.suffix or ".png"}')


def is_video(path: str) -> bool:
    """A video file is read frame by frame (by its name's suffix)."""
    return pathlib.Path(path).suffix.lower() in VIDEO_SUFFIXES


def stream_frames(paths: list[str], fps: float):
    """(path, frame index, stamp [s], image or None, error) of every frame, in order: each
    video frame by frame (stamps from the video), each image as the next frame (1 / fps)."""
    index = 0
    for path in paths:
        if is_video(path):
            cap = cv2.VideoCapture(path)
            if not cap.isOpened():
                yield path, index, index / fps, None, f'{path}: cannot open the video'
                continue
            try:
                while True:
                    ok, image = cap.read()
                    if not ok:
                        break
                    stamp = cap.get(cv2.CAP_PROP_POS_MSEC) / 1e3
                    yield path, index, stamp, image, ''
                    index += 1
            finally:
                cap.release()
            continue
        try:
            yield path, index, index / fps, read_image(path), ''
        except PerceptionError as exc:
            yield path, index, index / fps, None, str(exc)
        index += 1


def stream_command(args, detector, camera) -> int:
    """A video or an image sequence of one still scene, as the node runs it (seam_stream)."""
    if not args.fps > 0:
        raise PerceptionError(f'--fps {args.fps}: must be > 0 Hz')
    try:
        stream = SeamStream(detector, redetect_period=args.redetect_period, window=args.window)
    except ValueError as exc:                # a bad --redetect-period or --window, named
        raise PerceptionError(str(exc)) from None
    failures = 0
    frames = 0
    for path, index, stamp, image, error in stream_frames(args.images, args.fps):
        if image is None:
            print(json.dumps({'image': path, 'frame': index, 'found': False, 'error': error})
                  if args.json else f'{path} frame {index}: error: {error}')
            failures += 1
            continue
        frames += 1
        step = stream.feed(image, stamp, camera)
        result = step.result
        record = {'image': path, 'frame': index, 'stamp_s': round(stamp, 6),
                  'action': step.action, 'rejected': step.rejected, 'held': step.filtered.held,
                  'width': image.shape[1], 'height': image.shape[0]}
        record.update(result.to_dict())
        record['frames_used'] = step.filtered.frames_used
        if step.camera is not None and result.found:
            points, gap_m = seam_in_base(result, step.camera)
            record['points_base_m'] = [[round(float(v), 6) for v in p] for p in points]
            record['gap_m'] = round(gap_m, 7)
            record['stability_m'] = round(step.filtered.stability_m, 9)
        if step.note:
            record['note'] = step.note
        if args.json:
            print(json.dumps(record))
        elif result.found:
            e = record['endpoints_px']
            print(f'{path} frame {index} ({step.outcome}): seam from ({e[0]:.1f}, {e[1]:.1f}) '
                  f'to ({e[2]:.1f}, {e[3]:.1f}) px, confidence {result.confidence:.2f}, '
                  f'{step.filtered.frames_used} frames'
                  + (f', stability {record["stability_m"] * 1e3:.3f} mm'
                     if 'stability_m' in record else ''))
        else:
            print(f'{path} frame {index} ({step.outcome}): no seam: {result.reason}')
    if not args.json:
        c = stream.counts
        print(f'{frames} frames: {c["searched"]} searched, {c["tracked"]} tracked, '
              f'{c["redetected"]} re-detected, {c["refused"]} refused, {c["rejected"]} '
              f'rejected as outliers, {c["held"]} held')
    return 1 if failures else 0


def detect_command(args) -> int:
    camera = None
    if args.calibration:
        camera = load_calibration(args.calibration)
    detector = PaperPipeline() if args.paper else SeamDetector(DetectorConfig(
        polarity=args.polarity, max_gap_px=args.max_gap_px))
    if args.sequence or any(is_video(p) for p in args.images):
        return stream_command(args, detector, camera)
    failures = 0
    for path in args.images:
        try:
            image = read_image(path)
        except PerceptionError as exc:
            print(json.dumps({'image': path, 'found': False, 'error': str(exc)}) if args.json
                  else f'{path}: error: {exc}')
            failures += 1
            continue
        result = detector.detect(image)
        record = {'image': path, 'width': image.shape[1], 'height': image.shape[0]}
        record.update(result.to_dict())
        if camera is not None and result.found:
            cam = camera
            if (cam.width, cam.height) != (image.shape[1], image.shape[0]):
                record['note'] = (f'calibration is for {cam.width}x{cam.height}; metric values '
                                  f'not given for a {image.shape[1]}x{image.shape[0]} image')
            else:
                points, gap_m = seam_in_base(result, cam)
                record['points_base_m'] = [[round(float(v), 6) for v in p] for p in points]
                record['gap_m'] = round(gap_m, 7)
                record['length_m'] = round(float(np.sum(np.linalg.norm(
                    np.diff(points, axis=0), axis=1))), 6)
        if args.overlay:
            out = _overlay_path(args.overlay, path, len(args.images))
            cv2.imwrite(str(out), draw_overlay(image, result))
            record['overlay'] = str(out)
        if args.json:
            print(json.dumps(record))
        elif result.found:
            e = record['endpoints_px']
            print(f'{path}: seam {record["orientation"]} {record["joint_type"]} from '
                  f'({e[0]:.1f}, {e[1]:.1f}) to ({e[2]:.1f}, {e[3]:.1f}) px, gap '
                  f'{result.gap_px:.2f} px'
                  + (f' = {record["gap_m"] * 1e3:.2f} mm' if 'gap_m' in record else '')
                  + f', confidence {result.confidence:.2f}')
        else:
            print(f'{path}: no seam: {result.reason}')
    return 1 if failures else 0


def rectangle_command(args) -> int:
    scale = rectangle_scale(read_image(args.image), args.dx_mm / 1e3, args.dy_mm / 1e3,
                            args.dz_mm / 1e3)
    print(json.dumps({'mm_per_px_x': scale.metres_per_px_x * 1e3,
                      'mm_per_px_y': scale.metres_per_px_y * 1e3,
                      'mm_per_px': scale.metres_per_px * 1e3,
                      'side_px': list(scale.side_px), 'focal_px': scale.focal_px,
                      'corners_px': scale.corners_px.round(2).tolist()}))
    return 0


def inner_corner_count(text: str) -> int:
    """argparse type: a checkerboard's inner corners along one side, a whole number >= 3."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a whole number') from None
    if value < 3:
        raise argparse.ArgumentTypeError(
            f'{value} inner corners: need at least 3 (count the inner corners, where four '
            'squares meet, not the squares)')
    return value


def positive_mm(text: str) -> float:
    """argparse type: a length [mm] that is a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f'{text!r} mm: need a positive finite length')
    return value


def check_output_path(out: str) -> None:
    """Refuse an output file that cannot be written, before any work is done.

    :raises PerceptionError: the folder is missing or not writable, or out is a folder
    """
    path = pathlib.Path(out)
    folder = path.parent if str(path.parent) else pathlib.Path('.')
    if path.is_dir():
        raise PerceptionError(f'--out {out}: is a folder; give the camera_info YAML file name')
    if not folder.is_dir():
        raise PerceptionError(f'--out {out}: folder {folder} does not exist')
    if not os.access(folder, os.W_OK | os.X_OK) or (path.exists()
                                                    and not os.access(path, os.W_OK)):
        raise PerceptionError(f'--out {out}: cannot write there (permission denied)')


def read_images(paths: list[str], progress: bool) -> list[np.ndarray]:
    """All images, or PerceptionError naming every file that cannot be read."""
    images, bad = [], []
    for path in tqdm(paths, desc='reading images', unit='image', disable=not progress,
                     leave=False):
        if not os.path.isfile(path):
            bad.append(f'{path} (no such file)')
            continue
        try:
            image = _imread_8bit(path)
        except ImageConversionError as exc:
            bad.append(f'{path} ({exc})')
            continue
        if image is None:
            bad.append(f'{path} (not an image OpenCV reads)')
        images.append(image)
    if bad:
        raise PerceptionError(f'cannot read {len(bad)} of {len(paths)} images: '
                              f'{", ".join(bad)}')
    return images


def checkerboard_table(result, out: str) -> str:
    """The per-view table and summary the checkerboard command prints."""
    width = max([len('image')] + [len(v.name) for v in result.views])
    lines = [f'{"image":<{width}}  {"status":<9}  {"RMS px":>7}  {"spacing px":>10}  '
             f'{"window px":>9}']
    for v in result.views:
        rms = '-' if not np.isfinite(v.rms_px) else f'{v.rms_px:.3f}'
        spacing = '-' if not np.isfinite(v.spacing_px) else f'{v.spacing_px:.1f}'
        window = '-' if v.status == 'not_found' else str(2 * v.half_window_px + 1)
        note = (f'  (was {v.dropped_rms_px:.3f} px when dropped)' if v.status == 'dropped'
                else '')
        lines.append(f'{v.name:<{width}}  {v.status:<9}  {rms:>7}  {spacing:>10}  '
                     f'{window:>9}{note}')
    k = result.camera_matrix
    lines += [f'{result.views_used} of {len(result.views)} views used, RMS '
              f'{result.rms_px:.3f} px; dropped: {", ".join(result.dropped_names) or "none"}'
              f' (rule: {result.outlier_rule}); board not found: '
              f'{", ".join(result.not_found_names) or "none"}',
              f'fx {k[0, 0]:.1f} fy {k[1, 1]:.1f} cx {k[0, 2]:.1f} cy {k[1, 2]:.1f} px, '
              f'{result.width}x{result.height}; written to {out}']
    return '\n'.join(lines)


def checkerboard_command(args) -> int:
    check_output_path(args.out)
    progress = sys.stderr.isatty()
    images = read_images(args.images, progress)
    result = calibrate_checkerboard(images, (args.cols, args.rows), args.square_mm / 1e3,
                                    names=args.images, progress=progress)
    write_camera_info(args.out, result, args.camera_name)
    if args.json:
        record = {'out': args.out, 'camera_matrix': result.camera_matrix.round(3).tolist(),
                  'distortion': result.distortion.round(5).tolist()}
        record.update(calibration_report(result))
        print(json.dumps(record))
    else:
        print(checkerboard_table(result, args.out))
    return 0


def plate_command(args) -> int:
    intr = load_camera_model(camera_info=args.camera_info)
    refs = yaml.safe_load(pathlib.Path(args.points).read_text())
    try:
        pixels = np.array([r['pixel'] for r in refs['points']], float)
        base = np.array([r['base'] for r in refs['points']], float)
    except (KeyError, TypeError) as exc:
        raise PerceptionError(f'{args.points}: expected points: [{{pixel: [u, v], base: [x, y, '
                              f'z]}}, ...] ({exc})') from None
    pose = plate_pose(pixels, base, intr.camera_matrix, intr.distortion)
    model = CameraModel(width=intr.width, height=intr.height,
                        camera_matrix=intr.camera_matrix, distortion=intr.distortion,
                        rotation=pose.rotation, translation=pose.translation,
                        plate_surface_z=float(np.mean(base[:, 2])),
                        camera_name=intr.camera_name)
    save_calibration(model, args.out, comment=f'plate pose from {len(pixels)} reference '
                     f'points: RMS {pose.rms_px:.3f} px, {pose.rms_m * 1e3:.3f} mm on the plate')
    print(json.dumps({'out': args.out, 'rms_px': pose.rms_px, 'rms_mm': pose.rms_m * 1e3,
                      'translation_m': pose.translation.round(6).tolist()}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='weld-seam', description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split('\n\n', 1)[1])
    sub = parser.add_subparsers(dest='command', required=True)
    d = sub.add_parser(
        'detect', help='find the seam in image files',
        description='Find the seam in each image; one line (or JSON object) per image. The '
                    "confidence is the detector's P(right) that the line is the joint; the "
                    "stack plans only seams at or above anfis_ik's min_confidence (0.5 by "
                    'default).',
        epilog='Exit status: 0 when every image was read (found or not), 1 when any image was '
               'missing, truncated (a JPEG without its end-of-image marker, a PNG without '
               'IEND) or undecodable: such an image is reported as an error (with --json '
               '{"image", "found": false, "error"}), never as a partial seam; 2 on a bad '
               'calibration file.')
    d.add_argument('images', nargs='+', metavar='IMAGE', help='image files (any size)')
    d.add_argument('--calibration', metavar='FILE',
                   help='calibration file (camera_info YAML + extrinsics): adds the seam in '
                        'base_link [m] and the gap [m]')
    d.add_argument('--overlay', metavar='OUT.png',
                   help='write the annotated image here (OUT_<image>.png for several)')
    d.add_argument('--json', action='store_true', help='one JSON object per image')
    d.add_argument('--paper', action='store_true',
                   help="use the paper's pipeline (the baseline) instead of the detector")
    d.add_argument('--polarity', choices=['dark', 'bright'], default='dark',
                   help='dark gap (default) or bright bead')
    d.add_argument('--max-gap-px', type=float, default=20.0,
                   help='widest gap expected [px at the image size] (default 20)')
    d.add_argument('--sequence', action='store_true',
                   help='the images are consecutive frames of one still scene: run them as the '
                        'node does (search, track, re-detect, temporal filter), one line per '
                        'frame with what was done (a video file always runs this way)')
    d.add_argument('--fps', type=float, default=5.0,
                   help='frame rate of an image sequence [Hz] for the stamps (default 5)')
    d.add_argument('--redetect-period', type=int, default=REDETECT_PERIOD,
                   help='frames between full searches while tracking [frames] (default '
                        f'{REDETECT_PERIOD})')
    d.add_argument('--window', type=int, default=TemporalFilter().window,
                   help='detections combined by the temporal filter [frames] (default '
                        f'{TemporalFilter().window})')
    d.set_defaults(func=detect_command)
    c = sub.add_parser('calibrate', help='camera calibration').add_subparsers(
        dest='method', required=True)
    r = c.add_parser('rectangle', help="the paper's method: mm per pixel from a rectangle of "
                     'known size at a known distance')
    r.add_argument('image')
    r.add_argument('--dx-mm', type=float, required=True, help='rectangle length [mm]')
    r.add_argument('--dy-mm', type=float, required=True, help='rectangle width [mm]')
    r.add_argument('--dz-mm', type=float, required=True,
                   help='distance from the camera to the rectangle [mm]')
    r.set_defaults(func=rectangle_command)
    k = c.add_parser(
        'checkerboard', help='intrinsics and distortion from checkerboard images',
        description='Intrinsics and plumb_bob distortion from views of a flat checkerboard. '
        "Corners are refined with a window scaled to each view's corner spacing; each view's "
        'reprojection error is printed and written into the output; a view whose RMS is above '
        'max(3 x the median view RMS, 0.3 px) is dropped (worst first, by name) and the camera '
        'calibrated again. All images must have one size.')
    k.add_argument('images', nargs='+', metavar='IMAGE', help='checkerboard views, one size')
    k.add_argument('--cols', type=inner_corner_count, required=True,
                   help='inner corners per row (where four squares meet; >= 3)')
    k.add_argument('--rows', type=inner_corner_count, required=True,
                   help='inner corners per column (>= 3)')
    k.add_argument('--square-mm', type=positive_mm, required=True,
                   help='side of one square [mm], > 0')
    k.add_argument('--out', required=True, metavar='INFO.yaml',
                   help='camera_info YAML to write (its folder must exist); also holds the '
                        'per-view errors under checkerboard_calibration')
    k.add_argument('--camera-name', default='weld_camera', help='camera_name in the file')
    k.add_argument('--json', action='store_true',
                   help='print one JSON object (intrinsics, per-view errors) instead of the table')
    k.set_defaults(func=checkerboard_command)
    p = c.add_parser('plate', help='camera pose over base_link from reference points on the '
                     'plate; writes the calibration file')
    p.add_argument('--camera-info', required=True, help='camera_info YAML (intrinsics)')
    p.add_argument('--points', required=True,
                   help='YAML: points: [{pixel: [u, v], base: [x, y, z]}, ...] (px, m)')
    p.add_argument('--out', required=True, help='calibration file to write')
    p.set_defaults(func=plate_command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (PerceptionError, CameraModelError, OSError) as exc:
        print(f'weld-seam: error: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
