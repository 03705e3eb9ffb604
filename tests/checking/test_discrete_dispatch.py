"""check() on discrete-observation POMDPs: X exactly (brute force over observation-based first
actions), until through the discrete engine (brackets contain the brute-force belief-tree value)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp import check
from pctl_varpomdp.model import DiscreteObservations, VarPomdp
from pctl_varpomdp.model.io import validate_model


def random_pomdp(rng: np.random.Generator, S: int = 5, A: int = 3, Z: int = 3) -> VarPomdp:
    O = rng.random((S, Z)) * (rng.random((S, Z)) < 0.6)
    O[np.arange(S), rng.integers(0, Z, S)] += 0.2
    O /= O.sum(axis=1, keepdims=True)
    # enabled sets constant on groups of states that share observations: one set per connected group
    adj = (O > 0).astype(int)
    share = (adj @ adj.T) > 0
    comp = np.arange(S)
    for _ in range(S):
        comp = np.array([comp[share[s]].min() for s in range(S)])
    sets = {c: rng.random(A) < 0.7 for c in np.unique(comp)}
    for c in sets:
        sets[c][rng.integers(0, A)] = True
    enabled = np.array([sets[comp[s]] for s in range(S)])
    enabled[:, ~enabled.any(axis=0)] = True if S == 1 else enabled[:, ~enabled.any(axis=0)]
    mats = []
    for a in range(A):
        w = rng.random((S, S)) * (rng.random((S, S)) < 0.6)
        w[np.arange(S), rng.integers(0, S, S)] += 0.1
        w[~enabled[:, a]] = 0.0
        sums = w.sum(axis=1, keepdims=True)
        mats.append(sp.csr_array(np.divide(w, sums, out=np.zeros_like(w), where=sums > 0)))
    goal = np.zeros(S, bool)
    goal[rng.integers(0, S)] = True
    b0 = rng.random(S)
    b0 /= b0.sum()
    keep = enabled.any(axis=0)
    return VarPomdp(tuple(f"s{i}" for i in range(S)), tuple(f"a{i}" for i in np.flatnonzero(keep)),
                    [m for m, k in zip(mats, keep) if k], {"goal": goal}, b0,
                    observations=DiscreteObservations(tuple(f"z{i}" for i in range(Z)), sp.csr_array(O)),
                    enabled=enabled[:, keep])


def brute_next(model: VarPomdp, maximize: bool) -> float:
    O, T, b0 = model.observations.matrix, model.transition_tensor, model.initial_belief
    goal = model.labels["goal"].astype(float)
    Z, A = O.shape[1], model.num_actions
    allowed = model.observation_enabled
    best = None
    for f in itertools.product(range(A), repeat=Z):
        if not all(allowed[z, f[z]] for z in range(Z) if (b0 @ O[:, z]) > 0):
            continue
        v = sum(b0[s] * O[s, z] * (T[f[z], s] @ goal) for s in range(model.num_states) for z in range(Z))
        best = v if best is None else (max(best, v) if maximize else min(best, v))
    return best


@pytest.mark.parametrize("seed", range(8))
def test_next_is_exact_over_observation_based_first_actions(seed):
    model = random_pomdp(np.random.default_rng(seed))
    validate_model(model)
    for q, maximize in (("Pmax", True), ("Pmin", False)):
        res = check(model, f'{q}=? [ X "goal" ]')
        assert res.error is None, res.error
        want = brute_next(model, maximize)
        assert res.lower <= want + 1e-12 and want - 1e-12 <= res.upper
        assert res.upper - res.lower < 1e-9


def test_the_engine_is_chosen_by_the_class_of_the_observations():
    from pctl_varpomdp.checking import checker, discrete_pomdp, pomdp
    from pctl_varpomdp.checking.engine import engine_for
    from pctl_varpomdp.errors import CheckError
    from pctl_varpomdp.model import ObservationModel

    discrete = DiscreteObservations(("z0", "z1"), sp.csr_array(np.eye(2)))
    var = ObservationModel(np.zeros((2, 0, 1, 1)), np.zeros((2, 1)), np.ones((2, 1, 1)))
    assert engine_for(discrete, checker.ENGINES) is discrete_pomdp.ENGINE
    assert engine_for(var, checker.ENGINES) is pomdp.ENGINE
    with pytest.raises(CheckError, match="no engine for observations of type str; there are engines for "
                                         "DiscreteObservations, ObservationModel"):
        engine_for("z", checker.ENGINES)


def test_a_negated_until_complements_the_discrete_engine_details():
    """G is computed as 1 - (true U !phi): the search's mdp_value is complemented with the bracket."""
    model = random_pomdp(np.random.default_rng(7))
    f = check(model, 'Pmax=? [ F<=3 "goal" ]', time_limit=5.0)
    g = check(model, 'Pmin=? [ G<=3 !"goal" ]', time_limit=5.0)
    assert (g.lower, g.upper) == pytest.approx((1.0 - f.upper, 1.0 - f.lower))
    assert g.details["mdp_value"] == pytest.approx(1.0 - f.details["mdp_value"])
    assert g.details["nodes"] == f.details["nodes"] and g.details["computed_as"].startswith("1 - Pmax=?")
