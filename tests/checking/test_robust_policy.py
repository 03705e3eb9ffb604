"""The coupled policy bound holds for every model inside the intervals.

Oracles: for a blind (fixed-sequence) policy the coupled probability q is a short forward
recursion on the defective chain; for an observation-based policy (PBVI) the success probability
of concrete models inside the box is estimated by an independent plain simulator.
"""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking import beliefset, pbvi
from pctl_varpomdp.checking.evaluation import clopper_pearson_upper
from pctl_varpomdp.checking.robust_policy import coupled_policy_bound
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.varpomdp import ObservationModel

# states 0, 1 maybe, 2 yes (absorbing); action 1 pushes towards 2 from state 1 only
POINT = np.array([[[0.80, 0.15, 0.05], [0.20, 0.70, 0.10], [0, 0, 1]],
                  [[0.60, 0.38, 0.02], [0.10, 0.40, 0.50], [0, 0, 1]]])
LOWER = np.clip(POINT - np.array([0.05, 0.04, 0.03])[None, None, :], 0, None)
UPPER = np.clip(POINT + 0.05, None, 1)
YES = np.array([False, False, True])
B0 = np.array([1.0, 0.0, 0.0])
OBS = ObservationModel(lags=np.zeros((3, 1, 1, 1)), offsets=np.array([[-1.0], [1.0], [3.0]]),
                       covs=np.full((3, 1, 1), 0.6))
H0 = np.zeros((1, 1))
ABS = YES.copy()
FILTER = bf.absorbing_transitions(POINT, ABS)


class Blind:
    def __init__(self, actions):
        self.actions = np.asarray(actions)
        self.horizon = len(actions)

    def act(self, beliefs, steps_to_go):
        return np.full(beliefs.shape[0], self.actions[self.horizon - steps_to_go])


def _defective_q(actions, goal_yes: bool) -> float:
    """Exact q for a blind sequence: forward recursion on the defective chain (rows = LOWER)."""
    low = bf.absorbing_transitions(LOWER, ABS)
    d = B0 * ~ABS
    q = float(B0[YES].sum()) if goal_yes else 0.0
    for a in actions:
        step = d @ low[a]
        if goal_yes:
            q += float(step[YES].sum())
        d = step * ~ABS
    return q if goal_yes else q + float(d.sum())


def _models_in_box(rng, count):
    """Random rows inside [LOWER, UPPER] summing to 1 (residual spread by a random order, capped)."""
    out = []
    for _ in range(count):
        t = LOWER.copy()
        for a in range(2):
            for s in range(2):
                room = 1 - t[a, s].sum()
                for j in rng.permutation(3):
                    add = min(room, UPPER[a, s, j] - t[a, s, j])
                    t[a, s, j] += add
                    room -= add
        t[:, 2] = [0, 0, 1]
        out.append(t)
    return out


def _plain_success_rate(rng, true_t, policy, episodes):
    """Independent reference: sample from true_t, filter on FILTER, count ending in yes."""
    cum = np.cumsum(bf.absorbing_transitions(true_t, ABS), axis=2)
    states = np.zeros(episodes, dtype=int)
    log_b = bf.initial_log_belief(B0, episodes)
    hist = np.zeros((episodes, 1, 1))
    for step in range(policy.horizon):
        acts = policy.act(bf.to_linear(log_b), policy.horizon - step)
        states = bf.sample_successors(rng, cum, states, acts)
        obs = bf.sample_observations(rng, OBS, states, hist)
        log_b = bf.update_log(log_b, FILTER, acts, obs, hist, OBS)
        hist = bf.shift_history(hist, obs)
    return int(np.count_nonzero(YES[states]))


@pytest.mark.parametrize("maximize", [True, False])
def test_estimate_is_the_defective_chain_probability_for_a_blind_policy(maximize):
    actions = [0, 1, 1, 0, 1, 1]
    q = _defective_q(actions, goal_yes=maximize)
    res = coupled_policy_bound(np.random.default_rng(1), LOWER, FILTER, OBS, B0, H0, Blind(actions), YES, ABS,
                               maximize=maximize, episodes=20000, delta=0.01)
    assert res.mean == pytest.approx(q, abs=0.01)
    exact_side = q if maximize else 1 - q
    assert (res.bound <= exact_side + 1e-12) if maximize else (res.bound >= exact_side - 1e-12)
    assert 0 < res.scale <= 1


def test_coverage_over_repeated_runs():
    """The one-sided limit exceeds the exact coupled probability in at most delta of the runs."""
    actions = [1, 1, 0, 1]
    q = _defective_q(actions, goal_yes=True)
    delta, runs = 0.1, 300
    rngs = np.random.default_rng(5).spawn(runs)
    misses = sum(coupled_policy_bound(r, LOWER, FILTER, OBS, B0, H0, Blind(actions), YES, ABS, maximize=True,
                                      episodes=100, delta=delta).bound > q for r in rngs)
    assert misses / runs <= delta


@pytest.mark.parametrize("maximize", [True, False])
def test_bound_holds_for_concrete_models_in_the_box_under_a_pbvi_policy(maximize):
    k = 6
    rng = np.random.default_rng(11)
    points = beliefset.build_stage_points(rng, FILTER, OBS, B0, H0, k, 16, mode="history")
    policy = pbvi.plan(FILTER, OBS, YES.astype(float), points, 50, mode="history", maximize=maximize,
                       rng=rng).policy
    res = coupled_policy_bound(np.random.default_rng(2), LOWER, FILTER, OBS, B0, H0, policy, YES, ABS,
                               maximize=maximize, episodes=20000, delta=0.01)
    for t in _models_in_box(np.random.default_rng(3), 6) + [POINT]:
        n = 20000
        x = _plain_success_rate(np.random.default_rng(4), t, policy, n)
        if maximize:  # the model's own success probability is above the robust lower bound
            assert res.bound <= clopper_pearson_upper(x, n, 1e-4)
        else:
            assert res.bound >= 1 - clopper_pearson_upper(n - x, n, 1e-4)


def test_rare_target_uses_a_small_cap():
    low = LOWER.copy()
    low[:, :2, 2] = [[1e-4, 2e-4], [1e-4, 3e-4]]
    res = coupled_policy_bound(np.random.default_rng(0), low, FILTER, OBS, B0, H0, Blind([1, 1, 1]), YES, ABS,
                               maximize=True, episodes=5000, delta=0.01)
    assert res.scale == pytest.approx(1 - (1 - 3e-4) ** 3, rel=1e-6)
    assert 0 < res.bound <= res.mean * 1.5  # enough draws to be informative although P ~ 5e-4


def test_bad_inputs_are_check_errors():
    with pytest.raises(CheckError, match="row sums"):
        coupled_policy_bound(np.random.default_rng(0), LOWER * 2, FILTER, OBS, B0, H0, Blind([0]), YES, ABS,
                             maximize=True, episodes=10, delta=0.01)
    with pytest.raises(CheckError, match="do not match"):
        coupled_policy_bound(np.random.default_rng(0), LOWER[:1], FILTER, OBS, B0, H0, Blind([0]), YES, ABS,
                             maximize=True, episodes=10, delta=0.01)
    with pytest.raises(CheckError, match="episodes"):
        coupled_policy_bound(np.random.default_rng(0), LOWER, FILTER, OBS, B0, H0, Blind([0]), YES, ABS,
                             maximize=True, episodes=0, delta=0.01)
