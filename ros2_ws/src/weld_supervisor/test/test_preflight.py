"""Pre-flight checks: every refusal names what to change, before any process starts."""

from __future__ import annotations

import pathlib

import pytest

from weld_supervisor.errors import StackError
from weld_supervisor.options import StackOptions
from weld_supervisor.preflight import check_camera_bag, preflight

BAG = pathlib.Path(__file__).resolve().parents[4] / 'bags' / 'horizontal.mcap'


def test_hardware_needs_both_ports():
    with pytest.raises(StackError, match='--hardware needs --port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0'))
    with pytest.raises(StackError, match='--hardware needs --torch-port'):
        preflight(StackOptions(sim=False, hardware=True, camera='/dev/video0',
                               port='/dev/ttyUSB0'))


def test_a_missing_bag_or_params_file_is_named(tmp_path):
    with pytest.raises(StackError, match=r'nope.mcap: no such file \(bundled bags are in /b\)'):
        preflight(StackOptions(bag=tmp_path / 'nope.mcap'), bundled_bags='/b')
    bag = BAG
    with pytest.raises(StackError, match='--params .*p.yaml: no such file'):
        preflight(StackOptions(bag=bag, params=tmp_path / 'p.yaml'))


def test_the_bundled_files_pass(tmp_path):
    bag = BAG
    preflight(StackOptions(bag=bag, report=tmp_path / 'report'))


@pytest.mark.parametrize('content, match', [
    (None, 'does not exist'),
    ('image_width: 1280\n', 'missing image_height'),
    ('{{{', 'not valid YAML')])
def test_a_bad_seam_detector_calibration_file_is_named(tmp_path, content, match):
    bag = BAG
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
    bag = BAG
    calibration = save_calibration(load_camera_model(), tmp_path / 'calibration.yaml')
    params = tmp_path / 'p.yaml'
    params.write_text(f"/**:\n  ros__parameters:\n    calibration_file: '{calibration}'\n")
    preflight(StackOptions(bag=bag, params=params))


def test_a_calibration_on_another_plate_plane_is_refused_naming_both(tmp_path):
    import dataclasses
    from weld_perception.camera_model import load_camera_model, save_calibration
    bag = BAG
    camera = dataclasses.replace(load_camera_model(), plate_surface_z=0.002)
    calibration = save_calibration(camera, tmp_path / 'calibration.yaml')
    params = tmp_path / 'p.yaml'
    params.write_text(f"/**:\n  ros__parameters:\n    calibration_file: '{calibration}'\n")
    with pytest.raises(StackError, match=r'plate_surface_z = 0\.002 m does not match the arm '
                       r'file .*arm\.yaml \(0\.0 m\), which owns it'):
        preflight(StackOptions(bag=bag, params=params))


SCENARIOS = pathlib.Path(__file__).resolve().parents[2] / 'weld_sim' / 'config' / 'scenarios'


def test_a_shipped_scenario_passes_and_a_broken_or_foreign_one_is_refused_by_name(tmp_path):
    import dataclasses

    import numpy as np
    from weld_perception.camera_model import load_camera_model, save_calibration
    preflight(StackOptions(scenario=SCENARIOS / 'drift_3mm_gap.yaml'))
    with pytest.raises(StackError, match='--scenario .*nowhere.yaml: no such file'):
        preflight(StackOptions(scenario=tmp_path / 'nowhere.yaml'))
    text = (SCENARIOS / 'drift_3mm_gap.yaml').read_text()
    broken = tmp_path / 'broken.yaml'
    broken.write_text(text.replace('ramp_time: 20.0', 'ramp_time: -3.0'))
    with pytest.raises(StackError, match='ramp_time'):
        preflight(StackOptions(scenario=broken))
    # rendered through a camera 4 px off the detector's: refused, naming what to do
    base = load_camera_model()
    k = np.array(base.camera_matrix, float)
    k[0, 2] += 4.0
    other = save_calibration(dataclasses.replace(base, camera_matrix=k), tmp_path / 'cam.yaml')
    foreign = tmp_path / 'foreign.yaml'
    foreign.write_text(text.replace("calibration_file: ''", f"calibration_file: '{other}'"))
    with pytest.raises(StackError, match=r'px from the camera seam_detector uses .* same '
                                         'calibration_file'):
        preflight(StackOptions(scenario=foreign))


