"""The certificate holds: the controller, run with the runtime, lands inside its own bracket.

Discrete and fully observable models: an independent brute force (every branch of the runtime's own
single-step API, enumerated recursively) gives the exact value, which must lie in the bracket.  VAR
models: episodes of the runtime (its single-step API, a world simulated here) on the model and on
models sampled inside the intervals give a rate that must lie in the bracket up to 5 standard errors.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp import check, load_model
from pctl_varpomdp.controller import Controller, check_controller, synthesize
from pctl_varpomdp.controller.evaluation import policy_partition, until_query

ROOT = Path(__file__).resolve().parents[2]
MAZE = ROOT / "tests" / "model" / "storm" / "maze_2.drn"
MDP = ROOT / "specs" / "operators" / "mdp.json"


def _brute_force(model, c: Controller, yes, no, steps: int, kind: str) -> float:
    """P(yes within ``steps``, no never first) by enumerating states and observations with the runtime."""
    T = model.transition_tensor
    O = None if kind == "observable" else model.observations.matrix

    def go(ctl, s, depth):
        if yes[s]:
            return 1.0
        if no[s] or depth == steps:
            return 0.0
        ctl2 = copy.deepcopy(ctl)
        a = model.actions.index(ctl2.act())
        total = 0.0
        for s2 in np.flatnonzero(T[a, s] > 0):
            if kind == "observable":
                nxt = copy.deepcopy(ctl2)
                nxt.observe(int(s2))
                total += T[a, s, s2] * go(nxt, s2, depth + 1)
                continue
            for z in np.flatnonzero(O[s2] > 0):
                nxt = copy.deepcopy(ctl2)
                nxt.observe(int(z))
                total += T[a, s, s2] * O[s2, z] * go(nxt, s2, depth + 1)
        return total

    value = 0.0
    for s0 in np.flatnonzero(model.initial_belief > 0):
        for z0 in ([s0] if kind == "observable" else np.flatnonzero(O[s0] > 0)):
            c.reset(observation=int(z0))
            w = model.initial_belief[s0] * (1.0 if kind == "observable" else O[s0, z0])
            value += w * go(c, s0, 0)
    return value


@pytest.mark.parametrize("prop", ['Pmax=? [ !"bad" U<=6 "goal" ]', 'Pmin=? [ F<=5 "goal" ]'])
def test_discrete_certificate_contains_the_brute_force_value_and_is_the_checkers_bound(prop):
    model = load_model(MAZE)
    res = synthesize(model, prop)
    cert = res.spec.certificate
    assert cert.exact and cert.check_delta == 0.0
    q = until_query(model, prop, require_optimum=True)
    part = policy_partition(model, q)
    value = _brute_force(model, Controller(res.spec), part.yes, part.no, q.horizon, "discrete")
    assert cert.lower <= value <= cert.upper
    assert cert.upper - cert.lower < 1e-9
    assert cert.lower <= cert.value <= cert.upper          # the file's value is inside its own bracket
    printed = check(model, prop)
    assert cert.bound == pytest.approx(printed.lower if q.maximize else printed.upper, abs=1e-9)


@pytest.mark.parametrize("prop", ['Pmax=? [ F<=3 "goal" ]', 'Pmin=? [ !"crash" U<=3 "goal" ]'])
def test_observable_certificate_contains_the_brute_force_value(prop):
    model = load_model(MDP)
    res = synthesize(model, prop)
    cert = res.spec.certificate
    q = until_query(model, prop, require_optimum=True)
    part = policy_partition(model, q)
    value = _brute_force(model, Controller(res.spec), part.yes, part.no, q.horizon, "observable")
    assert cert.exact and cert.lower <= value <= cert.upper
    # the step-indexed scheduler is optimal: its value is the checker's optimum
    printed = check(model, prop)
    assert printed.lower - 1e-12 <= value <= printed.upper + 1e-12


def _rate(model, c: Controller, steps: int, yes, no, episodes: int, seed: int) -> float:
    """Episodes of the runtime's single-step API in a world simulated here (its own code, not the checker's)."""
    rng = np.random.default_rng(seed)
    T, obs = model.transition_tensor, model.observations
    hits = 0
    for _ in range(episodes):
        s = rng.choice(model.num_states, p=model.initial_belief)
        h = np.array(model.initial_history, dtype=float)
        c.reset()
        for _ in range(steps):
            if yes[s] or no[s]:
                break
            a = model.actions.index(c.act())
            s = rng.choice(model.num_states, p=T[a, s])
            mean = obs.offsets[s] + sum(obs.lags[s, i] @ h[-1 - i] for i in range(obs.order))
            o = rng.multivariate_normal(mean, obs.covs[s])
            c.observe(o)
            h = np.vstack([h[1:], o[None]]) if obs.order else h
        hits += bool(yes[s])
    return hits / episodes


def _interval(model, width: float):
    lows = tuple(sp.csr_array((np.clip(t.data - width, 0, 1), t.indices, t.indptr), shape=t.shape)
                 for t in model.transitions)
    highs = tuple(sp.csr_array((np.clip(t.data + width, 0, 1), t.indices, t.indptr), shape=t.shape)
                  for t in model.transitions)
    return replace(model, transitions_lower=lows, transitions_upper=highs, delta=0.01, name="paper-interval")


def _within(rate: float, lo: float, hi: float, n: int) -> bool:
    se = np.sqrt(max(min(lo, 1 - lo), 1e-3) * 1.0 / n) + np.sqrt(max(hi * (1 - hi), 1e-3) / n)
    return lo - 5 * se <= rate <= hi + 5 * se


@pytest.mark.parametrize("prop, source", [('Pmax=? [ true U<=4 "Fail" ]', "pbvi"),
                                          ('Pmin=? [ true U<=4 "Fail" ]', None)])
def test_var_certificate_holds_for_the_runtime(prop, source):
    """specs/paper-example.json: the PBVI policy's Clopper-Pearson limit is the checker's bound for Pmax."""
    model = load_model(ROOT / "specs" / "paper-example.json")
    res = synthesize(model, prop, episodes=10000)
    cert = res.spec.certificate
    assert source is None or res.spec.source == source
    printed = check(model, prop, episodes=10000)
    assert cert.bound == (printed.lower if cert.bound_side == "lower" else printed.upper)
    assert cert.confidence == pytest.approx(1.0 if cert.exact else 0.99)
    part = policy_partition(model, until_query(model, prop, require_optimum=True))
    rate = _rate(model, Controller(res.spec), 4, part.yes, part.no, 1500, seed=11)
    assert _within(rate, cert.lower, cert.upper, 1500)
    assert cert.runtime_episodes == 10000 and _within(cert.runtime_successes / 10000, cert.lower, cert.upper, 10000)


def test_var_certificate_on_an_interval_model_holds_inside_the_intervals(paper_pomdp, sample_inside):
    model = _interval(paper_pomdp, 0.03)
    prop = 'Pmax=? [ true U<=4 "Fail" ]'
    res = synthesize(model, prop, episodes=3000)
    cert = res.spec.certificate
    assert cert.model_delta == 0.01
    part = policy_partition(model, until_query(model, prop, require_optimum=True))
    rng = np.random.default_rng(5)
    for i in range(3):
        inside = replace(sample_inside(rng, model), observations=model.observations,
                         initial_history=model.initial_history)
        rate = _rate(inside, Controller(res.spec), 4, part.yes, part.no, 800, seed=20 + i)
        assert _within(rate, cert.lower, cert.upper, 800), (i, rate, cert)
    # and re-checked on a model inside the intervals, the controller's bracket contains its rate there
    rechecked = check_controller(inside, res.spec, 'P=? [ true U<=4 "Fail" ]', episodes=3000)
    assert _within(rate, rechecked.lower, rechecked.upper, 800)
    assert rechecked.quantity == "controller" and "controller" in rechecked.method


def test_recheck_of_a_discrete_controller_on_its_own_model_is_its_certificate():
    model = load_model(MAZE)
    res = synthesize(model, 'Pmax=? [ !"bad" U<=6 "goal" ]')
    again = check_controller(model, res.spec, 'P=? [ !"bad" U<=6 "goal" ]')
    assert (again.lower, again.upper) == (res.spec.certificate.lower, res.spec.certificate.upper)
    assert again.confidence == 1.0
    # a shorter horizon: the controller's first 3 steps, still exact
    short = check_controller(model, res.spec, 'P>=0.5 [ !"bad" U<=3 "goal" ]')
    assert short.upper <= again.upper + 1e-12 and short.verdict in ("satisfied", "violated")


def test_pbvi_controller_rechecked_on_an_interval_model_holds_inside_it(sample_inside):
    """The robust coupling with the controller's own filter (checking/robust_policy.py's Agent)."""
    model = load_model(ROOT / "specs" / "paper-example.json")
    res = synthesize(model, 'Pmax=? [ true U<=4 "Fail" ]', episodes=10000)
    assert res.spec.source == "pbvi"
    wide = _interval(model, 0.01)
    again = check_controller(wide, res.spec, 'P=? [ true U<=4 "Fail" ]', episodes=4000)
    cert = again.details["certificate"]
    assert "coupling" in cert["method"] and again.confidence == pytest.approx(1 - 0.01 - 0.01)
    part = policy_partition(wide, until_query(wide, 'P=? [ true U<=4 "Fail" ]', require_optimum=False))
    rng = np.random.default_rng(8)
    for i in range(2):
        inside = replace(sample_inside(rng, wide), observations=wide.observations,
                         initial_history=wide.initial_history)
        rate = _rate(inside, Controller(res.spec), 4, part.yes, part.no, 800, seed=40 + i)
        assert _within(rate, again.lower, again.upper, 800), (rate, again.lower, again.upper)
    # G is the complement of F: the same controller, the bracket mirrored
    g = check_controller(model, res.spec, 'P=? [ G<=4 !"Fail" ]', episodes=4000)
    f = check_controller(model, res.spec, 'P=? [ F<=4 "Fail" ]', episodes=4000)
    assert (g.lower, g.upper) == pytest.approx((1 - f.upper, 1 - f.lower), abs=1e-15)


def test_discrete_certificate_falls_back_to_runtime_episodes_beyond_the_node_budget(monkeypatch):
    from pctl_varpomdp.controller import evaluation

    model = load_model(MAZE)
    prop = 'Pmax=? [ !"bad" U<=6 "goal" ]'
    exact = synthesize(model, prop).spec
    monkeypatch.setattr(evaluation, "MAX_NODES", 1)
    monkeypatch.setattr(evaluation, "FSC_PAIRS", 0)
    res = check_controller(model, exact, 'P=? [ !"bad" U<=6 "goal" ]', episodes=3000)
    cert = res.details["certificate"]
    assert not cert["exact"] and cert["episodes"] == 3000 and res.confidence == pytest.approx(0.99)
    assert res.lower <= exact.certificate.value <= res.upper


def test_a_globally_property_is_certified_as_written(paper_pomdp):
    """G is the complement of an until: the certificate and the checker's bracket are both for G."""
    prop = 'Pmin=? [ G<=4 !"Fail" ]'
    res = synthesize(paper_pomdp, prop, episodes=2000)
    printed = check(paper_pomdp, prop, episodes=2000)
    cert = res.spec.certificate
    assert (res.checker.lower, res.checker.upper) == (printed.lower, printed.upper)
    assert cert.bound_side == "upper" and cert.bound == printed.upper
    assert res.spec.objective == "max"      # it maximises P(F<=4 "Fail")


