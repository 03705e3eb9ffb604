"""Split-merge annealing (``anneal`` sweeps, Hughes, Fox & Sudderth): the Hastings factor's weight rises
linearly from 0 and is exactly 1 from sweep ``anneal`` on, which must lie within the burn-in, so every
retained draw comes from the valid kernel."""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.learning import chain, mniw
from pctl_varpomdp.learning.bparhmm import BpArHmm
from pctl_varpomdp.learning.chain import ChainConfig, ChainData, run_chain
from pctl_varpomdp.learning.emission import regressors


def test_hastings_weight_schedule(monkeypatch):
    weights = []
    real = chain.iterate

    def recording(state, timings):
        weights.append(state.inv_temp)
        return real(state, timings)

    monkeypatch.setattr(chain, "iterate", recording)
    rng = np.random.default_rng(0)
    xs = [rng.standard_normal((40, 2)) for _ in range(2)]
    X = np.concatenate([regressors(x, 1) for x in xs])
    data = ChainData(X=X, n=2, starts=np.array([0, 39, 78]), prior=mniw.default_prior(xs, 1))
    cfg = ChainConfig(n_iter=12, burn_in=6, gamma=2.0, c=1.0, alpha=1.0, kappa=5.0, anneal=4, refine_at=())
    run_chain(data, cfg, np.random.SeedSequence(1))
    assert weights == [0.0, 0.25, 0.5, 0.75] + [1.0] * 8


def test_annealing_beyond_the_burn_in_is_refused():
    with pytest.raises(ValueError, match="within the burn-in"):
        BpArHmm(n_iter=100, anneal=51).fit([np.random.default_rng(0).standard_normal((30, 2))])
