"""A first-order Sugeno ANFIS (Jang 1993): n inputs -> one output, trained as MATLAB's ``anfis``.

Pure numpy, no rclpy; reusable for any smooth map, not only this arm's inverse kinematics.

The five layers, for an input x (n,):

1. membership  mu_ik(u_i) of each input's MFs, on the normalised input u = 2 (x - low) /
   (high - low) - 1 (so MF parameters are in the same units for every input);
2. rule firing  w_r = prod_i mu_{i, rules[r, i]}(u_i);
3. normalisation  wbar_r = w_r / sum_s w_s;
4. consequents  f_r = p_r . u + q_r (first order);
5. output  y = sum_r wbar_r f_r.

Premise parameters are the MF parameters: Gaussian ``exp(-(u - c)^2 / (2 sigma^2))`` (centre c,
width sigma) or generalised bell ``1 / (1 + |(u - c) / a|^(2 b))`` (centre c, width a, slope
b). Rules come from a grid partition (every combination of the inputs' MFs, MATLAB genfis1) or
from subtractive clustering (one rule per cluster, MATLAB genfis2).

Hybrid learning, one epoch: with the premises fixed the output is linear in the consequents, so
least squares (QR of the design matrix, ridge-regularised, float64) gives them; then, with the
consequents fixed, one gradient-descent step on the premises whose length in parameter space
is the step size (Jang's eta = k / ||dE/dalpha||). The step size adapts as in MATLAB: x1.1 after
four consecutive error reductions, x0.9 after two consecutive increase-reduction combinations.
With checking data, the model returned is the one of the epoch with the lowest checking error.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Callable, Sequence

import numpy as np

from weld_anfis.errors import AnfisError, TrainingError

MF_TYPES = ('gauss', 'gbell')
#: Smallest MF width [normalised input units]; gradient steps never shrink a width below it.
MIN_WIDTH = 1e-3
#: Smallest generalised-bell slope b; below 0.5 the MF has a cusp at its centre.
MIN_SLOPE = 0.5
#: Rows per block when predicting: the (block, R) temporaries stay in cache for any batch size.
_PREDICT_BLOCK = 2048


@dataclasses.dataclass
class Anfis:
    """One first-order Sugeno fuzzy model with n inputs and one output.

    input_low, input_high: (n,) the input range mapped onto [-1, 1] [input units];
    centers, widths, slopes: per input i an (m_i,) array of MF parameters [normalised units;
    slopes unitless, unused for 'gauss']; rules: (R, n) index of each rule's MF on each input;
    consequents: (R, n + 1) [p_r (n,), q_r] of f_r = p_r . u + q_r [output units].
    """

    mf_type: str
    input_low: np.ndarray
    input_high: np.ndarray
    centers: list[np.ndarray]
    widths: list[np.ndarray]
    slopes: list[np.ndarray]
    rules: np.ndarray
    consequents: np.ndarray

    def __post_init__(self):
        if self.mf_type not in MF_TYPES:
            raise AnfisError(f'mf_type = {self.mf_type!r}: expected one of {MF_TYPES}')
        self.input_low = np.asarray(self.input_low, dtype=float)
        self.input_high = np.asarray(self.input_high, dtype=float)
        n = self.input_low.shape[0]
        if self.input_high.shape != (n,) or np.any(self.input_high <= self.input_low):
            raise AnfisError(f'input range low {self.input_low} .. high {self.input_high}: '
                             'expected two (n,) arrays with low < high')
        self.centers = [np.asarray(c, dtype=float) for c in self.centers]
        self.widths = [np.asarray(s, dtype=float) for s in self.widths]
        self.slopes = [np.asarray(b, dtype=float) for b in self.slopes]
        self.rules = np.asarray(self.rules, dtype=np.int64).reshape(-1, n)
        self.consequents = np.asarray(self.consequents, dtype=float)
        if not (len(self.centers) == len(self.widths) == len(self.slopes) == n):
            raise AnfisError(f'need centers, widths and slopes for each of the {n} inputs')
        for i in range(n):
            m = self.centers[i].shape
            if self.widths[i].shape != m or self.slopes[i].shape != m:
                raise AnfisError(f'input {i}: centers, widths and slopes differ in shape')
            if not np.all(self.widths[i] > 0) or not np.all(np.isfinite(self.centers[i])):
                raise AnfisError(f'input {i}: widths {self.widths[i].tolist()} must be > 0 and '
                                 'centres finite')
            if np.any(self.rules[:, i] < 0) or np.any(self.rules[:, i] >= m[0]):
                raise AnfisError(f'input {i}: a rule names an MF outside 0..{m[0] - 1}')
        if self.consequents.shape != (self.n_rules, n + 1):
            raise AnfisError(f'consequents shape {self.consequents.shape}: expected '
                             f'({self.n_rules}, {n + 1})')

    # --- structure ---------------------------------------------------------------------------
    @property
    def n_inputs(self) -> int:
        return int(self.input_low.shape[0])

    @property
    def n_rules(self) -> int:
        return int(self.rules.shape[0])

    @property
    def n_mfs(self) -> list[int]:
        return [int(c.shape[0]) for c in self.centers]

    def copy(self) -> 'Anfis':
        return Anfis(self.mf_type, self.input_low.copy(), self.input_high.copy(),
                     [c.copy() for c in self.centers], [s.copy() for s in self.widths],
                     [b.copy() for b in self.slopes], self.rules.copy(), self.consequents.copy())

    # --- premise parameter vector (what gradient descent moves) ------------------------------
    def premise_vector(self) -> np.ndarray:
        """All premise parameters as one vector: per input, centres then widths (then slopes)."""
        parts = []
        for c, s, b in zip(self.centers, self.widths, self.slopes):
            parts += [c, s] + ([b] if self.mf_type == 'gbell' else [])
        return np.concatenate(parts)

    def set_premise_vector(self, theta: np.ndarray) -> None:
        """Inverse of premise_vector(); widths and slopes are kept at or above their minimum."""
        theta = np.asarray(theta, dtype=float)
        k = 0
        for i, m in enumerate(self.n_mfs):
            self.centers[i] = theta[k:k + m].copy()
            self.widths[i] = np.maximum(theta[k + m:k + 2 * m], MIN_WIDTH)
            k += 2 * m
            if self.mf_type == 'gbell':
                self.slopes[i] = np.maximum(theta[k:k + m], MIN_SLOPE)
                k += m
        if k != theta.shape[0]:
            raise AnfisError(f'premise vector has {theta.shape[0]} values, model needs {k}')

    # --- forward pass ------------------------------------------------------------------------
    def normalise(self, x: np.ndarray) -> np.ndarray:
        """Inputs x (N, n) [input units] -> u (N, n) in [-1, 1] over the model's input range."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise AnfisError(f'inputs of shape {x.shape}: expected (N, {self.n_inputs})')
        return 2.0 * (x - self.input_low) / (self.input_high - self.input_low) - 1.0

    # The layers are computed with the samples on the last (contiguous) axis, (m, N) and
    # (R, N): numpy's inner loops then run over the N samples rather than over 2..8 MFs, which
    # is several times faster for the small MF counts of a grid.
    def memberships_t(self, u: np.ndarray) -> list[np.ndarray]:
        """Layer 1, transposed: per input an (m_i, N) array of membership grades."""
        out = []
        for i in range(self.n_inputs):
            d = (u[:, i][None, :] - self.centers[i][:, None]) / self.widths[i][:, None]
            if self.mf_type == 'gauss':
                out.append(np.exp(-0.5 * d * d))
            else:
                out.append(1.0 / (1.0 + np.abs(d) ** (2.0 * self.slopes[i][:, None])))
        return out

    def memberships(self, u: np.ndarray) -> list[np.ndarray]:
        """Layer 1: per input an (N, m_i) array of membership grades."""
        return [mu.T for mu in self.memberships_t(u)]

    def is_grid(self) -> bool:
        """True when the rules are every MF combination in grid_partition()'s (C) order."""
        m = self.n_mfs
        if self.n_rules != math.prod(m):
            return False
        key = (self.rules.ctypes.data, self.rules.shape, tuple(m))
        if getattr(self, '_grid_key', None) != key:
            expected = np.stack(np.unravel_index(np.arange(self.n_rules), m), axis=-1)
            self._grid_key, self._grid = key, bool(np.array_equal(self.rules, expected))
        return self._grid

    def normalised_firing_t(self, u: np.ndarray, mus_t: list[np.ndarray] | None = None
                            ) -> np.ndarray:
        """Layers 2-3, transposed: wbar (R, N), each column summing to 1."""
        mus_t = self.memberships_t(u) if mus_t is None else mus_t
        tiny = np.finfo(float).tiny
        n = u.shape[0]
        if self.is_grid():
            # For a grid the normalisation factorises over the inputs (sum over all rules of
            # prod_i mu_i = prod_i sum_k mu_ik), so wbar is a Kronecker product of per-input
            # normalised grades: no gathers and no (R, N) sum.
            w = np.ones((1, n))
            for mu in mus_t:
                nu = mu / np.maximum(mu.sum(axis=0), tiny)
                w = (w[:, None, :] * nu[None, :, :]).reshape(-1, n)
            return w
        w = mus_t[0][self.rules[:, 0]]
        for i in range(1, self.n_inputs):
            w = w * mus_t[i][self.rules[:, i]]
        return w / np.maximum(w.sum(axis=0), tiny)

    def normalised_firing(self, u: np.ndarray, mus: list[np.ndarray] | None = None
                          ) -> np.ndarray:
        """Layers 2-3: wbar (N, R), each row summing to 1 (mus as from memberships())."""
        mus_t = None if mus is None else [np.ascontiguousarray(mu.T) for mu in mus]
        return self.normalised_firing_t(u, mus_t).T

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Model output (N,) for inputs x (N, n) [input units]."""
        u_all = self.normalise(x)
        y = np.empty(u_all.shape[0])
        for start in range(0, u_all.shape[0], _PREDICT_BLOCK):
            u = u_all[start:start + _PREDICT_BLOCK]
            wbar_t = self.normalised_firing_t(u)
            # y = sum_r wbar_r (p_r . u + q_r) = sum_k [u, 1]_k (consequents^T wbar)_k: one
            # (n + 1, R) x (R, N) product instead of forming every rule's output.
            out = self.consequents.T @ wbar_t
            y[start:start + _PREDICT_BLOCK] = np.einsum('kn,nk->n', out[:-1], u) + out[-1]
        return y

    # --- serialisation -----------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain JSON-ready values; floats round-trip exactly through json (repr)."""
        return {
            'mf_type': self.mf_type,
            'input_low': self.input_low.tolist(),
            'input_high': self.input_high.tolist(),
            'centers': [c.tolist() for c in self.centers],
            'widths': [s.tolist() for s in self.widths],
            'slopes': [b.tolist() for b in self.slopes],
            'rules': self.rules.tolist(),
            'consequents': self.consequents.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> 'Anfis':
        """Rebuild a model from to_dict() output; raises AnfisError naming a missing key."""
        try:
            return cls(data['mf_type'], data['input_low'], data['input_high'], data['centers'],
                       data['widths'], data['slopes'], data['rules'], data['consequents'])
        except KeyError as exc:
            raise AnfisError(f'ANFIS description lacks {exc.args[0]!r}') from None


# --- initialisation ------------------------------------------------------------------------------
def _check_xy(x: np.ndarray, y: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[0] < 1:
        raise TrainingError(f'training inputs of shape {x.shape}: expected (N, n) with N >= 1')
    if not np.all(np.isfinite(x)):
        raise TrainingError('training inputs contain NaN or infinite values')
    if y is not None:
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape[0] != x.shape[0]:
            raise TrainingError(f'{x.shape[0]} input rows but {y.shape[0]} outputs')
        if not np.all(np.isfinite(y)):
            raise TrainingError('training outputs contain NaN or infinite values')
    return x, y


def grid_partition(input_low: Sequence[float], input_high: Sequence[float],
                   n_mfs: Sequence[int], mf_type: str = 'gauss', width_factor: float = 1.0,
                   slope: float = 2.0) -> Anfis:
    """Grid-partition initialisation (MATLAB genfis1): m_i evenly spaced MFs on each input.

    :param input_low, input_high: the input range [input units], mapped onto [-1, 1]
    :param n_mfs: MFs per input, each >= 1
    :param mf_type: 'gauss' or 'gbell'
    :param width_factor: MF width as a multiple of the centre spacing (sigma for 'gauss', half
        width a for 'gbell'); wide, overlapping MFs make a smoother and more accurate blend
    :param slope: b of the generalised bell
    :return: a model with every MF combination as a rule and zero consequents
    """
    low, high = np.asarray(input_low, dtype=float), np.asarray(input_high, dtype=float)
    n_mfs = [int(m) for m in n_mfs]
    if len(n_mfs) != low.shape[0] or any(m < 1 for m in n_mfs):
        raise TrainingError(f'n_mfs = {n_mfs}: expected {low.shape[0]} counts, each >= 1')
    if not width_factor > 0:
        raise TrainingError(f'width_factor = {width_factor}: must be > 0')
    centers, widths, slopes = [], [], []
    for m in n_mfs:
        spacing = 2.0 / (m - 1) if m > 1 else 2.0
        centers.append(np.linspace(-1.0, 1.0, m) if m > 1 else np.zeros(1))
        widths.append(np.full(m, width_factor * spacing))
        slopes.append(np.full(m, float(slope)))
    rules = np.array(list(itertools.product(*[range(m) for m in n_mfs])), dtype=np.int64)
    return Anfis(mf_type, low, high, centers, widths, slopes, rules,
                 np.zeros((rules.shape[0], low.shape[0] + 1)))


def subtractive_clustering(data: np.ndarray, radius: float = 0.5, squash: float = 1.25,
                           accept: float = 0.5, reject: float = 0.15) -> np.ndarray:
    """Chiu's subtractive clustering (MATLAB subclust) on data (N, d) scaled to [0, 1]^d.

    :param radius: range of influence r_a of a centre [fraction of each dimension's range]
    :param squash: r_b = squash * r_a, the neighbourhood whose potential a new centre removes
    :param accept, reject: potential ratios above which a candidate is always accepted, below
        which clustering stops; between them the candidate is accepted when it is far enough
        from every centre (d_min / r_a + P / P_1 >= 1)
    :return: the cluster centres (K, d) in the same [0, 1] units, in order of selection
    """
    data = np.asarray(data, dtype=float)
    if not 0 < radius <= 1:
        raise TrainingError(f'radius = {radius}: expected 0 < radius <= 1')
    alpha, beta = 4.0 / radius ** 2, 4.0 / (squash * radius) ** 2
    sq = np.sum(data ** 2, axis=1)
    dist2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * data @ data.T, 0.0)
    potential = np.exp(-alpha * dist2).sum(axis=1)
    first = float(potential.max())
    centres: list[np.ndarray] = []
    while True:
        k = int(np.argmax(potential))
        p = float(potential[k])
        if p > accept * first:
            pass
        elif p < reject * first:
            break
        else:
            d_min = math.sqrt(min(float(np.sum((data[k] - c) ** 2)) for c in centres))
            if d_min / radius + p / first < 1.0:
                potential[k] = 0.0   # rejected: try the next candidate
                if potential.max() <= 0.0:
                    break
                continue
        centres.append(data[k].copy())
        potential = potential - p * np.exp(-beta * dist2[k])
        potential[k] = 0.0
        if potential.max() <= 0.0:
            break
    return np.array(centres)


def cluster_init(x: np.ndarray, y: np.ndarray, radius: float = 0.5, mf_type: str = 'gauss',
                 input_low: Sequence[float] | None = None,
                 input_high: Sequence[float] | None = None, max_points: int = 2000,
                 seed: int = 0) -> Anfis:
    """Subtractive-clustering initialisation (MATLAB genfis2): one rule per cluster of [x, y].

    Each rule has its own Gaussian (or bell) MF on every input, centred on its cluster, with the
    width sigma = r_a / sqrt(8) of the input range (MATLAB's choice), which scales better than a
    grid when there are many inputs.

    :param max_points: clustering is O(N^2); a seeded random subset of this size is clustered
    """
    x, y = _check_xy(x, y)
    low = np.asarray(input_low if input_low is not None else x.min(axis=0), dtype=float)
    high = np.asarray(input_high if input_high is not None else x.max(axis=0), dtype=float)
    if x.shape[0] > max_points:
        pick = np.random.default_rng(seed).choice(x.shape[0], max_points, replace=False)
        x_sub, y_sub = x[pick], y[pick]
    else:
        x_sub, y_sub = x, y
    data = np.column_stack([x_sub, y_sub])
    span = np.where(np.ptp(data, axis=0) > 0, np.ptp(data, axis=0), 1.0)
    centres = subtractive_clustering((data - data.min(axis=0)) / span, radius)
    n = x.shape[1]
    # Cluster centres are in [0, 1] of the subset's range; map their input part onto the
    # model's [-1, 1] input normalisation.
    c_in = centres[:, :n] * span[:n] + data.min(axis=0)[:n]
    u = 2.0 * (c_in - low) / (high - low) - 1.0
    sigma = radius * 2.0 * span[:n] / (high - low) / math.sqrt(8.0)
    k = centres.shape[0]
    rules = np.tile(np.arange(k)[:, None], (1, n))
    return Anfis(mf_type, low, high, [u[:, i].copy() for i in range(n)],
                 [np.full(k, sigma[i]) for i in range(n)], [np.full(k, 2.0) for _ in range(n)],
                 rules, np.zeros((k, n + 1)))


# --- learning ------------------------------------------------------------------------------------
def design_matrix(u: np.ndarray, wbar: np.ndarray) -> np.ndarray:
    """The least-squares design matrix (N, R (n + 1)): wbar_r * [u, 1] for each rule r."""
    u1 = np.column_stack([u, np.ones(u.shape[0])])
    return (wbar[:, :, None] * u1[:, None, :]).reshape(u.shape[0], -1)


def solve_ridge(a: np.ndarray, b: np.ndarray, ridge: float = 0.0) -> np.ndarray:
    """argmin ||a z - b||^2 + ridge ||s z||^2 in float64 by QR, s = column norms of a.

    Columns are scaled to unit norm first (the design matrix of wide MFs is ill-conditioned),
    and nothing squares the condition number: no a^T a is formed; the ridge is appended as
    rows. Only R of the QR of [a | b] is computed (the last column of R is Q^T b), which is
    about twice as fast as forming Q.

    :param ridge: relative regularisation (0 for plain least squares)
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(-1)
    n_cols = a.shape[1]
    norms = np.linalg.norm(a, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    stacked = np.column_stack([a / norms, b])
    if ridge > 0:
        stacked = np.vstack([stacked, np.column_stack([math.sqrt(ridge) * np.eye(n_cols),
                                                       np.zeros(n_cols)])])
    if stacked.shape[0] < n_cols:
        raise TrainingError(f'{a.shape[0]} samples cannot determine {n_cols} consequent '
                            'parameters: use more training data, fewer MFs, or a ridge')
    r = np.linalg.qr(stacked, mode='r')
    try:
        z = np.linalg.solve(r[:n_cols, :n_cols], r[:n_cols, n_cols])
    except np.linalg.LinAlgError:
        raise TrainingError('the consequent least squares is singular (MFs that never fire?); '
                            'use a ridge > 0 or other MF widths') from None
    return z / norms


def fit_consequents(model: Anfis, x: np.ndarray, y: np.ndarray, ridge: float = 0.0) -> None:
    """Forward half of hybrid learning: least-squares consequents for fixed premises (in place)."""
    x, y = _check_xy(x, y)
    u = model.normalise(x)
    wbar = model.normalised_firing(u)
    z = solve_ridge(design_matrix(u, wbar), y, ridge)
    model.consequents = z.reshape(model.n_rules, model.n_inputs + 1)


def premise_gradient(model: Anfis, x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """E = 1/2 sum (y_hat - y)^2 and dE/dtheta for theta = model.premise_vector().

    With consequents fixed: dy/dtheta_ik = sum over the rules r that use MF k of input i of
    wbar_r (f_r - y_hat) d ln mu_ik / d theta, since d w_r / d theta = w_r d ln mu_ik / d theta.
    """
    x, y = _check_xy(x, y)
    u = model.normalise(x)
    mus = model.memberships(u)
    wbar = model.normalised_firing(u, mus)
    f = u @ model.consequents[:, :-1].T + model.consequents[:, -1]
    y_hat = np.einsum('nr,nr->n', wbar, f)
    err = y_hat - y
    g_rule = err[:, None] * wbar * (f - y_hat[:, None])          # (N, R)
    grads = []
    for i, m in enumerate(model.n_mfs):
        onehot = (model.rules[:, i][:, None] == np.arange(m)[None, :]).astype(float)
        g_mf = g_rule @ onehot                                     # (N, m)
        c, s, b = model.centers[i], model.widths[i], model.slopes[i]
        diff = u[:, i:i + 1] - c
        if model.mf_type == 'gauss':
            dln_c = diff / s ** 2
            dln_s = diff ** 2 / s ** 3
            grads += [np.sum(g_mf * dln_c, axis=0), np.sum(g_mf * dln_s, axis=0)]
        else:
            d = np.abs(diff / s)
            big_d = d ** (2.0 * b)
            mu = mus[i]
            with np.errstate(divide='ignore', invalid='ignore'):
                dln_c = np.where(d > 0, 2.0 * b * mu * big_d / diff, 0.0)
                dln_b = np.where(d > 0, -2.0 * mu * big_d * np.log(d), 0.0)
            dln_a = 2.0 * b * mu * big_d / s
            grads += [np.sum(g_mf * dln_c, axis=0), np.sum(g_mf * dln_a, axis=0),
                      np.sum(g_mf * dln_b, axis=0)]
    return 0.5 * float(err @ err), np.concatenate(grads)


def adapt_step_size(errors: Sequence[float], step: float, increase: float = 1.1,
                    decrease: float = 0.9) -> float:
    """MATLAB anfis step-size rule on the error history (latest last).

    Four consecutive reductions: step * increase. Two consecutive combinations of one increase
    and one reduction (up, down, up, down): step * decrease. Otherwise unchanged.
    """
    if len(errors) < 5:
        return step
    d = np.diff(np.asarray(errors[-5:], dtype=float))
    if np.all(d < 0):
        return step * increase
    if d[0] > 0 and d[1] < 0 and d[2] > 0 and d[3] < 0:
        return step * decrease
    return step


def gradient_step(model: Anfis, gradient: np.ndarray, step: float) -> None:
    """Move the premises by `step` [normalised units] against the gradient (in place)."""
    norm = float(np.linalg.norm(gradient))
    if norm > 0:
        model.set_premise_vector(model.premise_vector() - step * gradient / norm)


def rmse(model: Anfis, x: np.ndarray, y: np.ndarray) -> float:
    """Root-mean-square error of model on (x, y) [output units]."""
    e = model.predict(x) - np.asarray(y, dtype=float).reshape(-1)
    return float(np.sqrt(np.mean(e * e)))


@dataclasses.dataclass
class TrainResult:
    """What train() returns: the kept model and the history of every epoch."""

    model: Anfis                  # the epoch with the lowest checking (else training) error
    train_rmse: list[float]       # [output units] per epoch, after that epoch's least squares
    check_rmse: list[float]       # [output units] per epoch; empty without checking data
    step_sizes: list[float]       # step size used for each epoch's gradient step
    best_epoch: int               # 0-based epoch of the model kept


def train(model: Anfis, x: np.ndarray, y: np.ndarray, epochs: int = 10,
          x_check: np.ndarray | None = None, y_check: np.ndarray | None = None,
          step_size: float = 0.01, step_increase: float = 1.1, step_decrease: float = 0.9,
          ridge: float = 0.0, error_goal: float = 0.0,
          on_epoch: Callable[[int, float, float | None], None] | None = None) -> TrainResult:
    """Hybrid learning (offline, batch) as MATLAB anfis: least squares + gradient descent.

    :param model: the initial model (not modified; the result holds a trained copy)
    :param x, y: training inputs (N, n) and outputs (N,)
    :param epochs: number of epochs, >= 1
    :param x_check, y_check: checking data; when given, the epoch with the lowest checking RMSE
        is kept (guards against over-fitting)
    :param step_size: initial premise step length [normalised units]; 0 trains the
        consequents only (one least-squares pass)
    :param ridge: relative ridge of the consequent least squares
    :param error_goal: stop when the training RMSE falls to or below it [output units]
    :param on_epoch: called as on_epoch(epoch, train_rmse, check_rmse or None) after each epoch
    """
    x, y = _check_xy(x, y)
    if epochs < 1:
        raise TrainingError(f'epochs = {epochs}: must be >= 1')
    if (x_check is None) != (y_check is None):
        raise TrainingError('give both x_check and y_check, or neither')
    if x_check is not None:
        x_check, y_check = _check_xy(x_check, y_check)
    work = model.copy()
    best, best_err, best_epoch = work.copy(), math.inf, 0
    train_hist, check_hist, steps = [], [], []
    step = float(step_size)
    for epoch in range(epochs):
        fit_consequents(work, x, y, ridge)
        e_train = rmse(work, x, y)
        e_check = rmse(work, x_check, y_check) if x_check is not None else None
        train_hist.append(e_train)
        if e_check is not None:
            check_hist.append(e_check)
        score = e_check if e_check is not None else e_train
        if score < best_err:
            best, best_err, best_epoch = work.copy(), score, epoch
        steps.append(step)
        if on_epoch is not None:
            on_epoch(epoch, e_train, e_check)
        if e_train <= error_goal or epoch == epochs - 1 or step <= 0:
            break   # with step 0 the premises never move: one least-squares pass is all
        _, grad = premise_gradient(work, x, y)
        gradient_step(work, grad, step)
        step = adapt_step_size(train_hist, step, step_increase, step_decrease)
    return TrainResult(best, train_hist, check_hist, steps, best_epoch)