@pytest.mark.parametrize("name, index", [("coin2-2", 0), ("coin2-2", 1), ("two_dice", 1), ("csma2-2", 1)])
def test_memoryless_scheduler_attains_storms_optimum(name, index):
    """Unbounded until on Storm's MDPs: the memoryless scheduler's certified value is Storm's exact optimum
    (tests/model/storm/reference.json), so the attractor choice avoids end components that never win."""
    import json

    ref = json.loads((ROOT / "tests" / "model" / "storm" / "reference.json").read_text())[name]["properties"][index]
    model = load_model(ROOT / "tests" / "model" / "storm" / f"{name}.drn")
    res = synthesize(model, ref["formula"])
    cert = res.spec.certificate
    assert res.spec.memoryless is not None and res.spec.horizon == 0
    assert cert.exact and cert.lower <= ref["storm_float"] <= cert.upper and cert.upper - cert.lower < 1e-9
    c = Controller(res.spec)
    c.reset(observation=int(np.argmax(model.initial_belief)))
    assert c.steps_left is None
    for _ in range(3):               # no horizon: it keeps acting
        c.act()
        c.observe(0)


def test_memoryless_max_scheduler_leaves_an_end_component_of_optimal_actions():
    """s0 --stay--> s0 and s0 --go--> goal: both actions are greedy for V = 1, only "go" ever wins."""
    from pctl_varpomdp.model.varpomdp import VarPomdp

    stay = sp.csr_array(np.array([[1.0, 0.0], [0.0, 1.0]]))
    go = sp.csr_array(np.array([[0.0, 1.0], [0.0, 1.0]]))
    model = VarPomdp(states=("s0", "goal"), actions=("stay", "go"), transitions=(stay, go),
                     labels={"goal": np.array([False, True])}, initial_belief=np.array([1.0, 0.0]))
    res = synthesize(model, 'Pmax=? [ F "goal" ]')
    assert res.spec.actions[res.spec.memoryless[0]] == "go"
    assert res.spec.certificate.lower > 1 - 1e-12


