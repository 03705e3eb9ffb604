"""Feature moves (shared flips + reversible-jump birth/death) leave the IBP prior invariant.

With a flat likelihood (every feature explains every row equally) the chain over F must
sample the two-parameter IBP prior restricted to non-empty rows.
"""

import numpy as np
import pytest

from pctl_varpomdp.learning import chain, mniw
from pctl_varpomdp.learning.chain import ChainConfig, ChainData, ChainState

GAMMA, C = 2.0, 1.0


def _ibp_prior_draws(rng, N, M):
    out = []
    while len(out) < M:
        m = np.zeros(0, dtype=int)
        rows = []
        for i in range(N):
            take = rng.random(m.size) < m / (i + C)
            new = rng.poisson(GAMMA * C / (C + i))
            rows.append(int(take.sum()) + new)
            m = np.concatenate([m + take, np.ones(new, dtype=int)])
        if min(rows) > 0:
            out.append((m.size, int((m == N).sum())))
    return np.array(out, dtype=float)


@pytest.mark.parametrize("N", [1, 2])
def test_flat_likelihood_samples_ibp_prior(monkeypatch, N):
    monkeypatch.setattr(chain, "log_evidence", lambda X, A, L: np.zeros((X.shape[0], A.shape[0])))
    rng = np.random.default_rng(0)
    x = [rng.standard_normal((12, 1)) for _ in range(N)]
    X = np.concatenate([np.c_[xi[1:], xi[:-1], np.ones(11)] for xi in x])
    data = ChainData(X=X, n=1, starts=np.arange(N + 1) * 11, prior=mniw.default_prior(x, 1))
    cfg = ChainConfig(n_iter=1, burn_in=0, gamma=GAMMA, c=C, alpha=1.0, kappa=2.0, init_features=1,
                      birth_window=(3, 8))
    state = ChainState(data, cfg, np.random.default_rng(1))
    draws = []
    for it in range(6000):
        state.ll_series[:] = np.nan
        if N > 1:
            state.shared_flips()
        state.birth_death()
        state.compact()
        if it >= 500:
            m = state.F.sum(0)
            draws.append((state.K, int((m == N).sum())))
    draws = np.array(draws, dtype=float)
    ref = _ibp_prior_draws(np.random.default_rng(2), N, 20000)
    batches = draws.reshape(50, -1, 2).mean(1)
    se = np.sqrt(batches.var(0, ddof=1) / 50 + ref.var(0) / len(ref))
    z = (draws.mean(0) - ref.mean(0)) / se
    assert np.all(np.abs(z) < 4.0), (draws.mean(0), ref.mean(0), z)
