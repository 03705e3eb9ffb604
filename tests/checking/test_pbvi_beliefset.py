"""Belief point sets: sources, per-stage structure, farthest-point selection."""

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking import beliefset
from pctl_varpomdp.model.varpomdp import ObservationModel


def small_world(seed=0, s=4, a=2):
    rng = np.random.default_rng(seed)
    T = rng.dirichlet(np.ones(s), size=(a, s))
    T = bf.absorbing_transitions(T, np.arange(s) == s - 1)
    obs = ObservationModel(0.5 * rng.standard_normal((s, 1, 1, 1)), rng.standard_normal((s, 1)), np.ones((s, 1, 1)))
    b0 = np.r_[np.full(s - 1, 1 / (s - 1)), 0.0]
    return rng, T, obs, b0


def test_history_mode_has_one_set_per_depth_with_b0_at_the_top():
    rng, T, obs, b0 = small_world()
    h0 = np.array([[3.0]])
    user = np.array([[0.7, 0.1, 0.1, 0.1]])
    pts = beliefset.build_stage_points(rng, T, obs, b0, h0, 5, 20, mode="history", user_beliefs=user)
    assert len(pts) == 5
    top = pts[-1]  # 5 steps to go = depth 0
    np.testing.assert_allclose(top.beliefs[0], b0)
    assert np.all(top.histories == 3.0)  # nothing observed yet at depth 0
    assert any(np.allclose(b, user[0]) for b in top.beliefs)
    assert any(np.allclose(b, np.eye(4)[0]) for b in top.beliefs)  # vertices
    for p in pts:
        assert p.beliefs.shape[0] <= 20 and p.histories.shape == (p.beliefs.shape[0], 1, 1)
        np.testing.assert_allclose(p.beliefs.sum(axis=1), 1.0)
    deep = pts[0]  # depth 4: simulated histories are observations, not h0
    assert np.mean(deep.histories != 3.0) > 0.5


def test_paper_mode_uses_one_set_for_every_stage():
    rng, T, obs, b0 = small_world(1)
    pts = beliefset.build_stage_points(rng, T, obs, b0, np.zeros((1, 1)), 4, 16, mode="paper")
    assert all(p is pts[0] for p in pts)
    assert pts[0].beliefs.shape[0] <= 16
    np.testing.assert_allclose(pts[0].beliefs[0], b0)


def test_farthest_point_order_picks_spread_points():
    cand = np.eye(3)[[0, 0, 1, 2, 1]]
    sel = np.array([[1.0, 0, 0]])
    order = beliefset.farthest_point_order(cand, sel, 5)
    assert len(order) == 2
    assert {int(np.argmax(cand[i])) for i in order} == {1, 2}  # duplicates and covered points skipped


def test_sources_can_be_restricted():
    rng, T, obs, b0 = small_world(2)
    pts = beliefset.build_stage_points(rng, T, obs, b0, np.zeros((1, 1)), 3, 10, mode="history",
                                       sources=("initial", "vertices"))
    top = pts[-1]
    assert top.beliefs.shape[0] == 5  # b0 + 4 vertices