def test_discrete_controller_rechecked_on_another_model_holds_there():
    """The maze with other probabilities on the same support: the re-certified bracket (world = the new
    model, filter = the controller's) contains the brute-force value of the controller in the new world."""
    model = load_model(MAZE)
    prop = 'Pmax=? [ !"bad" U<=5 "goal" ]'
    spec = synthesize(model, prop).spec
    rng = np.random.default_rng(4)
    mats = []
    for t in model.transitions:
        w = t.copy()
        w.data = w.data * rng.uniform(0.5, 1.5, w.data.size)
        sums = np.asarray(w.sum(axis=1)).ravel()
        mats.append(sp.csr_array(sp.diags(np.where(sums > 0, 1 / np.where(sums > 0, sums, 1), 0)) @ w))
    other = replace(model, transitions=tuple(mats), name="maze-perturbed")
    again = check_controller(other, spec, 'P=? [ !"bad" U<=5 "goal" ]')
    q = until_query(other, prop, require_optimum=True)
    part = policy_partition(other, q)
    value = _brute_force(other, Controller(spec), part.yes, part.no, 5, "discrete")
    assert again.confidence == 1.0 and again.lower <= value <= again.upper
    assert abs(value - spec.certificate.value) > 1e-3      # it really is another world


def _maze_controller():
    model = load_model(MAZE)
    return model, synthesize(model, 'Pmax=? [ F<=5 "goal" ]').spec


