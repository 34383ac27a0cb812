"""Gaussian class models, the naive-Bayes variant and EM training (thesis §2.4).

- :func:`gaussian_logpdf` is the logarithm of the thesis's eq. (23), the multivariate
  normal density ``p(X) = exp(-(X-mu)^T Sigma^-1 (X-mu) / 2) / ((2 pi)^(n/2) sqrt(det Sigma))``,
  evaluated through a Cholesky factor so that it stays finite where eq. (23) underflows.
- The naive-Bayes classifier of eqs. (20)-(22) multiplies per-feature densities, which is
  eq. (23) with a diagonal covariance (``covariance="diag"``).
- :func:`fit_supervised` computes per-class mean vectors and covariance matrices directly
  from labelled data ("supervised training", §2.4.2). Covariances are maximum-likelihood
  (divide by N), the same estimator EM's maximisation step uses, so the two agree on
  perfectly separated data.
- :func:`em` is the expectation-maximisation algorithm of Figure 2.6 (after Guorong et
  al.): equal priors ``P(c_m) = 1/M`` to start, then alternate the estimation step
  (posterior of every class for every point) and the maximisation step (update mean,
  covariance and prior) until the log-likelihood stops increasing.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from headmon.errors import DegenerateInput


def logsumexp(a, axis=None, keepdims=False):
    """scipy.special.logsumexp, imported when first called (`classify -h` need not load scipy)."""
    from scipy.special import logsumexp as _logsumexp
    return _logsumexp(a, axis=axis, keepdims=keepdims)


LOG2PI = np.log(2.0 * np.pi)


def gaussian_logpdf(X, mean, cov):
    """``log p(X)`` of eq. (23) for rows of ``X`` (N, d) given ``mean`` (d,) and ``cov`` (d, d)."""
    X = np.atleast_2d(np.asarray(X, float))
    mean = np.asarray(mean, float)
    cov = np.atleast_2d(np.asarray(cov, float))
    d = mean.size
    try:
        L = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as e:
        raise DegenerateInput(f"covariance matrix is not positive definite: {cov.tolist()}") from e
    z = np.linalg.solve(L, (X - mean).T)  # (d, N)
    maha = np.sum(z * z, axis=0)
    logdet = 2.0 * np.sum(np.log(np.diag(L)))
    return -0.5 * (d * LOG2PI + logdet + maha)


def class_logliks(X, means, covs):
    """(N, K) log-likelihoods of the rows of ``X`` under each of K Gaussians."""
    X = np.atleast_2d(np.asarray(X, float))
    return np.stack([gaussian_logpdf(X, m, c) for m, c in zip(means, covs)], axis=1)


def posteriors(loglik, priors):
    """Posterior ``p(c|E)`` (eq. 20) from (N, K) log-likelihoods and (K,) priors."""
    lp = np.asarray(loglik, float) + np.log(np.asarray(priors, float))
    return np.exp(lp - logsumexp(lp, axis=1, keepdims=True))


def _regularise(cov, reg):
    d = cov.shape[-1]
    return cov + reg[..., None] * np.eye(d) if np.ndim(reg) else cov + reg * np.eye(d)


def fit_supervised(X, y, classes=None, covariance="full", reg_rel=1e-6, min_sd=None):
    """Per-class mean vectors and covariance matrices from labelled rows (supervised training).

    X: (N, d) features; y: (N,) class names. covariance: "full" (eq. 23) or "diag"
    (naive Bayes, eq. 22). reg_rel: a ridge of ``reg_rel * variance`` per feature keeps
    covariances invertible. min_sd: (d,) smallest standard deviation per feature; a class
    whose spread is narrower gets its variance raised to it (diagonal loading), so that a
    model trained on clean data (a simulator) still accepts real recordings' spread.
    Returns ``(classes, means (K,d), covs (K,d,d), counts (K,))``.
    """
    X = np.atleast_2d(np.asarray(X, float))
    y = np.asarray(y).astype(str)
    if classes is None:
        classes = sorted(set(y.tolist()))
    d = X.shape[1]
    ridge = reg_rel * np.maximum(np.var(X, axis=0), 1e-12)
    means, covs, counts = [], [], []
    for c in classes:
        Xc = X[y == c]
        if Xc.shape[0] < d + 1:
            raise DegenerateInput(
                f"class {c!r} has {Xc.shape[0]} training samples, need at least {d + 1} for {d} features; "
                "add labelled data or use fewer features")
        m = Xc.mean(axis=0)
        D = Xc - m
        S = D.T @ D / Xc.shape[0]
        if covariance == "diag":
            S = np.diag(np.diag(S))
        if min_sd is not None:
            S = S + np.diag(np.maximum(0.0, np.asarray(min_sd, float) ** 2 - np.diag(S)))
        means.append(m)
        covs.append(S + np.diag(ridge))
        counts.append(Xc.shape[0])
    return list(classes), np.array(means), np.array(covs), np.array(counts)


@dataclass
class EMResult:
    """Outcome of :func:`em`: parameters, responsibilities and the convergence record."""

    means: np.ndarray        # (K, d)
    covs: np.ndarray         # (K, d, d)
    priors: np.ndarray       # (K,)
    n_iter: int              # EM iterations of the best start
    loglik: float            # total log-likelihood of the data at the end
    converged: bool
    history: list = field(default_factory=list)  # total log-likelihood after each iteration
    resp: np.ndarray | None = None                # (N, K) final posteriors P(c_m | x_i)


def _kmeanspp(X, K, rng):
    idx = [rng.integers(X.shape[0])]
    d2 = np.sum((X - X[idx[0]]) ** 2, axis=1)
    for _ in range(1, K):
        p = d2 / d2.sum() if d2.sum() > 0 else None
        idx.append(rng.choice(X.shape[0], p=p))
        d2 = np.minimum(d2, np.sum((X - X[idx[-1]]) ** 2, axis=1))
    return X[idx].copy()


def em(X, K, covariance="full", max_iter=1000, tol=1e-9, seed=0, n_init=5, init_means=None, reg_rel=1e-6):
    """Unsupervised training by expectation maximisation (Figure 2.6).

    X: (N, d) unlabelled features; K: number of classes. Starts from equal priors
    ``1/K``, each class with the data covariance and a mean chosen by k-means++ (seeded;
    ``init_means`` (K, d) overrides), and iterates the estimation and maximisation steps
    until the total log-likelihood increases by less than ``tol`` times its magnitude (or
    ``max_iter``). ``n_init`` starts are run and the best log-likelihood is kept.
    Features are standardised internally (the result is in the original units).
    """
    X = np.atleast_2d(np.asarray(X, float))
    N, d = X.shape
    if N < K * (d + 1):
        raise DegenerateInput(f"EM with {K} classes and {d} features needs at least {K * (d + 1)} samples, got {N}")
    mu0, sd0 = X.mean(axis=0), X.std(axis=0)
    sd0 = np.where(sd0 > 0, sd0, 1.0)
    Z = (X - mu0) / sd0
    rng = np.random.default_rng(seed)
    best = None
    starts = 1 if init_means is not None else max(1, n_init)
    for _s in range(starts):
        means = ((np.asarray(init_means, float) - mu0) / sd0) if init_means is not None else _kmeanspp(Z, K, rng)
        covs = np.repeat(np.cov(Z.T, bias=True).reshape(1, d, d), K, axis=0)
        priors = np.full(K, 1.0 / K)  # Figure 2.6: P(c_m) = 1/M
        hist = []
        converged = False
        ll_old = -np.inf
        for _it in range(1, max_iter + 1):
            # estimation step
            try:
                lj = class_logliks(Z, means, covs) + np.log(priors)
            except DegenerateInput:
                break
            lse = logsumexp(lj, axis=1, keepdims=True)
            resp = np.exp(lj - lse)
            ll = float(lse.sum())
            hist.append(ll)
            if np.isfinite(ll_old) and abs(ll - ll_old) <= tol * max(1.0, abs(ll)):
                converged = True
                break
            ll_old = ll
            # maximisation step
            nk = resp.sum(axis=0) + 1e-300
            means = (resp.T @ Z) / nk[:, None]
            covs = np.empty((K, d, d))
            for k in range(K):
                D = Z - means[k]
                S = (resp[:, k, None] * D).T @ D / nk[k]
                if covariance == "diag":
                    S = np.diag(np.diag(S))
                covs[k] = S + reg_rel * np.eye(d)
            priors = nk / N
        if not hist:
            continue
        cand = (hist[-1], means, covs, priors, len(hist), converged, hist, resp)
        if best is None or cand[0] > best[0]:
            best = cand
    if best is None:
        raise DegenerateInput("EM failed: every start collapsed onto a degenerate covariance")
    ll, means, covs, priors, n_iter, converged, hist, resp = best
    # back to original units (log-likelihood includes the Jacobian of the standardisation)
    means = means * sd0 + mu0
    covs = covs * np.outer(sd0, sd0)[None]
    jac = -N * np.sum(np.log(sd0))
    hist = [h + jac for h in hist]
    order = np.lexsort(means.T[::-1])  # deterministic class order: by first feature
    return EMResult(means[order], covs[order], priors[order], n_iter, hist[-1], converged, hist, resp[:, order])


def name_clusters(resp, labels, unknown="cluster_{k}"):
    """Names for EM's clusters from a few labelled samples.

    resp: (n, K) posteriors of the labelled samples under the K clusters; labels: (n,)
    their names. Each cluster gets the name whose samples put the most posterior mass on
    it, assigned one-to-one (Hungarian algorithm) while names remain; clusters left over
    are named ``unknown.format(k=k)``.
    """
    from scipy.optimize import linear_sum_assignment

    resp = np.atleast_2d(np.asarray(resp, float))
    labels = np.asarray(labels).astype(str)
    names = sorted(set(labels.tolist()))
    K = resp.shape[1]
    mass = np.stack([resp[labels == n].sum(axis=0) for n in names])  # (L, K)
    rows, cols = linear_sum_assignment(-mass)
    out = [unknown.format(k=k) for k in range(K)]
    for r, c in zip(rows, cols):
        if mass[r, c] > 0:
            out[c] = names[r]
    return out
