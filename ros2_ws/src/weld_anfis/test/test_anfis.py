"""The ANFIS core: layers, least squares, the premise gradient, step-size rule, training."""

import math

import numpy as np
import pytest

from weld_anfis import anfis
from weld_anfis.errors import AnfisError, TrainingError


def two_mf_model(mf_type='gauss'):
    """One input on [-1, 1] (so u = x), MFs centred at -1 and +1 of width 1.

    Consequents f1 = 2 u + 1 and f2 = -u + 3.
    """
    model = anfis.grid_partition([-1.0], [1.0], [2], mf_type, width_factor=0.5)
    model.consequents = np.array([[2.0, 1.0], [-1.0, 3.0]])
    return model


def test_forward_pass_by_hand():
    model = two_mf_model()
    assert model.widths[0].tolist() == [1.0, 1.0]
    # At x = 0 both MFs grade exp(-1/2): equal weights, y = (f1 + f2) / 2 = (1 + 3) / 2.
    assert model.predict(np.array([[0.0]]))[0] == pytest.approx(2.0, abs=1e-15)
    # At x = 1: mu1 = exp(-2), mu2 = 1; f1 = 3, f2 = 2.
    w1 = math.exp(-2.0) / (1.0 + math.exp(-2.0))
    assert model.predict(np.array([[1.0]]))[0] == pytest.approx(w1 * 3 + (1 - w1) * 2, 1e-15)


def test_generalised_bell_by_hand():
    model = two_mf_model('gbell')
    # a = 1, b = 2: mu(u) = 1 / (1 + ((u - c) / a)^4); at u = 0 both grade 1/2.
    assert model.memberships(np.array([[0.0]]))[0].tolist() == [[0.5, 0.5]]
    mu1, mu2 = 1.0 / (1.0 + 0.5 ** 4), 1.0 / (1.0 + 1.5 ** 4)
    y = model.predict(np.array([[-0.5]]))[0]
    assert y == pytest.approx((mu1 * 0.0 + mu2 * 3.5) / (mu1 + mu2), 1e-14)


def test_premise_gradient_by_hand():
    # One sample x = 0, target 0: wbar = 1/2 each, y = 2, e = 2.
    # dE/dc_k = e wbar_k (f_k - y) (u - c_k) / s^2; dE/ds_k = e wbar_k (f_k - y) (u - c_k)^2 / s^3
    # k=1: f1 - y = -1, u - c1 = 1  -> dE/dc1 = -1, dE/ds1 = -1
    # k=2: f2 - y = +1, u - c2 = -1 -> dE/dc2 = -1, dE/ds2 = +1
    energy, grad = anfis.premise_gradient(two_mf_model(), np.array([[0.0]]), np.array([0.0]))
    assert energy == pytest.approx(2.0)
    assert grad.tolist() == pytest.approx([-1.0, -1.0, -1.0, 1.0], abs=1e-15)


def test_gradient_step_has_the_step_length_and_lowers_the_error():
    model = two_mf_model()
    x, y = np.array([[0.0]]), np.array([0.0])
    before = model.premise_vector()
    e0, grad = anfis.premise_gradient(model, x, y)
    anfis.gradient_step(model, grad, 0.01)
    assert np.linalg.norm(model.premise_vector() - before) == pytest.approx(0.01, 1e-12)
    assert np.allclose(model.premise_vector() - before, -0.01 * grad / np.linalg.norm(grad))
    assert anfis.premise_gradient(model, x, y)[0] < e0


@pytest.mark.parametrize('mf_type', anfis.MF_TYPES)
def test_premise_gradient_matches_finite_differences(mf_type):
    rng = np.random.default_rng(3)
    model = anfis.grid_partition([0.0, -2.0], [1.0, 2.0], [2, 3], mf_type, 0.8)
    model.consequents = rng.normal(size=model.consequents.shape)
    model.set_premise_vector(model.premise_vector() + 0.05 * rng.normal(
        size=model.premise_vector().shape))
    x = np.column_stack([rng.uniform(0, 1, 40), rng.uniform(-2, 2, 40)])
    y = np.sin(3 * x[:, 0]) + x[:, 1] ** 2
    _, grad = anfis.premise_gradient(model, x, y)
    theta = model.premise_vector()
    numeric = np.zeros_like(theta)
    h = 1e-6
    for k in range(theta.size):
        for sign in (1, -1):
            probe = model.copy()
            t = theta.copy()
            t[k] += sign * h
            probe.set_premise_vector(t)
            numeric[k] += sign * anfis.premise_gradient(probe, x, y)[0] / (2 * h)
    assert np.allclose(grad, numeric, rtol=1e-5, atol=1e-7)


def test_least_squares_recovers_known_consequents():
    rng = np.random.default_rng(0)
    # Narrow MFs: well-conditioned, so the consequents themselves are identifiable.
    truth = anfis.grid_partition([0.0, 0.0], [1.0, 1.0], [3, 2], 'gauss', 0.4)
    truth.consequents = rng.normal(size=truth.consequents.shape)
    x = rng.uniform(0, 1, (500, 2))
    fitted = truth.copy()
    fitted.consequents[:] = 0.0
    anfis.fit_consequents(fitted, x, truth.predict(x))
    assert np.allclose(fitted.consequents, truth.consequents, atol=1e-9)
    assert np.max(np.abs(fitted.predict(x) - truth.predict(x))) < 1e-10