def _runtime_mass(model, c: Controller, yes, no, steps: int) -> tuple[float, float]:
    """(P(yes within ``steps``), P(undecided after them)) of the runtime's own API, enumerating every
    state and observation; the until is decided on entering yes / no, whatever the controller does next."""
    T, O = model.transition_tensor, model.observations.matrix

    def go(ctl, s, depth):
        if yes[s] or no[s]:
            return float(yes[s]), 0.0
        if depth == steps:
            return 0.0, 1.0
        ctl2 = copy.deepcopy(ctl)
        a = model.actions.index(ctl2.act())
        assert model.enabled[s, a], (s, model.actions[a])
        out = np.zeros(2)
        for s2 in np.flatnonzero(T[a, s] > 0):
            for z in np.flatnonzero(O[s2] > 0):
                nxt = copy.deepcopy(ctl2)
                nxt.observe(int(z))
                out += T[a, s, s2] * O[s2, z] * np.array(go(nxt, s2, depth + 1))
        return tuple(out)

    total = np.zeros(2)
    for s0 in np.flatnonzero(model.initial_belief > 0):
        for z0 in np.flatnonzero(O[s0] > 0):
            c.reset(observation=int(z0))
            total += model.initial_belief[s0] * O[s0, z0] * np.array(go(c, s0, 0))
    return float(total[0]), float(total[1])


