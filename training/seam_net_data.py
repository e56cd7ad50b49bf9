"""Render the seam network's training scenes and write its inputs and targets (one .npz).

Runs in the stack's environment (the renderer is weld_sim's):

  tools/env.sh python training/seam_net_data.py --out out/seam_net/data.npz [--seams 1200]
      [--negatives 240] [--seed 1012] [--standard-frames 30] [--wide-gaps 240] [--jobs 2]

The scenes are weld_sim.hard_scenes' photo-like ones (butt, touching, fillet and pipe joints
and negatives, 640x480 to 4K) from a seed of their own: the hard set the benchmark scores
(seed hard_scenes.HARD_SET_SEED) is never trained on, and the seed is refused. Besides them,
frames of scene_renderer's standard scenes (the bags' world: clean gaps, a T joint, a curve,
flash, a marker line on one plate, an empty table), from frame 100 on, and butt joints with
wide gaps (hard_scenes ``wide_gap``: 4-12 mm, up to 5 % of the long side, what a camera close
to the plates shows of a gap; seed WIDE_SEED; the hard set has none). Each image is
given to weld_perception.seam_net.net_input, the detector's own preprocessing; the target is
exp(-d^2 / (2 sigma^2)) of the distance d [input px] to the visible seam (0 everywhere on a
negative). Same arguments, same bytes.
"""

from __future__ import annotations

import argparse
import multiprocessing
import pathlib
import sys

import cv2
import numpy as np
from tqdm import tqdm

from weld_perception.seam_net import net_input
from weld_sim import hard_scenes as hs
from weld_sim import scene_renderer as sr

TRAIN_SEED = 1012
WIDE_SEED = 1014            # the wide-gap scenes' (not the hard set's 12 nor the fitting 1013)
WIDE_GAPS = 240             # wide-gap butt scenes
STANDARD_FRAMES = 30        # frames of each standard scene (scene_renderer: the bags' world)
STANDARD_FIRST_FRAME = 100  # the tests use the first frames; these start later
TARGET_SIGMA_PX = 1.0       # [input px] width of the target ridge along the seam
_SUPER = 4                  # the seam is drawn at this many times the input's resolution


def target_map(shape: tuple[int, int], seam_px: np.ndarray, factor: float) -> np.ndarray:
    """uint8 (H, W): 255 x exp(-d^2 / 2 sigma^2), d the distance to the seam polyline (given
    in full-image px) in input px; zeros without a seam."""
    h, w = shape
    if seam_px is None or len(seam_px) < 2:
        return np.zeros(shape, np.uint8)
    pts = (np.asarray(seam_px, float) + 0.5) / factor - 0.5          # input px, centres kept
    canvas = np.full((h * _SUPER, w * _SUPER), 255, np.uint8)
    q = np.round((pts + 0.5) * _SUPER - 0.5).astype(np.int32)
    cv2.polylines(canvas, [q.reshape(-1, 1, 2)], False, 0, 1, cv2.LINE_8)
    d = cv2.distanceTransform(canvas, cv2.DIST_L2, 5) / _SUPER
    d = cv2.resize(d, (w, h), interpolation=cv2.INTER_AREA)
    return np.round(255.0 * np.exp(-0.5 * (d / TARGET_SIGMA_PX) ** 2)).astype(np.uint8)


def sample(job: tuple) -> tuple[int, np.ndarray, np.ndarray, str]:
    """(index, input float16, target uint8, kind) of one training scene: job is (index,
    HardSpec) or (index, standard scene name, frame index)."""
    if len(job) == 2:
        index, spec = job
        frame, kind = hs.render_hard(spec), spec.kind + ('_wide' if spec.wide_gap else '')
    else:
        index, name, frame_index = job
        spec = next(s for s in sr.standard_scenes() if s.name == name)
        frame, kind = sr.render_frame(spec, frame_index), f'standard_{name}'
    x, factor = net_input(frame.image)
    t = target_map(x.shape, frame.seam_px if frame.has_seam else None, factor)
    return index, x.astype(np.float16), t, kind


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', required=True, help='the .npz file to write')
    parser.add_argument('--seams', type=int, default=1200, help='scenes with a seam')
    parser.add_argument('--negatives', type=int, default=240, help='scenes without one')
    parser.add_argument('--seed', type=int, default=TRAIN_SEED,
                        help=f'scene seed (not the hard set\'s {hs.HARD_SET_SEED})')
    parser.add_argument('--standard-frames', type=int, default=STANDARD_FRAMES,
                        help='frames of each of the renderer\'s standard scenes (the bags\' '
                             f'world, negatives included), from frame {STANDARD_FIRST_FRAME} on')
    parser.add_argument('--wide-gaps', type=int, default=WIDE_GAPS,
                        help=f'butt joints with a wide gap (4-12 mm), seed {WIDE_SEED}')
    parser.add_argument('--jobs', type=int, default=2, help='rendering processes')
    args = parser.parse_args(argv)
    if args.seed == hs.HARD_SET_SEED:
        parser.error(f'--seed {args.seed} is the hard set\'s: the benchmark would score the '
                     'network on the scenes it was trained on')
    if args.seams < 1 or min(args.negatives, args.standard_frames, args.wide_gaps) < 0 \
            or args.jobs < 1:
        parser.error(f'--seams {args.seams} must be >= 1, --negatives {args.negatives}, '
                     f'--standard-frames {args.standard_frames} and --wide-gaps '
                     f'{args.wide_gaps} >= 0, --jobs {args.jobs} >= 1')
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jobs = list(enumerate(hs.hard_set(args.seams, args.negatives, seed=args.seed)))
    jobs += [(len(jobs) + i * args.standard_frames + k, spec.name, STANDARD_FIRST_FRAME + k)
             for i, spec in enumerate(sr.standard_scenes()) for k in range(args.standard_frames)]
    jobs += [(len(jobs) + i, spec)
             for i, spec in enumerate(hs.wide_gap_set(args.wide_gaps, WIDE_SEED))]
    arrays, kinds = {}, []
    pool = multiprocessing.Pool(args.jobs) if args.jobs > 1 else None
    try:
        samples = pool.imap(sample, jobs, chunksize=2) if pool else map(sample, jobs)
        for index, x, t, kind in tqdm(samples, total=len(jobs), desc='training scenes',
                                      unit='scene'):
            arrays[f'x{index:05d}'] = x
            arrays[f't{index:05d}'] = t
            kinds.append(kind)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    np.savez(out, kinds=np.array(kinds), seed=np.int64(args.seed), **arrays)
    print(f'{len(jobs)} scenes (seed {args.seed}, {args.standard_frames} frames of each '
          f'standard scene) -> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
