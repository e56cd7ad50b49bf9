"""Live scenarios (weld_sim.cell_scenario): loading, the errors, the motion, the ground truth."""

import copy
import pathlib

import numpy as np
import pytest
import yaml

from weld_sim.cell_scenario import (SHIPPED, PlateMotion, ScenarioError, load_scenario,
                                    scenario_dir, scenario_from_dict, shipped_scenario)

SCENARIOS = pathlib.Path(__file__).resolve().parents[1] / 'config' / 'scenarios'


def _data(name='drift_3mm_gap') -> dict:
    return yaml.safe_load((SCENARIOS / f'{name}.yaml').read_text())


@pytest.mark.parametrize('name', SHIPPED)
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(shipped_scenario(name))
    assert scenario.name == name
    assert scenario.scene.layout == 'oblique' and scenario.scene.tack_welds == 0
    assert scenario.camera.width == 1280 and scenario.camera.height == 1024
    seam = scenario.seam_at(0.0)
    assert seam.shape == (41, 3)
    np.testing.assert_allclose(seam[0, :2], scenario.scene.seam_start, atol=1e-9)
    np.testing.assert_allclose(seam[-1, :2], scenario.scene.seam_end, atol=1e-9)
    assert np.all(seam[:, 2] == scenario.plate_surface_z)
    length = np.sum(np.hypot(*np.diff(seam[:, :2], axis=0).T))
    assert 0.160 < length < 0.180                    # ~170 mm, like the standard bags


def test_the_shipped_folder_is_the_one_the_loader_uses():
    assert sorted(p.stem for p in scenario_dir().glob('*.yaml')) == sorted(SHIPPED)
    with pytest.raises(ScenarioError, match="no shipped scenario 'wobble'"):
        shipped_scenario('wobble')


def _error(mutate) -> str:
    data = _data()
    mutate(data)
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(data, 'bad.yaml')
    return str(info.value)


@pytest.mark.parametrize('mutate, expected', [
    (lambda d: d['motion'].update(ramp_time=-1.0), ['bad.yaml', 'motion.ramp_time', '-1.0']),
    (lambda d: d['motion'].update(end_drift=0.05), ['motion.end_drift', '0.05', '0.01']),
    (lambda d: d['motion'].update(gap_opening='big'), ['motion.gap_opening', "'big'"]),
    (lambda d: d['motion'].update(ramp_tim=3.0), ["'ramp_tim'", "did you mean 'ramp_time'"]),
    (lambda d: d.update(motoin={}), ["'motoin'", "did you mean 'motion'"]),
    (lambda d: d['arc'].update(flash_fraction=1.5), ['arc.flash_fraction', '1.5']),
    (lambda d: d['arc'].update(bead_width=0.001), ['arc.bead_width', '0.001', 'narrower']),
    (lambda d: d['torch'].update(light_direction=[0, 0, -1]),
     ['torch.light_direction', 'above']),
    (lambda d: d['torch'].update(nozzle_radius=True), ['torch.nozzle_radius', 'True']),
    (lambda d: d['scene'].update(base='oblong'), ['scene.base', "'oblong'", "'oblique'"]),
    (lambda d: d['scene'].update(layout='t_joint'), ['scene.layout', "'t_joint'", 'butt']),
    (lambda d: d['scene'].update(gap_m=0.01), ['scene', 'gap_m', '0.01']),
    (lambda d: d['scene'].update(seam_start=[0.2]), ['scene.seam_start', '[0.2]']),
    (lambda d: d['scene'].update(tack_welds=3), ['scene.tack_welds', '3', 'tack_welds: 0']),
    (lambda d: d['scene'].update(flash=True), ['scene.flash', 'arc.flash_fraction']),
    (lambda d: d['camera'].update(calibration_file='nowhere.yaml'),
     ['camera.calibration_file', "'nowhere.yaml'", 'nowhere.yaml']),
    (lambda d: d.update(ground_truth_points=1), ['ground_truth_points', '1']),
])
def test_errors_name_the_file_the_key_and_the_value(mutate, expected):
    text = _error(mutate)
    for part in expected:
        assert part in text, text


