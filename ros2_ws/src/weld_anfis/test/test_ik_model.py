"""ANFIS inverse kinematics: training data, model file, geometry check, solver, seams, trainer."""

import dataclasses
import json

import numpy as np
import pytest

from weld_anfis import ik_model
from weld_anfis.errors import ModelFileError, TrainingError
from weld_anfis.ik_model import (AnfisIK, IKModel, TrainConfig, Volume, default_model_file,
                                 solve_seam, train_ik_model, training_data)
from weld_anfis.train import main as train_main
from weld_geometry.arm_model import load_arm
from weld_geometry.errors import GeometryError
from weld_geometry.forward_kinematics import forward_position
from weld_kinematics.kinematics import inverse_position

TINY = TrainConfig(n_mfs=(3, 3, 2), grid=(9, 9, 3), n_check=200, epochs=2)


@pytest.fixture(scope='module')
def arm():
    return load_arm()


@pytest.fixture(scope='module')
def tiny(arm):
    return train_ik_model(arm, TINY)


@pytest.fixture(scope='module')
def default_model(arm):
    return IKModel.load(default_model_file(), arm)


def held_out(arm, n=5000, seed=99):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(*arm.workspace_x, n), rng.uniform(*arm.workspace_y, n),
                     np.full(n, arm.torch_z)], axis=-1)


def test_training_data_are_forward_kinematics_pairs_of_one_branch(arm):
    vol = Volume.from_arm(arm, 0.01, 0.005)
    p, q = training_data(arm, vol, (5, 5, 3))
    assert p.shape == q.shape == (75, 3)
    assert np.array_equal(p, forward_position(arm, q))
    assert np.all(q[:, 2] < 0)          # elbow up: theta3 <= 0 everywhere
    assert np.all(vol.contains(p, 1e-12))


def test_training_volume_that_the_arm_cannot_reach_is_refused(arm):
    far = dataclasses.replace(arm, workspace_x=(0.30, 0.60))
    with pytest.raises(TrainingError, match='out of reach'):
        train_ik_model(far, TINY)


def test_tiny_model_learns_and_records_its_history(arm, tiny):
    hist = tiny.training['history']
    assert [h['joint'] for h in hist] == arm.joint_names
    assert all(len(h['train_rmse_rad']) == TINY.epochs for h in hist)
    q_ref = inverse_position(arm, held_out(arm)).q
    assert np.sqrt(np.mean((tiny.predict(held_out(arm)) - q_ref) ** 2)) < 2e-3


def test_save_load_round_trip_is_exact(arm, tiny, tmp_path):
    path = tiny.save(tmp_path / 'tiny.anfis.json')
    again = IKModel.load(path, arm)
    p = held_out(arm, 500)
    assert np.array_equal(again.predict(p), tiny.predict(p))
    assert again.volume == tiny.volume
    assert again.geometry_hash == arm.geometry_hash()
    data = json.loads(path.read_text())
    assert data['format_version'] == ik_model.FORMAT_VERSION
    assert data['arm']['geometry'] == arm.geometry()


def test_model_for_another_geometry_is_refused(arm, tiny, tmp_path):
    path = tiny.save(tmp_path / 'tiny.anfis.json')
    other = dataclasses.replace(arm, a2=0.25)
    with pytest.raises(ModelFileError, match=r"a2: model 0.22 vs arm 0.25.*retrain"):
        IKModel.load(path, other)
    with pytest.raises(ModelFileError, match='trained for arm'):
        AnfisIK(tiny, dataclasses.replace(arm, elbow='down'))


def test_other_versions_and_damaged_files_are_refused(tiny, tmp_path):
    data = tiny.to_dict()
    data['format_version'] = 99
    (tmp_path / 'v99.json').write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match='format_version 99'):
        IKModel.load(tmp_path / 'v99.json')
    (tmp_path / 'bad.json').write_text('{"format": "weld_anfis/ik_model", "format_version": 1}')
    with pytest.raises(ModelFileError, match='damaged'):
        IKModel.load(tmp_path / 'bad.json')
    (tmp_path / 'nojson.json').write_text('not json')
    with pytest.raises(ModelFileError, match='not JSON'):
        IKModel.load(tmp_path / 'nojson.json')
    with pytest.raises(ModelFileError, match='cannot read'):
        IKModel.load(tmp_path / 'missing.json')


def test_committed_default_model_is_accurate(arm, default_model):
    """The paper's claim and ours: ANFIS alone within microns, refined to rounding."""
    p = held_out(arm)
    ik = AnfisIK(default_model, arm)
    alone = ik.solve(p, refine_steps=0)
    assert alone.solver == 'anfis' and alone.all_ok
    assert np.sqrt(np.mean(alone.position_error ** 2)) < 2e-6     # 0.002 mm
    assert np.max(alone.position_error) < 3e-5                     # 0.03 mm
    refined = ik.solve(p, refine_steps=2)
    assert refined.solver == 'anfis+dls(2)'
    assert np.max(refined.position_error) < 1e-12
    assert np.allclose(forward_position(arm, refined.q), p, atol=1e-12)


