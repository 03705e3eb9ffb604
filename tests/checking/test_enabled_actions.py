"""Enabled actions per state: every exact algorithm ranges over the enabled actions only.

Oracle: a model whose disabled pairs are replaced by a copy of the state's first enabled
action has exactly the same optimal values (max and min range over the same set of
distributions) and the same blind-sequence values (the fallback rule plays that very
action), while every action is enabled.  A fake self-loop instead changes ``Pmin``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.checking import blind, mdp
from pctl_varpomdp.checking.partition import Partition, until_partition
from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model import DiscreteObservations, VarPomdp
from pctl_varpomdp.model.io import validate_model


def restricted_mdp(rng: np.random.Generator, S: int, A: int, density: float = 0.4) -> VarPomdp:
    enabled = rng.random((S, A)) < 0.6
    enabled[np.arange(S), rng.integers(0, A, S)] = True  # every state enables something
    enabled[rng.integers(0, S), :] = True                # every action is enabled somewhere
    enabled[1, 0], enabled[1, 1] = False, True           # and something is disabled
    mats = []
    for a in range(A):
        w = rng.random((S, S)) * (rng.random((S, S)) < density)
        w[np.arange(S), rng.integers(0, S, S)] += 0.1    # no empty enabled row
        w[~enabled[:, a]] = 0.0
        sums = w.sum(axis=1, keepdims=True)
        mats.append(sp.csr_array(np.divide(w, sums, out=np.zeros_like(w), where=sums > 0)))
    goal = rng.random(S) < 0.25
    goal[0] = False
    return VarPomdp(tuple(f"s{i}" for i in range(S)), tuple(f"a{i}" for i in range(A)), mats,
                    {"goal": goal, "safe": rng.random(S) < 0.8}, np.eye(S)[0], enabled=enabled)


def copied(model: VarPomdp) -> VarPomdp:
    """Disabled pairs replaced by the state's first enabled action (every action enabled)."""
    first = np.argmax(model.enabled, axis=1)
    dense = model.transition_tensor.copy()
    for a in range(model.num_actions):
        off = ~model.enabled[:, a]
        dense[a, off] = dense[first[off], np.flatnonzero(off)]
    return VarPomdp(model.states, model.actions, [sp.csr_array(d) for d in dense], model.labels,
                    model.initial_belief)


def self_looped(model: VarPomdp) -> VarPomdp:
    """The wrong encoding: disabled pairs become self-loops."""
    dense = model.transition_tensor.copy()
    for a in range(model.num_actions):
        off = np.flatnonzero(~model.enabled[:, a])
        dense[a, off, off] = 1.0
    return VarPomdp(model.states, model.actions, [sp.csr_array(d) for d in dense], model.labels,
                    model.initial_belief)


SEEDS = range(12)