def test_unreadable_and_malformed_files_are_named(tmp_path):
    with pytest.raises(ScenarioError, match='missing.yaml: cannot be read'):
        load_scenario(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('motion: [1, 2\n')
    with pytest.raises(ScenarioError, match='bad.yaml is not valid YAML'):
        load_scenario(bad)
    bad.write_text('')
    with pytest.raises(ScenarioError, match='the file is empty'):
        load_scenario(bad)


def test_a_relative_calibration_file_is_read_next_to_the_scenario(tmp_path):
    from weld_perception.camera_model import config_dir
    info = yaml.safe_load((config_dir() / 'camera_info.yaml').read_text())
    info['extrinsics'] = yaml.safe_load((config_dir() / 'camera_extrinsics.yaml').read_text())
    (tmp_path / 'cam.yaml').write_text(yaml.safe_dump(info))
    data = _data()
    data['camera'] = {'calibration_file': 'cam.yaml'}
    (tmp_path / 'mine.yaml').write_text(yaml.safe_dump(data))
    scenario = load_scenario(tmp_path / 'mine.yaml')
    assert scenario.camera_file == str(tmp_path / 'cam.yaml')
    assert scenario.camera.fx == 2500.0


def test_the_still_scenario_never_moves():
    scenario = load_scenario(shipped_scenario('still'))
    rest = scenario.seam_at(0.0)
    for t in (0.5, 10.0, 20.0, 500.0):
        assert np.array_equal(scenario.seam_at(t), rest)
        np.testing.assert_allclose(scenario.plate_transforms(t)[:, :, :2],
                                   [np.eye(2), np.eye(2)], atol=0)
        assert not scenario.is_moving(t)
    np.testing.assert_allclose(scenario.gap_at(100.0), scenario.scene.gap_m, rtol=1e-12)


def test_drift_3mm_gap_reaches_its_drifts_at_ramp_time_and_stays():
    scenario = load_scenario(shipped_scenario('drift_3mm_gap'))
    m = scenario.motion
    assert (m.start_drift, m.end_drift, m.gap_opening, m.ramp_time) == \
        (0.0005, 0.003, 0.0008, 20.0)
    assert np.all(scenario.lateral_offset_at(0.0) == 0.0)
    for t in (m.ramp_time, m.ramp_time + 30.0):
        lateral = scenario.lateral_offset_at(t)
        assert lateral[0] == pytest.approx(0.0005, abs=2e-7)
        assert lateral[-1] == pytest.approx(0.003, abs=2e-7)
        np.testing.assert_allclose(lateral, np.linspace(0.0005, 0.003, len(lateral)),
                                   atol=2e-7)                   # a straight joint stays straight
        gap = scenario.gap_at(t)
        assert gap[0] == pytest.approx(0.0008, abs=1e-7)
        assert gap[-1] == pytest.approx(0.0016, abs=1e-7)         # rotated edges: nm off
    half = scenario.lateral_offset_at(m.ramp_time / 2)[-1]
    assert half == pytest.approx(0.0015, abs=1e-7)              # symmetric ramp
    assert scenario.is_moving(5.0) and not scenario.is_moving(0.0)
    assert not scenario.is_moving(m.ramp_time)
    # the seam still runs from the moved start to the moved end, in the weld direction
    seam = scenario.seam_at(m.ramp_time)
    d = np.subtract(scenario.scene.seam_end, scenario.scene.seam_start)
    assert np.all(np.diff(seam[:, :2] @ d) > 0)


def test_the_ramp_is_smooth_and_its_inverse_is_exact():
    m = PlateMotion(end_drift=0.003, ramp_time=20.0, ramp_blend=0.1)
    t = np.linspace(-1.0, 21.0, 2201)
    r = np.array([m.ramp(v) for v in t])
    assert r[0] == 0.0 and r[-1] == 1.0 and np.all(np.diff(r) >= 0)
    assert m.ramp(0.0) == 0.0 and m.ramp(20.0) == 1.0 and m.ramp(10.0) == pytest.approx(0.5)
    rate = np.diff(r) / np.diff(t)
    assert rate[0] == 0.0 and rate[-1] == 0.0
    assert np.max(np.abs(np.diff(rate))) < 1e-3                 # no step in the rate
    assert np.max(rate) == pytest.approx(1.0 / (0.9 * 20.0), rel=1e-3)
    for v in (0.0, 0.3, 1.7, 10.0, 19.5, 20.0):
        assert m.time_at(m.ramp(v)) == pytest.approx(v, abs=1e-9)
    linear = PlateMotion(ramp_time=4.0, ramp_blend=0.0)
    assert linear.ramp(1.0) == 0.25 and linear.time_at(0.25) == 1.0


def test_the_scenario_dict_is_not_changed_by_loading():
    data = _data()
    before = copy.deepcopy(data)
    scenario_from_dict(data, 'x.yaml')
    assert data == before
