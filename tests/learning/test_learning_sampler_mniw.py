"""MNIW posterior, marginal likelihood (Chib identity), densities and draws against closed forms."""

import numpy as np
import pytest
from scipy import stats

from pctl_varpomdp.learning import mniw


def _setup(seed=0, n=2, d=3, T=40):
    rng = np.random.default_rng(seed)
    Psi = rng.standard_normal((T, d))
    A = rng.standard_normal((n, d))
    Y = Psi @ A.T + 0.5 * rng.standard_normal((T, n))
    G = rng.standard_normal((n, n))
    prior = mniw.MniwPrior(M0=0.3 * rng.standard_normal((n, d)), K0=np.diag(rng.uniform(0.5, 2.0, d)),
                           S0=G @ G.T + n * np.eye(n), nu0=n + 3.0)
    X = np.concatenate([Y, Psi], axis=1)
    return rng, prior, X, Y, Psi


def test_posterior_matches_kronecker_gaussian():
    rng, prior, X, Y, Psi = _setup()
    n, d = prior.n, prior.d
    post = mniw.posterior(prior, *mniw.stats_of_rows(X, n))
    Sigma = np.array([[1.0, 0.3], [0.3, 0.7]])
    Si = np.linalg.inv(Sigma)
    # vec (column-major) form: y_t = (psi_t^T kron I) vec(A) + e
    prec = np.kron(prior.K0, Si) + np.kron(Psi.T @ Psi, Si)
    rhs = np.kron(prior.K0, Si) @ prior.M0.ravel(order="F") + sum(
        np.kron(Psi[t][:, None], Si) @ Y[t] for t in range(len(Y)))
    mean = np.linalg.solve(prec, rhs)
    np.testing.assert_allclose(post.M[0].ravel(order="F"), mean, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(np.kron(post.Kp[0], Si), prec, rtol=1e-12)
    # S_N residual form equals the statistics form on well-conditioned data
    R = mniw.residual_scatter(X, np.zeros(len(X), dtype=int), post.M, n)
    post_r = mniw.posterior(prior, *mniw.stats_of_rows(X, n), resid_scatter=R)
    np.testing.assert_allclose(post_r.S, post.S, rtol=1e-9)
    assert post.nu[0] == prior.nu0 + len(Y)


def test_log_density_matches_scipy():
    rng, prior, X, Y, Psi = _setup(1)
    Sigma = stats.invwishart.rvs(df=prior.nu0, scale=prior.S0, random_state=3)
    A = rng.standard_normal((prior.n, prior.d))
    ours = mniw.log_density(A[None], Sigma[None], prior.M0[None], prior.K0[None], prior.S0[None],
                            np.array([prior.nu0]))[0]
    ref = (stats.invwishart.logpdf(Sigma, df=prior.nu0, scale=prior.S0)
           + stats.matrix_normal.logpdf(A, mean=prior.M0, rowcov=Sigma, colcov=np.linalg.inv(prior.K0)))
    assert ours == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_marginal_satisfies_chib_identity(seed):
    rng, prior, X, Y, Psi = _setup(seed)
    n = prior.n
    count, YY, YP, PP = mniw.stats_of_rows(X, n)
    post = mniw.posterior(prior, count, YY, YP, PP)
    lml = mniw.log_marginal(prior, post, count)[0]
    for _ in range(3):   # any (A, Sigma) gives the same value
        A, Sigma, L = mniw.sample(rng, post.M, post.Kp, post.S, post.nu)
        loglik = stats.multivariate_normal.logpdf(Y - Psi @ A[0].T, mean=np.zeros(n), cov=Sigma[0]).sum()
        lp = mniw.log_density(A, Sigma, prior.M0[None], prior.K0[None], prior.S0[None], np.array([prior.nu0]))[0]
        lq = mniw.log_density(A, Sigma, post.M, post.Kp, post.S, post.nu)[0]
        assert loglik + lp - lq == pytest.approx(lml, abs=1e-8 * abs(lml) + 1e-8)


def test_empty_data_marginal_is_zero_and_stats_batched():
    rng, prior, X, Y, Psi = _setup(4)
    z = rng.integers(0, 3, size=len(X))
    z[:5] = -1
    count, YY, YP, PP = mniw.stats_from_assignment(X, z, 4, prior.n)
    for k in range(4):
        rows = X[z == k]
        c1, yy, yp, pp = mniw.stats_of_rows(rows, prior.n)
        np.testing.assert_allclose(YY[k], yy[0], atol=1e-12)
        np.testing.assert_allclose(YP[k], yp[0], atol=1e-12)
        np.testing.assert_allclose(PP[k], pp[0], atol=1e-12)
        assert count[k] == c1[0]
    post = mniw.posterior(prior, count, YY, YP, PP)
    assert mniw.log_marginal(prior, post, count)[3] == pytest.approx(0.0, abs=1e-10)


def test_sample_moments():
    rng = np.random.default_rng(7)
    n, d, B = 2, 3, 40000
    M = rng.standard_normal((n, d))
    Kp = np.diag([1.0, 2.0, 4.0])
    S = np.array([[2.0, 0.5], [0.5, 1.0]])
    nu = 8.0
    A, Sigma, L = mniw.sample(rng, np.broadcast_to(M, (B, n, d)), np.broadcast_to(Kp, (B, d, d)),
                              np.broadcast_to(S, (B, n, n)), np.full(B, nu))
    np.testing.assert_allclose(Sigma.mean(0), S / (nu - n - 1), rtol=0.03)
    np.testing.assert_allclose(A.mean(0), M, atol=0.02)
    # Cov(A[:, j]) = Sigma / Kp_jj on average: E[Sigma] / Kp_jj
    D = A - M
    np.testing.assert_allclose(np.einsum("bi,bj->ij", D[:, :, 2], D[:, :, 2]) / B, S / (nu - n - 1) / 4.0,
                               rtol=0.06, atol=0.005)
    np.testing.assert_allclose(L @ np.swapaxes(L, 1, 2), Sigma, atol=1e-10)
