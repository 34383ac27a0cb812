"""Eq. (23), naive Bayes (eq. 22) and EM (Figure 2.6) against independent formulas."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from headmon.classify.gaussian import em, fit_supervised, gaussian_logpdf, name_clusters, posteriors
from headmon.errors import DegenerateInput


def test_logpdf_is_eq_23():
    rng = np.random.default_rng(1)
    for d in (1, 2, 5):
        A = rng.standard_normal((d, d))
        S = A @ A.T + d * np.eye(d)
        mu = rng.standard_normal(d)
        X = rng.standard_normal((50, d)) * 3
        np.testing.assert_allclose(gaussian_logpdf(X, mu, S), multivariate_normal(mu, S).logpdf(X), rtol=1e-10)
        # eq. (23) written out
        x = X[0]
        p = np.exp(-0.5 * (x - mu) @ np.linalg.inv(S) @ (x - mu)) / ((2 * np.pi) ** (d / 2) * np.sqrt(np.linalg.det(S)))
        assert np.exp(gaussian_logpdf(x, mu, S)[0]) == pytest.approx(p, rel=1e-10)


def test_logpdf_stays_finite_where_the_density_underflows():
    assert np.isfinite(gaussian_logpdf([1e4, 1e4], [0, 0], np.eye(2))[0])


def test_naive_bayes_is_product_of_feature_densities():
    rng = np.random.default_rng(2)
    X = rng.standard_normal((400, 3)) @ np.array([[1, 0.5, 0], [0, 1, 0.3], [0, 0, 2]])
    y = np.where(rng.random(400) < 0.5, "a", "b")
    X[y == "b"] += 3
    classes, means, covs, counts = fit_supervised(X, y, covariance="diag")
    x = np.array([[0.3, -1.0, 2.0]])
    for k in range(2):
        expect = np.sum(norm(means[k], np.sqrt(np.diag(covs[k]))).logpdf(x[0]))  # eq. (22)
        assert gaussian_logpdf(x, means[k], covs[k])[0] == pytest.approx(expect, rel=1e-9)
        assert np.count_nonzero(covs[k] - np.diag(np.diag(covs[k]))) == 0


def test_supervised_is_the_sample_mean_and_covariance():
    rng = np.random.default_rng(3)
    X = rng.multivariate_normal([1, 2], [[2, 0.5], [0.5, 1]], 1000)
    _, means, covs, counts = fit_supervised(X, np.array(["a"] * 1000))
    np.testing.assert_allclose(means[0], X.mean(0))
    np.testing.assert_allclose(covs[0], np.cov(X.T, bias=True), rtol=1e-5)
    assert counts.tolist() == [1000]


def test_too_few_samples_is_a_clear_error():
    with pytest.raises(DegenerateInput, match="class 'a' has 2 training samples"):
        fit_supervised(np.zeros((2, 2)), np.array(["a", "a"]))


def test_posteriors_sum_to_one_and_follow_the_priors():
    ll = np.log([[0.2, 0.2], [0.1, 0.3]])
    p = posteriors(ll, [0.5, 0.5])
    np.testing.assert_allclose(p.sum(1), 1)
    np.testing.assert_allclose(p[1], [0.25, 0.75])
    np.testing.assert_allclose(posteriors(ll, [0.75, 0.25])[0], [0.75, 0.25])


def test_em_recovers_known_gaussians_and_reports_convergence():
    rng = np.random.default_rng(4)
    true_mu = np.array([[370.0, 264.0], [1043.0, 356.0]])
    true_S = np.array([[[10460, -521], [-521, 931]], [[12431, -213], [-213, 1040]]], float)
    X = np.vstack([rng.multivariate_normal(true_mu[k], true_S[k], 3000) for k in range(2)])
    r = em(X, 2, seed=0)
    assert r.converged and 2 <= r.n_iter < 200
    assert np.all(np.diff(r.history) >= -1e-6 * abs(r.history[-1]))  # EM never decreases the likelihood
    np.testing.assert_allclose(r.means, true_mu, rtol=0.02)
    np.testing.assert_allclose(r.covs[:, 0, 0], true_S[:, 0, 0], rtol=0.1)
    np.testing.assert_allclose(r.covs[:, 1, 1], true_S[:, 1, 1], rtol=0.1)
    np.testing.assert_allclose(r.priors, [0.5, 0.5], atol=0.02)
    ll_direct = np.sum(np.log(sum(r.priors[k] * multivariate_normal(r.means[k], r.covs[k]).pdf(X) for k in range(2))))
    assert r.loglik == pytest.approx(ll_direct, rel=1e-6)


def test_em_starts_from_equal_priors():
    # with max_iter=1 only the first estimation step runs: its likelihood uses priors 1/M
    rng = np.random.default_rng(5)
    X = rng.standard_normal((300, 2))
    init = np.array([[-1.0, 0.0], [1.0, 0.0]])
    r = em(X, 2, init_means=init, max_iter=1)
    assert r.n_iter == 1
    S = np.cov(X.T, bias=True)
    expect = np.sum(np.log(0.5 * multivariate_normal(init[0], S).pdf(X) + 0.5 * multivariate_normal(init[1], S).pdf(X)))
    assert r.history[0] == pytest.approx(expect, rel=1e-6)


def test_name_clusters_from_a_few_labels():
    resp = np.array([[0.9, 0.1], [0.8, 0.2], [0.1, 0.9], [0.3, 0.7]])
    assert name_clusters(resp, ["run", "run", "walk", "walk"]) == ["run", "walk"]
    assert name_clusters(resp[:2], ["run", "run"]) == ["run", "cluster_1"]
