"""arm_model: the arm file, its validation, the servo tick mapping, the plate plane."""

import math

import numpy as np
import pytest
import yaml

from weld_geometry.arm_model import (ARM_FILE_ENV, JointSpec, arm_from_dict, default_arm_file,
                                     load_arm)
from weld_geometry.errors import ArmFileError, GeometryError


@pytest.fixture(scope='module')
def arm():
    return load_arm()


def test_default_file_is_this_package_and_env_overrides(tmp_path, monkeypatch, arm):
    monkeypatch.delenv(ARM_FILE_ENV, raising=False)
    assert default_arm_file().parts[-3:] == ('weld_geometry', 'config', 'arm.yaml')
    copy = tmp_path / 'arm.yaml'
    data = yaml.safe_load(open(arm.source))
    data['dh']['a2'] = 0.25
    copy.write_text(yaml.safe_dump(data))
    monkeypatch.setenv(ARM_FILE_ENV, str(copy))
    assert default_arm_file() == copy
    assert load_arm().a2 == 0.25 and load_arm().source == str(copy)


def test_bad_arm_file_names_the_value(tmp_path, arm):
    data = yaml.safe_load(open(arm.source))
    data['joints'][1]['max_velocity'] = -2.0
    with pytest.raises(ArmFileError, match=r'joints\[1\]\.max_velocity = -2\.0'):
        arm_from_dict(data)
    data = yaml.safe_load(open(arm.source))
    data['home_position'] = [0.0, 3.0, 0.0]
    with pytest.raises(ArmFileError, match=r'home_position\[1\] = 3\.0'):
        arm_from_dict(data)
    data = yaml.safe_load(open(arm.source))
    data['joints'][2]['servo_id'] = 1
    with pytest.raises(ArmFileError, match='must differ'):
        arm_from_dict(data)
    with pytest.raises(ArmFileError, match='cannot read arm file'):
        load_arm(tmp_path / 'missing.yaml')
    (tmp_path / 'bad.yaml').write_text('dh: [')
    with pytest.raises(ArmFileError, match='not valid YAML'):
        load_arm(tmp_path / 'bad.yaml')
    assert issubclass(ArmFileError, GeometryError)


def test_default_arm_limits_fit_the_servo_position_range(arm):
    """Every joint's range maps into 0..4095 ticks (XM430 position mode, no wrap-around)."""
    for j in arm.joints:
        assert j.ticks_per_revolution == arm.ticks_per_revolution == 4096
        ticks = [j.zero_offset_ticks + j.direction * v / j.rad_per_tick
                 for v in (j.min_position, j.max_position)]
        assert 0 <= min(ticks) and max(ticks) <= arm.ticks_per_revolution - 1, j.name
        assert j.tick_limits() == (round(min(ticks)), round(max(ticks)))
        assert j.max_velocity <= 4.8   # XM430-W350 no-load speed at 12 V [rad/s]


def test_ticks_round_trip_within_half_a_tick(arm):
    q = np.random.default_rng(0).uniform(arm.lower_limits, arm.upper_limits, (100, 3))
    back = arm.from_ticks(arm.to_ticks(q))
    assert np.max(np.abs(back - q)) <= arm.rad_per_tick / 2 + 1e-12
    assert np.array_equal(arm.to_ticks(np.zeros(3)), [j.zero_offset_ticks for j in arm.joints])
    per_joint = [[j.to_ticks(v) for j, v in zip(arm.joints, row)] for row in q]
    assert np.array_equal(arm.to_ticks(q), per_joint)
    j = arm.joints[0]
    assert j.to_rad(j.to_ticks(0.7)) == pytest.approx(0.7, abs=j.rad_per_tick / 2)


def test_a_reversed_servo_counts_down(arm):
    data = yaml.safe_load(open(arm.source))
    data['joints'][0]['direction'] = -1
    rev = arm_from_dict(data)
    j = rev.joints[0]
    assert j.to_ticks(0.1) < j.zero_offset_ticks < j.to_ticks(-0.1)
    assert j.to_rad(j.to_ticks(0.1)) == pytest.approx(0.1, abs=j.rad_per_tick / 2)
    lo, hi = j.tick_limits()
    assert lo < hi and lo == j.to_ticks(j.max_position)
    assert rev.from_ticks(rev.to_ticks([0.1, 0.0, 0.0]))[0] == pytest.approx(0.1, abs=1e-3)


def test_plate_surface_is_checked_against_the_arm_file(arm):
    arm.check_plate_surface_z(arm.plate_surface_z + 5e-7, 'calib.yaml')
    with pytest.raises(ArmFileError, match=r'calib\.yaml: plate_surface_z = 0\.002 m .*arm\.yaml'):
        arm.check_plate_surface_z(arm.plate_surface_z + 0.002, 'calib.yaml')
    with pytest.raises(ArmFileError, match='nan'):
        arm.check_plate_surface_z(float('nan'), 'calib.yaml')


def test_geometry_hash_changes_with_the_links(arm):
    data = yaml.safe_load(open(arm.source))
    data['dh']['a3'] = 0.221
    assert arm_from_dict(data).geometry_hash() != arm.geometry_hash()
    assert arm_from_dict(yaml.safe_load(open(arm.source))).geometry_hash() == arm.geometry_hash()


def test_tick_mapping_uses_offset_and_direction():
    """(Moved from weld_driver's servo bus tests: the mapping is the arm model's.)"""
    j = JointSpec('j', 1, 1024, -1, -1.0, 1.0, 2.0, 8.0, ticks_per_revolution=4096)
    assert j.to_ticks(0.0) == 1024
    assert j.to_ticks(math.pi / 2) == 0
    assert j.to_rad(0) == pytest.approx(math.pi / 2)
    assert j.to_rad(j.to_ticks(0.7)) == pytest.approx(0.7, abs=j.rad_per_tick)
    lo, hi = j.tick_limits()              # direction -1 swaps the limits
    assert lo == j.to_ticks(1.0) and hi == j.to_ticks(-1.0)