def test_the_domain_check_wait_is_3_s_or_the_environment_s_and_a_bad_one_is_named(
        monkeypatch):
    from weld_supervisor.preflight import DISCOVERY_WAIT_S, discovery_wait
    monkeypatch.delenv('WELD_STACK_DOMAIN_CHECK_S', raising=False)
    assert discovery_wait() == DISCOVERY_WAIT_S == 3.0
    monkeypatch.setenv('WELD_STACK_DOMAIN_CHECK_S', '0.5')
    assert discovery_wait() == 0.5
    for bad in ('soon', '-1', 'nan', '100'):
        monkeypatch.setenv('WELD_STACK_DOMAIN_CHECK_S', bad)
        with pytest.raises(StackError, match=f"WELD_STACK_DOMAIN_CHECK_S='{bad}'"):
            preflight(StackOptions(bag=BAG))


def test_a_report_folder_that_cannot_be_written_is_refused_at_start(tmp_path):
    from weld_supervisor.preflight import check_output_paths
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    with pytest.raises(StackError, match='--report .*a_file: is a file, not a folder'):
        check_output_paths(StackOptions(report=blocker))
    with pytest.raises(StackError, match='--report .*a_file/r: cannot write into'):
        check_output_paths(StackOptions(report=blocker / 'r'))
    check_output_paths(StackOptions(report=tmp_path / 'new' / 'report'))
    assert (tmp_path / 'new' / 'report').is_dir()
    assert not list((tmp_path / 'new' / 'report').iterdir())      # the probe is gone


def test_a_recording_overwrites_nothing_unless_told_and_never_the_played_bag(tmp_path):
    from weld_supervisor.preflight import check_output_paths
    bag = tmp_path / 'played.mcap'
    bag.write_bytes(b'bag')
    old = tmp_path / 'old.mcap'
    old.write_bytes(b'old')
    check_output_paths(StackOptions(bag=bag, record=tmp_path / 'new.mcap'))
    with pytest.raises(StackError, match='old.mcap: exists; .* --overwrite'):
        check_output_paths(StackOptions(bag=bag, record=old))
    check_output_paths(StackOptions(bag=bag, record=old, overwrite=True))
    for overwrite in (False, True):
        with pytest.raises(StackError, match='is the bag being played'):
            check_output_paths(StackOptions(bag=bag, record=tmp_path / '.' / 'played.mcap',
                                            overwrite=overwrite))
    with pytest.raises(StackError, match='is a folder'):
        check_output_paths(StackOptions(bag=bag, record=tmp_path))
    assert bag.read_bytes() == b'bag' and old.read_bytes() == b'old'


def test_a_bag_that_cannot_feed_the_detector_is_refused(tmp_path):
    """camera_info but no images, or images that do not decode: refused before start, not
    a run that waits for a seam until its timeout."""
    import weld_bags
    from sensor_msgs.msg import CameraInfo, CompressedImage
    check_camera_bag(BAG)                                   # a bundled bag is usable
    info_only = tmp_path / 'info_only.mcap'
    with weld_bags.BagWriter(info_only) as w:
        w.add_topic('/camera/camera_info', 'sensor_msgs/msg/CameraInfo')
        w.write_message('/camera/camera_info', CameraInfo(width=1280, height=1024), 1)
    with pytest.raises(StackError, match='no camera images in it .*/camera/camera_info'):
        check_camera_bag(info_only)
    broken = tmp_path / 'broken.mcap'
    with weld_bags.BagWriter(broken) as w:
        w.add_topic('/camera/image_raw/compressed', 'sensor_msgs/msg/CompressedImage')
        for k in range(3):
            w.write_message('/camera/image_raw/compressed',
                            CompressedImage(format='jpeg', data=b'not a jpeg'), k + 1)
    with pytest.raises(StackError, match='none of its first 5 camera images is usable'):
        check_camera_bag(broken)
    with pytest.raises(StackError, match='not an MCAP file'):
        check_camera_bag(pathlib.Path(__file__))


def test_nodes_already_in_the_domain_are_found_by_name(ros_context):
    import rclpy
    from weld_supervisor.preflight import nodes_already_running
    other = rclpy.Context()
    rclpy.init(context=other)
    try:
        stray = rclpy.create_node('stray_planner_probe', context=other)
        found = nodes_already_running(ros_context.node, {'stray_planner_probe', 'not_there'},
                                      wait=5.0)
        assert found == ['stray_planner_probe']
        assert nodes_already_running(ros_context.node, {'not_there'}, wait=0.3) == []
        stray.destroy_node()
    finally:
        other.try_shutdown()
