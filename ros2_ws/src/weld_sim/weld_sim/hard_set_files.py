"""The hard set on disk: a cache keyed by the rendering code, image and set hashes, writing the
set, and its command line (`make hardset`).

  python -m weld_sim.hard_set_files --out DIR [--seams 200] [--negatives 40] [--seed 12] [--check]
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import pathlib
import sys

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel
from weld_sim import scene_renderer as sr
from weld_sim.errors import SceneError
from weld_sim.hard_scenes import (HARD_SET_SEED, N_NEGATIVES, N_SEAMS, HardFrame, HardSpec,
                                  hard_set, render_hard)


# --------------------------------------------------------------------------------------------
# the set on disk

def source_key() -> str:
    """12 hex digits of the sha256 of the code that renders the set (the hard_scene
    modules, the renderer's pieces, the camera model; as code_text gives it, so that a comment,
    a docstring or the layout may change without a new render): a cache made by other code is
    never read."""
    from weld_perception import camera_model
    from weld_sim import hard_scene_geometry, hard_scene_shading, hard_scenes
    h = hashlib.sha256()
    for module in (hard_scenes, hard_scene_geometry, hard_scene_shading, sr, camera_model):
        h.update(code_text(pathlib.Path(module.__file__).read_text()).encode())
    h.update(f'{cv2.__version__} {np.__version__} {sys.version_info[:2]}'.encode())
    return h.hexdigest()[:12]


def code_text(source: str) -> str:
    """Python source as what it does: its syntax tree (ast.dump, which keeps no comments, line
    numbers or layout) without the docstrings of the module, its classes and functions."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            first = node.body[0] if node.body else None
            if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
                    and isinstance(first.value.value, str)):
                node.body = node.body[1:] or [ast.Pass()]
    return ast.dump(tree)


def cached_render(spec: HardSpec, cache_root: str | pathlib.Path) -> HardFrame:
    """render_hard(spec), kept in cache_root/<source_key()>/ (PNG + JSON, exact values): the
    same bytes and truth as a fresh render, without the seconds a 4K scene takes."""
    folder = pathlib.Path(cache_root) / source_key()
    stem = f'{spec.name}_s{spec.seed}_{spec.width}x{spec.height}{"_clean" if spec.clean else ""}'
    png, meta = folder / f'{stem}.png', folder / f'{stem}.json'
    if png.is_file() and meta.is_file():
        image = cv2.imread(str(png), cv2.IMREAD_COLOR)
        try:
            d = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            d = None
        if image is not None and d is not None and image.shape[:2] == (spec.height, spec.width):
            cam = d['camera']
            camera = CameraModel(width=spec.width, height=spec.height,
                                 camera_matrix=np.array(cam['k']).reshape(3, 3),
                                 distortion=np.array(cam['d']),
                                 rotation=np.array(cam['r']).reshape(3, 3),
                                 translation=np.array(cam['t']), plate_surface_z=0.0,
                                 camera_name='hard_set')
            return HardFrame(image=image, seam_px=np.array(d['seam_px'], float).reshape(-1, 2),
                             line_px=np.array(d['line_px'], float), gap_m=d['gap_m'],
                             gap_px=d['gap_px'], joint_type=d['joint_type'],
                             has_seam=d['has_seam'], kind=spec.kind, name=spec.name,
                             camera=camera, conditions=d['conditions'])
    frame = render_hard(spec)
    folder.mkdir(parents=True, exist_ok=True)
    c = frame.camera
    d = {'seam_px': frame.seam_px.tolist(), 'line_px': frame.line_px.tolist(),
         'gap_m': frame.gap_m, 'gap_px': frame.gap_px, 'joint_type': frame.joint_type,
         'has_seam': frame.has_seam, 'conditions': frame.conditions,
         'camera': {'k': c.camera_matrix.ravel().tolist(), 'd': c.distortion.tolist(),
                    'r': c.rotation.ravel().tolist(), 't': c.translation.tolist()}}
    # written under temporary names and renamed: a reader never sees half a file
    tmp_png, tmp_meta = png.with_suffix('.tmp.png'), meta.with_suffix('.tmp.json')
    cv2.imwrite(str(tmp_png), frame.image)
    tmp_meta.write_text(json.dumps(d))
    tmp_png.replace(png)
    tmp_meta.replace(meta)
    return frame


def image_hash(frame: HardFrame) -> str:
    """sha256 of the image bytes and the ground truth JSON."""
    h = hashlib.sha256(frame.image.tobytes())
    h.update(json.dumps(frame.truth_dict(), sort_keys=True).encode())
    return h.hexdigest()


def write_set(out: pathlib.Path, specs: list[HardSpec], progress: bool = True) -> str:
    """Render specs into out/ (PNG images, truth.jsonl, sha256.txt); return the set's hash."""
    from tqdm import tqdm
    out.mkdir(parents=True, exist_ok=True)
    total = hashlib.sha256()
    lines, hashes = [], []
    for spec in tqdm(specs, desc='hard set', unit='image', disable=not progress):
        frame = render_hard(spec)
        cv2.imwrite(str(out / f'{spec.name}.png'), frame.image)
        truth = frame.truth_dict()
        truth['file'] = f'{spec.name}.png'
        lines.append(json.dumps(truth, sort_keys=True))
        digest = image_hash(frame)
        hashes.append(f'{digest}  {spec.name}')
        total.update(digest.encode())
    (out / 'truth.jsonl').write_text('\n'.join(lines) + '\n')
    (out / 'sha256.txt').write_text('\n'.join(hashes) + f'\n{total.hexdigest()}  SET\n')
    return total.hexdigest()


def set_hash(specs: list[HardSpec], progress: bool = False) -> str:
    """The hash write_set would report, without writing anything."""
    from tqdm import tqdm
    total = hashlib.sha256()
    for spec in tqdm(specs, desc='hashing hard set', unit='image', disable=not progress):
        total.update(image_hash(render_hard(spec)).encode())
    return total.hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m weld_sim.hard_set_files',
        description='Render the seeded hard set (photo-like seams and negatives with ground '
                    'truth) into a folder, or check it regenerates bit for bit.')
    parser.add_argument('--out', type=pathlib.Path, help='folder to write (PNG + truth.jsonl)')
    parser.add_argument('--seams', type=int, default=N_SEAMS, help='scenes with a seam')
    parser.add_argument('--negatives', type=int, default=N_NEGATIVES, help='scenes without')
    parser.add_argument('--seed', type=int, default=HARD_SET_SEED, help='set seed')
    parser.add_argument('--check', action='store_true',
                        help='render twice in this process and compare hashes (and, with '
                             '--out, against its sha256.txt)')
    args = parser.parse_args(argv)
    try:
        specs = hard_set(args.seams, args.negatives, args.seed)
    except SceneError as exc:
        print(f'hard_scenes: error: {exc}', file=sys.stderr)
        return 2
    if args.check:
        first = set_hash(specs, progress=True)
        again = set_hash(specs, progress=True)
        ok = first == again
        if args.out and (args.out / 'sha256.txt').is_file():
            stored = (args.out / 'sha256.txt').read_text().strip().splitlines()[-1].split()[0]
            ok &= stored == first
            print(f'{args.out}/sha256.txt: {stored}')
        print(f'set hash {first} ({"bit for bit" if ok else "DIFFERS"})')
        return 0 if ok else 1
    if not args.out:
        parser.error('give --out DIR or --check')
    digest = write_set(args.out, specs)
    print(f'{len(specs)} images in {args.out}, set hash {digest}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
