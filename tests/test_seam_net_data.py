"""training/seam_net_data.py: the seam network's training scenes, inputs and targets."""

import importlib.util
import pathlib
import time

import numpy as np
import pytest

from weld_perception.seam_net import NET_SIDE, net_input

_SPEC = importlib.util.spec_from_file_location(
    'seam_net_data', pathlib.Path(__file__).resolve().parent.parent / 'training'
    / 'seam_net_data.py')
data = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(data)


def test_the_target_is_a_ridge_on_the_seam_in_input_pixels():
    # a seam along v = 400.5 (full px) of a 1280 px wide image: input row (400.5 + 0.5) / 4 - 0.5
    seam = np.array([[100.0, 400.5], [1100.0, 400.5]])
    t = data.target_map((256, 320), seam, 4.0)
    assert t.dtype == np.uint8 and t.shape == (256, 320)
    column = t[:, 160].astype(float)
    assert abs(int(np.argmax(column)) - 99.75) <= 0.5 and column.max() >= 200
    assert column[95] < 10 and column[105] < 10                 # a ridge a pixel or two wide
    assert t[:, 10].max() == 0                                  # past the seam's end
    assert not data.target_map((240, 320), None, 1.0).any()


def test_the_data_file_holds_the_detectors_input_and_a_target_per_scene(tmp_path):
    out = tmp_path / 'd.npz'
    assert data.main(['--out', str(out), '--seams', '2', '--negatives', '1',
                      '--standard-frames', '1', '--wide-gaps', '1', '--jobs', '1']) == 0
    d = np.load(out)
    kinds = list(d['kinds'])
    assert len(kinds) == 3 + 9 + 1 and kinds[-2] == 'standard_empty_table'
    assert kinds[-1] == 'butt_wide' and d['t00012'].max() > 200   # after the standard frames
    for i in range(len(kinds)):
        x, t = d[f'x{i:05d}'], d[f't{i:05d}']
        assert x.dtype == np.float16 and t.shape == x.shape and max(x.shape) <= NET_SIDE
    assert d['t00002'].max() == 0 and d['t00000'].max() > 200    # a negative, a seam
    # the same preprocessing as the detector's
    from weld_sim import hard_scenes as hs
    frame = hs.render_hard(hs.hard_set(2, 1, seed=data.TRAIN_SEED)[0])
    assert np.allclose(d['x00000'], net_input(frame.image)[0].astype(np.float16))


def test_the_same_arguments_write_the_same_bytes(tmp_path):
    args = ['--seams', '1', '--negatives', '0', '--standard-frames', '0', '--wide-gaps', '0',
            '--jobs', '1']
    first, second = tmp_path / 'a.npz', tmp_path / 'b.npz'
    assert data.main(['--out', str(first), *args]) == 0
    time.sleep(2.1)                       # an entry dated when written would differ
    assert data.main(['--out', str(second), *args]) == 0
    assert first.read_bytes() == second.read_bytes()
    d = np.load(first)
    assert list(d['kinds']) == ['butt'] and int(d['seed']) == data.TRAIN_SEED
    assert d['x00000'].dtype == np.float16 and d['t00000'].max() > 200


def test_the_hard_sets_seed_and_bad_counts_are_refused(tmp_path, capsys):
    from weld_sim.hard_scenes import HARD_SET_SEED
    with pytest.raises(SystemExit) as exc:
        data.main(['--out', str(tmp_path / 'x.npz'), '--seed', str(HARD_SET_SEED)])
    assert exc.value.code == 2 and 'is the hard set' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        data.main(['--out', str(tmp_path / 'x.npz'), '--seams', '0'])
    with pytest.raises(SystemExit):
        data.main(['--out', str(tmp_path / 'x.npz'), '--wide-gaps', '-1'])
    assert '--wide-gaps -1' in capsys.readouterr().err
    assert not (tmp_path / 'x.npz').exists()