def test_a_linear_function_is_fitted_exactly():
    x = np.linspace(-3.0, 5.0, 50)[:, None]
    model = anfis.grid_partition([-3.0], [5.0], [4], 'gbell')
    anfis.fit_consequents(model, x, 3.0 * x[:, 0] - 2.0)
    # Exact up to the conditioning of wide overlapping MFs (every rule may take p = 12 per
    # normalised unit, q = 1).
    assert np.max(np.abs(model.predict(x) - (3.0 * x[:, 0] - 2.0))) < 1e-8
    assert np.allclose(model.consequents, [[12.0, 1.0]] * 4, atol=1e-6)


def test_step_size_rule():
    assert anfis.adapt_step_size([5, 4, 3, 2, 1], 0.1) == pytest.approx(0.11)
    assert anfis.adapt_step_size([1, 2, 1, 2, 1], 0.1) == pytest.approx(0.09)
    assert anfis.adapt_step_size([1, 2, 3, 4, 5], 0.1) == 0.1
    assert anfis.adapt_step_size([4, 3, 2, 1], 0.1) == 0.1      # needs five errors
    assert anfis.adapt_step_size([9, 5, 4, 3, 2, 1], 0.1, 1.5, 0.5) == pytest.approx(0.15)


def known_function(x):
    return np.sin(np.pi * x[:, 0]) * np.cos(1.5 * x[:, 1])


def test_converges_on_a_known_function_and_keeps_the_best_checking_epoch():
    rng = np.random.default_rng(7)
    g = np.linspace(-1, 1, 25)
    x = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    x_chk = rng.uniform(-1, 1, (400, 2))
    init = anfis.grid_partition([-1, -1], [1, 1], [5, 5], 'gbell', 1.0)
    result = anfis.train(init, x, known_function(x), 15, x_chk, known_function(x_chk),
                         step_size=0.05)
    assert result.train_rmse[-1] < 0.5 * result.train_rmse[0]     # gradient descent works
    assert anfis.rmse(result.model, x_chk, known_function(x_chk)) < 2.5e-3
    assert len(result.check_rmse) == 15
    best = int(np.argmin(result.check_rmse))
    assert result.best_epoch == best
    assert anfis.rmse(result.model, x_chk, known_function(x_chk)) == pytest.approx(
        result.check_rmse[best], rel=1e-12)
    # The initial model is left alone.
    assert np.all(init.consequents == 0)
    # Wide Gaussians blend better still.
    gauss = anfis.train(anfis.grid_partition([-1, -1], [1, 1], [5, 5], 'gauss', 1.0), x,
                        known_function(x), 3, x_chk, known_function(x_chk))
    assert min(gauss.check_rmse) < 1e-4


def test_training_is_deterministic():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (300, 2))
    init = anfis.grid_partition([-1, -1], [1, 1], [3, 3])
    a = anfis.train(init, x, known_function(x), 4, step_size=0.02).model
    b = anfis.train(init, x, known_function(x), 4, step_size=0.02).model
    assert np.array_equal(a.consequents, b.consequents)
    assert np.array_equal(a.premise_vector(), b.premise_vector())


def test_subtractive_clustering_finds_separate_blobs():
    rng = np.random.default_rng(2)
    blobs = np.vstack([rng.normal([0.2, 0.2], 0.02, (100, 2)),
                       rng.normal([0.8, 0.7], 0.02, (100, 2))])
    centres = anfis.subtractive_clustering(blobs, radius=0.3)
    assert centres.shape == (2, 2)
    assert np.allclose(sorted(centres[:, 0]), [0.2, 0.8], atol=0.05)


def test_cluster_initialisation_trains():
    rng = np.random.default_rng(4)
    x = rng.uniform(-1, 1, (800, 2))
    init = anfis.cluster_init(x, known_function(x), radius=0.3, input_low=[-1, -1],
                              input_high=[1, 1])
    assert not init.is_grid()
    assert init.n_rules == init.n_mfs[0] >= 4
    result = anfis.train(init, x, known_function(x), 5, step_size=0.02)
    assert result.train_rmse[-1] < 0.05


def test_dict_round_trip_is_exact():
    model = two_mf_model('gbell')
    model.consequents = np.array([[0.1, 1.0 / 3.0], [math.pi, -2e-17]])
    again = anfis.Anfis.from_dict(model.to_dict())
    x = np.linspace(-1, 1, 11)[:, None]
    assert np.array_equal(again.predict(x), model.predict(x))


def test_bad_values_are_named():
    with pytest.raises(AnfisError, match="mf_type = 'tri'"):
        anfis.grid_partition([0.0], [1.0], [2], 'tri')
    with pytest.raises(TrainingError, match=r'n_mfs = \[2\]'):
        anfis.grid_partition([0.0, 0.0], [1.0, 1.0], [2])
    with pytest.raises(AnfisError, match=r'\(N, 1\)'):
        two_mf_model().predict(np.zeros((3, 2)))
    with pytest.raises(TrainingError, match='NaN'):
        anfis.train(two_mf_model(), np.array([[0.0], [np.nan]]), np.array([0.0, 1.0]))
    bad = two_mf_model().to_dict()
    bad['widths'] = [[1.0, 0.0]]
    with pytest.raises(AnfisError, match=r'widths \[1.0, 0.0\] must be > 0'):
        anfis.Anfis.from_dict(bad)
    with pytest.raises(AnfisError, match="lacks 'rules'"):
        anfis.Anfis.from_dict({k: v for k, v in two_mf_model().to_dict().items()
                               if k != 'rules'})