@pytest.mark.parametrize("k", [3, 10])
def test_recheck_at_another_horizon_keeps_the_mass_of_decided_states(k):
    """A controller of horizon 5 re-checked at F<=3 / F<=10: the query's yes / no (its horizon's Prob0)
    differ from the controller's decided set, yet no mass is lost on its own model: the bracket is the
    runtime's [P(yes within min(k, 5)), + P(undecided after them) when k > 5], by enumeration."""
    model, spec = _maze_controller()
    res = check_controller(model, spec, f'P=? [ F<={k} "goal" ]')
    part = policy_partition(model, until_query(model, f'P=? [ F<={k} "goal" ]', require_optimum=False))
    p_yes, p_undecided = _runtime_mass(model, Controller(spec), part.yes, part.no, min(k, 5))
    assert res.lower == pytest.approx(p_yes, abs=1e-9)
    assert res.upper == pytest.approx(p_yes + (p_undecided if k > 5 else 0.0), abs=1e-9)
    assert not any("impossible" in n for n in res.notes), res.notes


def test_stated_initial_belief_is_where_the_world_starts():
    """`--initial`: the world starts from the stated b0 (the controller's filter from its own prior): in
    the goal state the value is 1, and at a mixture it is the mixture of the two values."""
    model, spec = _maze_controller()
    base = check_controller(model, spec, 'P=? [ F<=5 "goal" ]')
    assert (base.lower, base.upper) == pytest.approx((4 / 13, 4 / 13), abs=1e-9)
    at_goal = check_controller(model, spec, 'P=? [ F<=5 "goal" ]', initial="14")
    assert at_goal.upper == 1.0 and at_goal.lower == pytest.approx(1.0, abs=1e-9)   # rounded outward
    mixed = check_controller(model, spec, 'P>=0.6 [ F<=5 "goal" ]', initial="0=0.5,14=0.5")
    assert (mixed.lower, mixed.upper) == pytest.approx((0.5 * 4 / 13 + 0.5,) * 2, abs=1e-9)
    assert mixed.verdict == "satisfied" and any("stated" in n for n in mixed.notes)
    assert mixed.details["initial"] == {"kind": "stated", "b0": {"0": 0.5, "14": 0.5}}
    # the certificate's model is the file's, not the one with the stated b0
    assert mixed.details["certificate"]["model_sha256"] == spec.model_sha256


