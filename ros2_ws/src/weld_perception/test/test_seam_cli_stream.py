"""weld-seam detect on a video or an image sequence: the node's policy (seam_stream), per frame."""

import dataclasses
import json

import cv2
import numpy as np
import pytest

from weld_perception.camera_model import load_camera_model, save_calibration
from weld_perception.seam_cli import main
from weld_sim import scene_renderer as sr


@pytest.fixture(scope='module')
def frames():
    spec = dataclasses.replace(sr.scene_by_name('oblique'), n_frames=4)
    return [sr.render_frame(spec, i) for i in range(4)]


@pytest.fixture
def calibration(tmp_path):
    return str(save_calibration(load_camera_model(), tmp_path / 'calibration.yaml'))


def _records(capsys):
    return [json.loads(line) for line in capsys.readouterr().out.splitlines()
            if line.startswith('{')]


def _end_error_m(record, truth):
    pts = np.array(record['points_base_m'])[[0, -1], :2]
    t = truth[[0, -1], :2]
    return min(np.abs(pts - t).max(), np.abs(pts - t[::-1]).max())


def test_an_image_sequence_is_searched_once_then_tracked(tmp_path, capsys, frames,
                                                         calibration):
    paths = []
    for f in frames:
        paths.append(str(tmp_path / f'frame_{f.frame_index}.png'))
        cv2.imwrite(paths[-1], f.image)
    assert main(['detect', '--sequence', '--json', '--calibration', calibration,
                 '--window', '3', *paths]) == 0
    recs = _records(capsys)
    assert [r['action'] for r in recs] == ['searched', 'tracked', 'tracked', 'tracked']
    assert [r['frame'] for r in recs] == [0, 1, 2, 3]
    assert [r['stamp_s'] for r in recs] == pytest.approx([0.0, 0.2, 0.4, 0.6])
    assert all(r['found'] for r in recs) and recs[-1]['frames_used'] == 3
    assert _end_error_m(recs[-1], frames[0].seam_base) < 3e-3
    assert recs[-1]['stability_m'] < 0.05e-3


def test_a_video_file_runs_as_a_stream(tmp_path, capsys, frames):
    video = tmp_path / 'scene.avi'
    h, w = frames[0].image.shape[:2]
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*'MJPG'), 5.0, (w, h))
    if not writer.isOpened():
        pytest.skip('this OpenCV cannot write MJPG AVI files')
    for f in frames:
        writer.write(f.image)
    writer.release()
    assert main(['detect', str(video), '--redetect-period', '2']) == 0
    out = capsys.readouterr().out.splitlines()
    assert '(searched)' in out[0] and '(tracked)' in out[1] and '(redetected)' in out[2]
    assert out[-1].startswith('4 frames: 1 searched, 2 tracked, 1 re-detected'), out[-1]


def test_frames_the_calibration_does_not_fit_are_refused(tmp_path, capsys, frames,
                                                         calibration):
    good = tmp_path / 'good.png'
    odd = tmp_path / 'odd.png'
    cv2.imwrite(str(good), frames[0].image)
    cv2.imwrite(str(odd), cv2.resize(frames[0].image, (900, 700)))
    assert main(['detect', '--sequence', '--json', '--calibration', calibration,
                 str(good), str(odd), str(good)]) == 0
    recs = _records(capsys)
    assert [r['action'] for r in recs] == ['searched', 'refused', 'searched']
    assert not recs[1]['found'] and '900x700' in recs[1]['reason']


def test_a_missing_frame_is_an_error_and_the_rest_go_on(tmp_path, capsys, frames):
    good = tmp_path / 'good.png'
    cv2.imwrite(str(good), frames[0].image)
    assert main(['detect', '--sequence', '--json', str(good), str(tmp_path / 'no.png'),
                 str(good)]) == 1
    recs = _records(capsys)
    assert 'error' in recs[1] and recs[1]['frame'] == 1
    assert recs[2]['found'] and recs[2]['action'] == 'tracked'


def test_bad_stream_settings_exit_2_with_the_value(tmp_path, capsys, frames):
    good = tmp_path / 'good.png'
    cv2.imwrite(str(good), frames[0].image)
    assert main(['detect', '--sequence', '--fps', '0', str(good)]) == 2
    assert '--fps 0' in capsys.readouterr().err
    assert main(['detect', '--sequence', '--redetect-period', '0', str(good)]) == 2
    assert 'redetect_period 0' in capsys.readouterr().err
