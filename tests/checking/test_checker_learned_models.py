"""The checker on learned (interval) models: the robust policy bound in the bracket, data_needed."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import check
from pctl_varpomdp.model.sparse import dense_csr
from pctl_varpomdp.model.counts import with_counts
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp
from pctl_varpomdp.report import render_table


def _guess_model(width: float) -> VarPomdp:
    """init -> s0 or s1 (50/50, seen through the observation); action a reaches goal from s0, b from s1.
    Blind sequences reach goal with probability about 0.45, an observing policy about 0.9."""
    t = np.zeros((2, 5, 5))
    t[:, 0, 1:3] = 0.5
    t[0, 1, [1, 3]] = [0.1, 0.9]
    t[1, 1, [1, 4]] = [0.1, 0.9]
    t[0, 2, [2, 4]] = [0.1, 0.9]
    t[1, 2, [2, 3]] = [0.1, 0.9]
    t[:, 3, 3] = t[:, 4, 4] = 1.0
    support = t > 0
    lo = np.where(support, np.clip(t - width, 0, 1), 0.0)
    hi = np.where(support, np.clip(t + width, 0, 1), 0.0)
    lo[:, 3:], hi[:, 3:] = t[:, 3:], t[:, 3:]
    obs = ObservationModel(lags=np.zeros((5, 0, 1, 1)), offsets=np.array([[0.0], [-3.0], [3.0], [0.0], [0.0]]),
                           covs=np.full((5, 1, 1), 0.25))
    return VarPomdp(states=("init", "s0", "s1", "goal", "fail"), actions=("a", "b"),
                    transitions=tuple(dense_csr(x) for x in t), labels={"goal": np.eye(5, dtype=bool)[3]},
                    initial_belief=np.eye(5)[0], observations=obs, transitions_lower=tuple(dense_csr(x) for x in lo),
                    transitions_upper=tuple(dense_csr(x) for x in hi), delta=0.01, name="guess")


def test_robust_policy_bound_enters_the_bracket_when_it_beats_every_blind_sequence():
    model = _guess_model(0.01)
    r = check(model, 'Pmax=? [ F<=2 "goal" ]', episodes=4000)
    d = r.details
    assert d["blind_value"] < 0.5 < d["robust_policy_bound"]
    assert r.lower == d["robust_policy_bound"] and r.lower <= r.upper
    assert d["robust_policy_bound"] <= d["robust_policy_estimate"] <= d["policy_rate"] + 0.05
    assert any("coupling of every model" in n for n in r.notes)
    # "exclude": exact sides only in the bracket; "point": the point-model limit, certifying that model only
    excl = check(model, 'Pmax=? [ F<=2 "goal" ]', episodes=4000, interval_policy="exclude")
    assert excl.lower == excl.details["blind_value"] and excl.details["robust_policy_bound"] is None
    # the mirrored side: an upper bound on p_min from the coupling
    rmin = check(model, 'Pmin=? [ F<=2 "goal" ]', episodes=4000)
    assert rmin.details["robust_policy_bound"] >= rmin.lower


def test_exact_only_skips_the_planner():
    r = check(_guess_model(0.01), 'Pmax=? [ F<=2 "goal" ]', exact_only=True)
    assert r.details["episodes"] == 0 and r.lower == r.details["blind_value"]
    assert any("exact_only" in n for n in r.notes)


def _learned(counts) -> VarPomdp:
    template = VarPomdp(states=("m0", "m1", "m2"), actions=("a", "b"),
                        transitions=tuple(sp.csr_array(np.eye(3)) for _ in range(2)),
                        labels={"goal": np.array([False, False, True])}, initial_belief=np.array([1.0, 0, 0]),
                        observations=ObservationModel(lags=np.zeros((3, 0, 1, 1)),
                                                      offsets=np.array([[0.0], [1.0], [2.0]]),
                                                      covs=np.full((3, 1, 1), 0.5)),
                        name="learned", delta=0.05, metadata={"interval_bound": "beta-binomial"})
    return with_counts(template, counts, max_samples=int(counts.sum()))


COUNTS = np.array([[[40, 3, 1], [5, 30, 2], [0, 0, 20]], [[30, 8, 2], [2, 25, 6], [0, 0, 15]]])


def test_unknown_verdicts_on_learned_models_carry_data_needed():
    model = _learned(COUNTS)
    unknown = check(model, 'P<=0.6 [ F<=5 "goal" ]', episodes=500)
    assert unknown.verdict == "unknown"
    need = unknown.details["data_needed"]
    assert need in (2, 5, 10, 20, 50, 100)
    assert "not a guarantee" in unknown.details["data_needed_note"]
    assert f"{need}x" in render_table([unknown]) and "data needed" in render_table([unknown])
    decided = check(model, 'P<=0.99 [ F<=5 "goal" ]', episodes=500)
    assert decided.verdict == "satisfied" and "data_needed" not in decided.details
    off = check(model, 'P<=0.6 [ F<=5 "goal" ]', episodes=500, data_needed=False)
    assert "data_needed" not in off.details
    # no recorded counts: nothing to project
    bare = replace(model, metadata={})
    assert "data_needed" not in check(bare, 'P<=0.6 [ F<=5 "goal" ]', episodes=500).details