@pytest.mark.parametrize("fixture", ["paper_mdp", "paper_pomdp"])
def test_robust_initial_belief_covers_every_b0_of_the_set(fixture, request):
    """`--initial robust`: the bracket holds at every b0 of the confidence set (the value is linear in the
    world's b0: checked at the set's corners against the controller's bracket there, which is exact for
    the fully observable scheduler) and the set's delta is added to the confidence."""
    from pctl_varpomdp.checking import initial

    model = request.getfixturevalue(fixture)
    model = replace(model, metadata={"initial_counts": [6, 3, 1]})
    prop = 'P=? [ F<=3 "Fail" ]'
    spec = synthesize(model, 'Pmax=? [ F<=3 "Fail" ]', episodes=400).spec
    res = check_controller(model, spec, prop, initial="robust", episodes=400)
    cond = initial.resolve(model, "robust")
    assert res.details["initial"]["kind"] == "robust" and res.details["initial_delta"] == cond.delta > 0
    assert res.confidence == pytest.approx(1.0 - cond.delta - res.details["check_delta"])
    # vertices of the set: the slack above the lower ends filled up to the upper ends in each order
    corners = []
    for order in itertools.permutations(range(3)):
        b, slack = cond.lower.copy(), 1.0 - cond.lower.sum()
        for s in order:
            add = min(slack, cond.upper[s] - b[s])
            b[s] += add
            slack -= add
        corners.append(b / b.sum())
    for b in corners:
        at = check_controller(model, spec, prop, initial=dict(zip(model.states, b)), episodes=400)
        if at.details["certificate"]["exact"]:
            assert res.lower - 1e-12 <= at.lower and at.upper <= res.upper + 1e-12
        else:   # statistical sides (other streams, delta / K): only the exact side must be inside
            assert (res.lower - 1e-12 <= at.lower) if at.details["certificate"]["bound_side"] == "upper" \
                else (at.upper <= res.upper + 1e-12)
    if fixture == "paper_mdp":   # exact: the bracket is attained at the set's worst points
        per = [check_controller(model, spec, prop, initial=s) for s in model.states]
        lo = initial.extreme(cond, np.array([r.lower for r in per]), best=False)
        hi = initial.extreme(cond, np.array([r.upper for r in per]), best=True)
        assert (res.lower, res.upper) == pytest.approx((lo, hi), abs=1e-12)


def test_runtime_episodes_start_from_the_stated_initial_belief(monkeypatch):
    """Beyond the node budget the certificate's Monte Carlo side runs the runtime from the stated b0 too,
    and counts the world's mass that reached goal before the controller could meet the news."""
    from pctl_varpomdp.controller import evaluation

    model, spec = _maze_controller()
    monkeypatch.setattr(evaluation, "MAX_NODES", 1)
    monkeypatch.setattr(evaluation, "FSC_PAIRS", 0)
    res = check_controller(model, spec, 'P=? [ F<=5 "goal" ]', initial="0=0.5,14=0.5", episodes=4000)
    assert not res.details["certificate"]["exact"]
    exact = 0.5 * 4 / 13 + 0.5
    assert exact - 0.05 <= res.lower <= exact <= res.upper


def test_a_version_1_alpha_controller_of_a_discrete_model_is_still_certified_exactly():
    """Version 1 discrete files hold alpha vectors (no finite-state controller): their certificate is the
    exact belief-node product, which contains the brute force of the runtime."""
    model = load_model(MAZE)
    spec = synthesize(model, 'Pmax=? [ F<=3 "goal" ]').spec
    S = model.num_states
    v1 = replace(spec, fsc_actions=None, fsc_edges=None, fsc_fallback=None, fsc_family=None,
                             fsc_initial=None, fsc_uniform=None, horizon=3, source="plan",
                             alphas=tuple(np.eye(S)[[t, t + 1]] for t in range(3)),
                             vector_actions=tuple(np.array([0, 1]) for _ in range(3)))
    res = check_controller(model, v1, 'P=? [ F<=3 "goal" ]')
    part = policy_partition(model, until_query(model, 'P=? [ F<=3 "goal" ]', require_optimum=False))
    value = _brute_force(model, Controller(v1), part.yes, part.no, 3, "discrete")
    assert res.details["certificate"]["exact"] and "belief nodes" in res.method
    assert res.lower - 1e-12 <= value <= res.upper + 1e-12


def test_a_discrete_controller_is_not_certified_on_an_interval_model():
    """Its product would be the point model's only: refused with one message, as the checker refuses."""
    from pctl_varpomdp.errors import CheckError

    model = load_model(MAZE)
    spec = synthesize(model, 'Pmax=? [ F<=3 "goal" ]').spec
    lo = tuple(sp.csr_array(m * 0.9) for m in model.transitions)
    hi = tuple(sp.csr_array(np.minimum(m.toarray() * 1.1, 1.0)) for m in model.transitions)
    interval = replace(model, transitions_lower=lo, transitions_upper=hi)
    with pytest.raises(CheckError, match="interval models with discrete observations"):
        check_controller(interval, spec, 'P=? [ F<=3 "goal" ]')
