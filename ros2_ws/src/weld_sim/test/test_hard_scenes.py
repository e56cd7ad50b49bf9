"""hard_scenes: the seeded hard set's make-up, determinism, and truth that matches the image."""

import dataclasses
import json

import cv2
import numpy as np
import pytest

from weld_sim import hard_scenes as hs
from weld_sim import hard_set_files as hf
from weld_sim.errors import SceneError


@pytest.fixture(scope='module')
def specs():
    return hs.hard_set()


def _small(spec, side=480):
    """The same scene at a small size (the draws do not depend on the size)."""
    w, h = (side, side * 3 // 4) if spec.width >= spec.height else (side * 3 // 4, side)
    return dataclasses.replace(spec, width=w, height=h)


def test_the_set_has_every_kind_size_and_enough_images(specs):
    seams = [s for s in specs if s.has_seam]
    negatives = [s for s in specs if not s.has_seam]
    assert len(seams) >= 200 and len(negatives) >= 40
    assert {s.kind for s in seams} == set(hs.SEAM_KINDS)
    assert {s.kind for s in negatives} == set(hs.NEGATIVE_KINDS)
    for kind in hs.SEAM_KINDS:
        assert sum(s.kind == kind for s in seams) >= 25, kind
    sizes = {(max(s.width, s.height), min(s.width, s.height)) for s in specs}
    assert len(sizes) >= 5
    assert (640, 480) in sizes and max(sizes)[0] >= 3840
    assert [s.index for s in specs] == list(range(len(specs)))
    assert len({s.name for s in specs}) == len(specs)


def test_the_set_list_itself_is_seeded(specs):
    assert hs.hard_set() == specs
    other = hs.hard_set(seed=13)
    assert [(s.kind, s.width) for s in other] != [(s.kind, s.width) for s in specs]


def test_rendering_is_bit_for_bit_and_independent_of_order(specs):
    picks = [_small(specs[i]) for i in (3, 1, 17)]
    first = [hf.image_hash(hs.render_hard(s)) for s in picks]
    again = [hf.image_hash(hs.render_hard(s)) for s in reversed(picks)][::-1]
    assert first == again
    assert len(set(first)) == 3


@pytest.mark.parametrize('kind', hs.KINDS)
def test_each_kind_renders_with_consistent_ground_truth(specs, kind):
    spec = _small(next(s for s in specs if s.kind == kind))
    frame = hs.render_hard(spec)
    assert frame.image.shape == (spec.height, spec.width, 3)
    assert frame.image.dtype == np.uint8
    assert (frame.camera.width, frame.camera.height) == (spec.width, spec.height)
    assert frame.has_seam == spec.has_seam
    truth = frame.truth_dict()
    assert json.loads(json.dumps(truth)) == truth
    if not spec.has_seam:
        assert len(frame.seam_px) == 0 and len(frame.line_px) == 0
        assert frame.joint_type == 0
        return
    u, v = frame.seam_px.T
    assert np.all((u >= 0) & (u <= spec.width - 1) & (v >= 0) & (v <= spec.height - 1))
    np.testing.assert_allclose(frame.line_px, np.concatenate([frame.seam_px[0],
                                                              frame.seam_px[-1]]))
    chord = frame.line_px[2:] - frame.line_px[:2]
    assert np.hypot(*chord) >= hs.MIN_SEAM_FRAC * max(spec.width, spec.height) - 1e-6
    rel = frame.seam_px - frame.line_px[:2]
    dev = np.abs(chord[0] * rel[:, 1] - chord[1] * rel[:, 0]) / np.hypot(*chord)
    assert dev.max() * 1280 / max(spec.width, spec.height) <= hs.STRAIGHT_TOL_PX + 1e-6
    assert frame.joint_type == (2 if kind == 'fillet' else 1)
    if kind == 'butt':
        assert 0.3e-3 <= frame.gap_m <= 3e-3 and frame.gap_px > 0
    if kind in ('touching', 'fillet'):
        assert frame.gap_m == 0.0 and frame.gap_px == 0.0


def test_the_truth_lies_on_the_dark_gap_in_clean_renders(specs):
    """The gap seen in the image is where the truth says: profiles across the truth line of
    clean renders (no noise, blur, JPEG, clutter) have their minimum on it."""
    checked = 0
    offsets = []
    for spec in specs:
        if spec.kind != 'butt' or checked >= 3:
            continue
        frame = hs.render_hard(dataclasses.replace(_small(spec, 800), clean=True))
        if frame.gap_px < 3.0:
            continue
        checked += 1
        gray = cv2.cvtColor(frame.image, cv2.COLOR_BGR2GRAY).astype(np.float32)
        seam = frame.seam_px
        for t in np.linspace(0.25, 0.75, 7):
            i = int(t * (len(seam) - 1))
            tan = seam[min(i + 1, len(seam) - 1)] - seam[max(i - 1, 0)]
            tan /= np.linalg.norm(tan)
            nrm = np.array([-tan[1], tan[0]])
            k = np.linspace(-6, 6, 121)
            pts = (seam[i] + k[:, None] * nrm).astype(np.float32)
            prof = cv2.remap(gray, pts[:, 0:1], pts[:, 1:2], cv2.INTER_LINEAR)[:, 0]
            # centre of the dark gap: the midpoint of the samples below half depth
            dark = prof < (prof.max() + prof.min()) / 2
            if dark.any():
                offsets.append(float(np.mean(k[dark])))
    assert checked == 3
    assert np.median(np.abs(offsets)) < 0.5, offsets
    assert np.mean(np.abs(offsets) < 1.0) >= 0.8, offsets


def test_a_clean_render_is_the_same_scene_without_the_effects(specs):
    spec = _small(next(s for s in specs if s.kind == 'touching'))
    noisy, clean = hs.render_hard(spec), hs.render_hard(dataclasses.replace(spec, clean=True))
    np.testing.assert_allclose(noisy.seam_px, clean.seam_px)
    assert clean.conditions['clean'] and 'jpeg_quality' not in clean.conditions
    assert 'jpeg_quality' in noisy.conditions


def test_the_set_varies_what_real_photos_vary(specs):
    frames = [hs.render_hard(_small(s, 320)) for s in specs[:40]]
    means = [float(f.image.mean()) for f in frames]
    assert min(means) < 40 and max(means) > 140          # dark to bright exposures
    conds = [f.conditions for f in frames]
    assert any(c['jpeg_quality'] == 0 for c in conds) and any(
        0 < c['jpeg_quality'] < 60 for c in conds)
    assert {'perforated', 'white'} <= {c['table'] for c in conds}
    assert any(c.get('torch') or c.get('clamp') for c in conds)
    assert any(c['partial'] for c in conds if 'partial' in c)


def test_bad_specs_are_refused_with_the_value():
    with pytest.raises(SceneError, match='kind'):
        hs.HardSpec(index=0, kind='lap', width=640, height=480)
    with pytest.raises(SceneError, match='10x480'):
        hs.HardSpec(index=0, kind='butt', width=10, height=480)
    with pytest.raises(SceneError, match='-1'):
        hs.hard_set(-1, 4)
    with pytest.raises(SceneError, match="wide gap needs a butt joint, not 'touching'"):
        hs.HardSpec(index=0, kind='touching', width=640, height=480, wide_gap=True)


def test_a_wide_gap_scene_is_the_same_draws_with_a_wider_gap():
    """A wide-gap butt joint (the seam network's training only) draws its gap from 4-12 mm
    and may show it up to WIDE_MAX_GAP_PX_AT_1280; its name says so; the same spec without
    the flag is the hard set's scene, gap 0.3-3 mm."""
    base = hs.HardSpec(index=3, kind='butt', width=640, height=480, seed=1014)
    wide = dataclasses.replace(base, wide_gap=True)
    narrow_frame, wide_frame = hs.render_hard(base), hs.render_hard(wide)
    assert wide.name == 'hard_0003_butt_wide' and base.name == 'hard_0003_butt'
    assert 0.3e-3 <= narrow_frame.gap_m <= 3.0e-3 and 4.0e-3 <= wide_frame.gap_m <= 12.0e-3
    assert wide_frame.gap_px * 1280 / 640 <= hs.WIDE_MAX_GAP_PX_AT_1280
    assert wide_frame.gap_px > narrow_frame.gap_px


def test_command_line_writes_the_set_and_checks_it(tmp_path, capsys):
    assert hf.main(['--out', str(tmp_path), '--seams', '2', '--negatives', '1']) == 0
    lines = (tmp_path / 'truth.jsonl').read_text().splitlines()
    assert len(lines) == 3
    for line in lines:
        truth = json.loads(line)
        image = cv2.imread(str(tmp_path / truth['file']), cv2.IMREAD_COLOR)
        assert image.shape == (truth['height'], truth['width'], 3)
    assert hf.main(['--out', str(tmp_path), '--seams', '2', '--negatives', '1',
                    '--check']) == 0
    assert 'bit for bit' in capsys.readouterr().out


def test_the_cache_gives_the_same_bytes_and_truth(specs, tmp_path):
    spec = _small(next(s for s in specs if s.kind == 'fillet'))
    fresh = hs.render_hard(spec)
    first = hf.cached_render(spec, tmp_path)                 # renders and writes
    again = hf.cached_render(spec, tmp_path)                 # reads
    assert list((tmp_path / hf.source_key()).glob('*.png'))
    for frame in (first, again):
        assert np.array_equal(frame.image, fresh.image)
        np.testing.assert_array_equal(frame.seam_px, fresh.seam_px)
        np.testing.assert_array_equal(frame.line_px, fresh.line_px)
        np.testing.assert_array_equal(frame.camera.camera_matrix, fresh.camera.camera_matrix)
        assert frame.conditions == fresh.conditions and frame.joint_type == fresh.joint_type
    assert hf.image_hash(again) == hf.image_hash(fresh)


def test_the_cache_key_follows_the_code_not_its_comments_or_docstrings():
    code = 'def f(x):\n    """Twice x."""\n    return 2 * x  # doubled\n'
    same = '"""A module."""\n\n\ndef f(x):\n    # twice, as the renderer wants it\n' \
           '    return 2 * (x)\n'
    other = 'def f(x):\n    """Twice x."""\n    return 3 * x\n'
    assert hf.code_text(code) == hf.code_text(same)
    assert hf.code_text(code) != hf.code_text(other)
    assert hf.code_text('def g():\n    """Only a docstring."""\n') == \
        hf.code_text('def g():\n    pass\n')