@pytest.mark.parametrize("seed", SEEDS)
def test_values_and_partitions_match_the_copied_model(seed):
    rng = np.random.default_rng(seed)
    model = restricted_mdp(rng, S=int(rng.integers(4, 9)), A=int(rng.integers(2, 4)))
    validate_model(model)
    assert not model.all_enabled
    oracle = copied(model)
    left, right = model.labels["safe"], model.labels["goal"]
    for maximize in (True, False):
        for horizon in (None, 1, 4):
            p, q = (until_partition(m, left, right, horizon, maximize=maximize) for m in (model, oracle))
            for key in ("yes", "no", "maybe"):
                assert np.array_equal(getattr(p, key), getattr(q, key)), (maximize, horizon, key)
            if horizon is None:
                got, want = (mdp.unbounded_until(m, p, maximize=maximize) for m in (model, oracle))
                assert got.converged and want.converged
                np.testing.assert_allclose(got.lower, want.lower, atol=1e-9)
                np.testing.assert_allclose(got.upper, want.upper, atol=1e-9)
            else:
                np.testing.assert_allclose(mdp.bounded_until_values(model, p, horizon, maximize=maximize),
                                           mdp.bounded_until_values(oracle, p, horizon, maximize=maximize),
                                           atol=1e-12)
                q_got = mdp.bounded_until_q(model, p, horizon, maximize=maximize)
                q_want = mdp.bounded_until_q(oracle, p, horizon, maximize=maximize)
                reduce = np.max if maximize else np.min
                np.testing.assert_allclose(reduce(q_got, axis=0), reduce(q_want, axis=0), atol=1e-12)
                # enabled pairs agree pair by pair; disabled ones hold the neutral value
                on = model.enabled.T
                np.testing.assert_allclose(q_got[on], q_want[on], atol=1e-12)
                neutral = 0.0 if maximize else 1.0
                assert np.all(q_got[~on & p.maybe[None, :]] == neutral)
        nxt = mdp.next_values(model, right, maximize=maximize)
        reduce = np.max if maximize else np.min
        np.testing.assert_allclose(reduce(nxt, axis=0), reduce(mdp.next_values(oracle, right, maximize=maximize),
                                                                axis=0), atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_blind_sequences_use_the_fallback_action(seed):
    rng = np.random.default_rng(100 + seed)
    model = restricted_mdp(rng, S=6, A=3)
    oracle = copied(model)
    part = until_partition(model, model.labels["safe"], model.labels["goal"], 3, maximize=True)
    seqs = rng.integers(0, 3, size=(20, 3))
    np.testing.assert_allclose(blind.evaluate_sequences(model, part, seqs),
                               blind.evaluate_sequences(oracle, part, seqs), atol=1e-12)
    for maximize in (True, False):
        got = blind.best_blind_sequence(model, part, 3, maximize=maximize)
        want = blind.best_blind_sequence(oracle, part, 3, maximize=maximize)
        assert got.value == pytest.approx(want.value, abs=1e-12)
        # the beam search walks forward beliefs with the same substituted rows
        beam = blind.best_blind_sequence(model, part, 3, maximize=maximize, beam_width=4)
        assert beam.value == pytest.approx(blind.evaluate_sequence(oracle, part, beam.actions), abs=1e-12)


def test_self_loops_would_change_pmin():
    """s0 enables only 'go' (to goal); a fake 'stay' self-loop would let Pmin avoid the goal."""
    go = sp.csr_array(np.array([[0.0, 1.0], [0.0, 1.0]]))
    stay = sp.csr_array(np.array([[0.0, 0.0], [0.0, 1.0]]))
    model = VarPomdp(("s0", "goal"), ("go", "stay"), [go, stay], {"goal": np.array([False, True])},
                     np.array([1.0, 0.0]), enabled=np.array([[True, False], [True, True]]))
    validate_model(model)
    yes, maybe = np.array([False, True]), np.array([True, False])
    part = until_partition(model, maybe, yes, None, maximize=False)
    assert part.yes[0]  # Prob1A: every enabled choice reaches the goal
    looped = self_looped(model)
    assert mdp.unbounded_until(looped, until_partition(looped, maybe, yes, None, maximize=False),
                               maximize=False).upper[0] == 0.0
    fixed = Partition.make(yes, np.zeros(2, bool))
    assert mdp.bounded_until_values(model, fixed, 1, maximize=False)[0] == 1.0


def _pomdp(enabled, observation_of):
    S = len(observation_of)
    T = [sp.csr_array(np.where(enabled[:, [a]], np.eye(S), 0.0)) for a in range(enabled.shape[1])]
    obs = DiscreteObservations.deterministic_of(("x", "y"), np.asarray(observation_of))
    return VarPomdp(tuple(f"s{i}" for i in range(S)), ("a", "b"), T, {}, np.eye(S)[0], observations=obs,
                    enabled=np.asarray(enabled))


def test_same_observation_same_actions():
    ok = _pomdp(np.array([[1, 1], [1, 0], [1, 0]], bool), [0, 1, 1])
    validate_model(ok)
    assert ok.observation_enabled.tolist() == [[True, True], [True, False]]
    with pytest.raises(ModelError, match=r"enabled\.s2: state s2 enables \[a, b\] but state s1.*'y'"):
        validate_model(_pomdp(np.array([[1, 1], [1, 0], [1, 1]], bool), [0, 1, 1]))


def test_enabled_mask_errors():
    S = 2
    eye = sp.csr_array(np.eye(S))
    empty = sp.csr_array((S, S))
    with pytest.raises(ModelError, match=r"enabled\.s1: no action is enabled"):
        validate_model(VarPomdp(("s0", "s1"), ("a",), [sp.csr_array(np.array([[1.0, 0], [0, 0]]))], {},
                                np.array([1.0, 0.0]), enabled=np.array([[True], [False]])))
    with pytest.raises(ModelError, match=r"action 'b' is enabled in no state"):
        validate_model(VarPomdp(("s0", "s1"), ("a", "b"), [eye, empty], {}, np.array([1.0, 0.0]),
                                enabled=np.array([[True, False], [True, False]])))
    with pytest.raises(ModelError, match=r"transitions\.b\[0\]: has 1 successor entries, but the action is "
                                         r"not enabled in state s0"):
        validate_model(VarPomdp(("s0", "s1"), ("a", "b"), [eye, sp.csr_array(np.array([[1.0, 0], [0, 1]]))],
                                {}, np.array([1.0, 0.0]), enabled=np.array([[True, False], [True, True]])))


def test_restrict_refuses_an_action_disabled_somewhere():
    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.model import restrict

    model = restricted_mdp(np.random.default_rng(7), S=4, A=2)
    with pytest.raises(PctlVarpomdpError, match="'a0' is not enabled in state\\(s\\) s1"):
        restrict(model, "a0")