def test_points_outside_the_volume_or_reach_are_refused_with_coordinates(arm, default_model):
    ik = AnfisIK(default_model, arm)
    p = np.array([[0.25, 0.0, arm.torch_z],          # fine
                  [0.50, 0.0, arm.torch_z],          # outside the volume (and reach)
                  [0.25, 0.0, 0.20],                 # above the trained slab
                  [np.nan, 0.0, 0.0]])
    sol = ik.solve(p)
    assert sol.success.tolist() == [True, False, False, False]
    assert sol.reason[0] == ''
    assert sol.reason[1].startswith('point 1 (0.5000, 0.0000, 0.0150) m: outside the trained')
    assert '0.2000) m: outside the trained volume' in sol.reason[2]
    assert sol.kind[3] == ik_model.NOT_FINITE
    with pytest.raises(ValueError, match='refine_steps = -1'):
        ik.solve(p, -1)


def test_reach_is_checked_even_inside_a_generous_volume(arm, default_model):
    wide = dataclasses.replace(default_model, volume=Volume((-1.0, -1.0, -1.0), (1, 1, 1)))
    sol = AnfisIK(wide, arm).solve(np.array([[0.6, 0.0, 0.1]]))
    assert sol.kind == [ik_model.OUT_OF_REACH]
    assert '(0.6000, 0.0000, 0.1000) m: out of reach' in sol.reason[0]


def test_solve_seam_refuses_a_bad_spacing_or_seam_by_name(arm, default_model):
    """The resampling itself is weld_geometry.polyline's (tested there)."""
    ik = AnfisIK(default_model, arm)
    pts = np.array([[0.20, 0.0, arm.plate_surface_z], [0.25, 0.0, arm.plate_surface_z]])
    with pytest.raises(GeometryError, match='spacing = 0'):
        solve_seam(ik, pts, 0, 0, 1e-3)
    with pytest.raises(GeometryError, match='seam point 1'):
        solve_seam(ik, np.array([[0.2, 0, 0], [np.inf, 0, 0]]), 0.001, 0, 1e-3)
    with pytest.raises(GeometryError, match=r'seam has shape \(2, 2\)'):
        solve_seam(ik, pts[:, :2], 0.001, 0, 1e-3)


def test_solve_seam_raises_to_the_torch_and_refuses_bad_seams(arm, default_model):
    ik = AnfisIK(default_model, arm)
    seam = np.array([[0.16, -0.10, arm.plate_surface_z], [0.34, 0.10, arm.plate_surface_z]])
    sol = solve_seam(ik, seam, 0.001, 2, 1e-6)
    assert sol.ok, sol.reason
    assert sol.targets.shape[0] == int(np.ceil(np.linalg.norm(seam[1] - seam[0]) / 0.001)) + 1
    assert np.allclose(sol.targets[:, 2], arm.torch_z)
    assert np.allclose(forward_position(arm, sol.q), sol.targets, atol=1e-12)
    out = solve_seam(ik, np.array([[0.16, 0.0, 0.0], [0.40, 0.0, 0.0]]), 0.001, 2, 1e-6)
    assert not out.ok and out.category == ik_model.OUTSIDE_VOLUME
    assert 'first: point 201 (0.3610, 0.0000, 0.0150) m: outside the trained volume' in out.reason
    strict = solve_seam(ik, seam, 0.001, 0, 1e-9)   # pure ANFIS is not within a nanometre
    assert not strict.ok and strict.category == ik_model.MAX_ERROR
    assert 'exceeds max_position_error' in strict.reason


def test_trainer_writes_model_report_and_figure(tmp_path, capsys):
    out = tmp_path / 'm.anfis.json'
    code = train_main(['--out', str(out), '--mfs', '2', '2', '2', '--grid', '5', '5', '2',
                       '--epochs', '2', '--n-check', '50'])
    assert code == 0
    model = IKModel.load(out, load_arm())
    report = json.loads((tmp_path / 'm.report.json').read_text())
    assert report['final']['cartesian_rmse_m'] > 0
    assert len(report['epochs'][0]['check_rmse_rad']) == 2
    assert report['geometry_hash'] == model.geometry_hash
    assert (tmp_path / 'm.report.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'held-out' in capsys.readouterr().out


def test_trainer_names_a_bad_setting(tmp_path, capsys):
    assert train_main(['--out', str(tmp_path / 'x.json'), '--epochs', '0']) == 2
    assert 'epochs = 0' in capsys.readouterr().err
