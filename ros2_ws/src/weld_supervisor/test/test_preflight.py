"""Pre-flight checks: every refusal names what to change, before any process starts."""

from __future__ import annotations

import pytest

from weld_supervisor.errors import StackError
from weld_supervisor.options import StackOptions
from weld_supervisor.preflight import preflight


def test_hardware_needs_both_ports():
    with pytest.raises(StackError, match='--hardware needs --port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0'))
    with pytest.raises(StackError, match='--hardware needs --torch-port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0',
                               port='/dev/ttyUSB0'))


def test_a_missing_bag_or_params_file_is_named(tmp_path):
    with pytest.raises(StackError, match=r'nope.mcap: no such file \(bundled bags are in /b\)'):
        preflight(StackOptions(bag=tmp_path / 'nope.mcap'), bundled_bags='/b')
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    with pytest.raises(StackError, match='--params .*p.yaml: no such file'):
        preflight(StackOptions(bag=bag, params=tmp_path / 'p.yaml'))


def test_the_bundled_files_pass(tmp_path):
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    preflight(StackOptions(bag=bag, report=tmp_path / 'report'))


@pytest.mark.parametrize('content, match', [
    (None, 'does not exist'),
    ('image_width: 1280\n', 'missing image_height'),
    ('{{{', 'not valid YAML')])
def test_a_bad_seam_detector_calibration_file_is_named(tmp_path, content, match):
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    calibration = tmp_path / 'calibration.yaml'
    if content is not None:
        calibration.write_text(content)
    params = tmp_path / 'p.yaml'
    params.write_text('seam_detector:\n  ros__parameters:\n'
                      f"    calibration_file: '{calibration}'\n")
    with pytest.raises(StackError, match=f'--params {params}: seam_detector calibration_file: '
                       f'.*{calibration}.*{match}'):
        preflight(StackOptions(bag=bag, params=params))


def test_a_good_calibration_file_in_params_passes(tmp_path):
    from weld_perception.camera_model import load_camera_model, save_calibration
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    calibration = save_calibration(load_camera_model(), tmp_path / 'calibration.yaml')
    params = tmp_path / 'p.yaml'
    params.write_text(f"/**:\n  ros__parameters:\n    calibration_file: '{calibration}'\n")
    preflight(StackOptions(bag=bag, params=params))


def test_a_calibration_on_another_plate_plane_is_refused_naming_both(tmp_path):
    import dataclasses
    from weld_perception.camera_model import load_camera_model, save_calibration
    bag = tmp_path / 'a.mcap'
    bag.write_bytes(b'')
    camera = dataclasses.replace(load_camera_model(), plate_surface_z=0.002)
    calibration = save_calibration(camera, tmp_path / 'calibration.yaml')
    params = tmp_path / 'p.yaml'
    params.write_text(f"/**:\n  ros__parameters:\n    calibration_file: '{calibration}'\n")
    with pytest.raises(StackError, match=r'plate_surface_z = 0\.002 m does not match the arm '
                       r'file .*arm\.yaml \(0\.0 m\), which owns it'):
        preflight(StackOptions(bag=bag, params=params))
