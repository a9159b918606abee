"""PCA (Eq. 2-4) and prediction from known features (Eq. 5-7) on data with known structure."""

import numpy as np
import pytest

from ergocap.errors import ConfigError, InputError
from ergocap.knee.pca import fit_pca, predict_scores


def _low_rank(n, D, k, seed, noise=0.0):
    rng = np.random.default_rng(seed)
    basis = np.linalg.qr(rng.normal(size=(D, k)))[0].T  # k orthonormal rows
    sd = np.geomspace(3.0, 0.3, k)
    a = rng.normal(size=(n, k)) * sd
    u = rng.normal(size=D)
    return u + a @ basis + noise * rng.normal(size=(n, D)), u, basis, a


@pytest.mark.parametrize("n,D", [(40, 300), (60, 12)])  # Gram path (D > n) and SVD path
def test_pca_matches_the_covariance_eigen_decomposition(n, D):
    X, *_ = _low_rank(n, D, 8, 1, noise=0.01)
    p = fit_pca(X)
    w, V = np.linalg.eigh(np.cov(X.T))  # Eq. 4 literally, with numpy
    w, V = w[::-1], V[:, ::-1]
    k = len(p.variances)
    np.testing.assert_allclose(p.variances, w[:k], rtol=1e-8)
    assert np.abs(np.abs(np.einsum("kd,dk->k", p.components, V[:, :k])) - 1).max() < 1e-6
    assert p.total_variance == pytest.approx(np.trace(np.cov(X.T)))
    np.testing.assert_allclose(p.components @ p.components.T, np.eye(k), atol=1e-9)
    # Eq. 5 then Eq. 2 with every component gives the data back.
    np.testing.assert_allclose(p.reconstruct(p.scores(X)), X, atol=1e-8)
    assert p.explained_ratio.sum() == pytest.approx(1.0)
    assert 1 <= p.n_for_variance(0.9) <= k


def test_pinv_and_map_predict_the_unknown_features_of_a_new_subject():
    X, u, basis, a = _low_rank(41, 120, 4, 2)
    p = fit_pca(X[:40])
    assert len(p.variances) == 4  # rank 4 data: 4 non-zero components
    known = np.arange(15)  # 15 features determine 4 scores
    x_new = X[40]
    for method in ("pinv", "map"):
        s = predict_scores(p, known, x_new[known], method, noise_sd=0.0)
        np.testing.assert_allclose(p.reconstruct(s), x_new, atol=1e-6)
    # Batch on the first axis gives the same rows.
    S = predict_scores(p, known, X[35:41, known], "map")
    np.testing.assert_allclose(p.reconstruct(S), X[35:41], atol=1e-6)
    # A large assumed noise shrinks the scores to the prior mean (the mean shape).
    s = predict_scores(p, known, x_new[known], "map", noise_sd=1e6)
    assert np.abs(s).max() < 1e-6


def test_min_eq7_recovers_non_negative_scores_and_not_negative_ones():
    X, u, basis, a = _low_rank(61, 60, 3, 3)
    p = fit_pca(X[:60])
    known = np.arange(18)  # six 3-D points
    target = p.mean + np.array([1.5, 0.8, 0.2]) @ p.components
    s = predict_scores(p, known, target[known], "min")
    np.testing.assert_allclose(s, [1.5, 0.8, 0.2], atol=1e-3)
    neg = p.mean + np.array([-1.5, 0.8, 0.2]) @ p.components
    s_pos = predict_scores(p, known, neg[known], "min")  # Eq. 7 as printed: a_i >= 0
    s_free = predict_scores(p, known, neg[known], "min", nonnegative=False)
    assert s_pos.min() >= 0 and abs(s_pos[0] + 1.5) > 1.0
    np.testing.assert_allclose(s_free, [-1.5, 0.8, 0.2], atol=1e-3)


def test_errors():
    with pytest.raises(InputError):
        fit_pca(np.ones((1, 5)))
    p = fit_pca(np.random.default_rng(0).normal(size=(5, 4)))
    with pytest.raises(ConfigError):
        predict_scores(p, [0], [0.0], "svd")
