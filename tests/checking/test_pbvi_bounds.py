"""Certified POMDP brackets on models whose answer is known by construction."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings, strategies as st

from pctl_varpomdp.checking import partition
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.pomdp import bound_until_pomdp
from pctl_varpomdp.errors import CheckError, PctlVarpomdpError
from pctl_varpomdp.model.io import load_model
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

SPECS = Path(__file__).resolve().parents[2] / "specs"
SMALL = dict(belief_points=24, samples=64, episodes=4000)


def PomdpOptions(**settings):  # noqa: N802  (flat settings, as check() takes them)
    return CheckOptions().with_(**settings)


def make_model(T, obs, b0, goal, h0=None, names=None):
    s = T.shape[1]
    return VarPomdp(tuple(names or (f"s{i}" for i in range(s))), tuple(f"a{i}" for i in range(T.shape[0])),
                    tuple(sp.csr_array(t) for t in T), {"goal": np.asarray(goal, bool)}, np.asarray(b0, float),
                    obs, h0)


def random_transitions(rng, a, s, goal):
    """Random rows; action a is a 'specialist' for states s = a mod A (reaches the goal more
    often there), so the best action depends on the state and observations matter."""
    t = rng.random((a, s, s)) ** 2
    special = (np.arange(s)[None, :] % a) == np.arange(a)[:, None]
    t[:, :, goal] += 1.5 * special
    t[:, goal, :] = 0
    t[:, goal, goal] = 1
    return t / t.sum(axis=2, keepdims=True)


def reach_part(model, horizon, maximize=True):
    return partition.until_partition(model, np.ones(model.num_states, bool), model.labels["goal"], horizon,
                                     maximize=maximize)


def brute_force_open_loop(T, b0, goal, k, maximize=True):
    """Best value over all |A|^k action sequences, forward belief propagation (goal absorbing)."""
    best = None
    for seq in itertools.product(range(T.shape[0]), repeat=k):
        b = np.asarray(b0, float)
        for a in seq:
            b = b @ T[a]
        v = float(b[goal].sum())
        best = v if best is None else (max(best, v) if maximize else min(best, v))
    return best


def mdp_value(T, b0, goal, k, maximize=True):
    v = np.asarray(goal, float)
    for _ in range(k):
        q = T @ v
        v = np.where(goal, 1.0, q.max(axis=0) if maximize else q.min(axis=0))
    return float(np.asarray(b0) @ v)


# ------------------------------------------------------------------ uninformative observations
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("maximize", [True, False])
def test_uninformative_observations_give_the_open_loop_optimum(seed, maximize):
    rng = np.random.default_rng(seed)
    s, a, k, n = 4, 2, 4, 2
    goal = np.arange(s) == s - 1
    T = random_transitions(rng, a, s, s - 1)
    shared = ObservationModel(np.broadcast_to(0.5 * np.eye(n), (s, 1, n, n)), np.ones((s, n)),
                              np.broadcast_to(np.eye(n), (s, n, n)))
    b0 = rng.dirichlet(np.ones(s - 1)).tolist() + [0.0]
    model = make_model(T, shared, b0, goal)
    exact = brute_force_open_loop(T, b0, goal, k, maximize)
    r = bound_until_pomdp(model, reach_part(model, k, maximize), k, maximize=maximize,
                          options=PomdpOptions(episodes=10_000), rng=np.random.default_rng(seed))
    assert r.bracket.lower - 1e-12 <= exact <= r.bracket.upper + 1e-12
    assert abs(r.bracket.estimate - exact) <= 0.02
    assert r.blind.value == pytest.approx(exact)
    assert r.statistical is not None and r.statistical.error_bound_model.startswith("true model")


# ------------------------------------------------------------------ perfectly separating observations
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("mode", ["history", "paper"])
def test_separating_observations_reach_the_mdp_value(seed, mode):
    rng = np.random.default_rng(10 + seed)
    s, a, k = 4, 3, 4
    goal = np.arange(s) == s - 1
    T = random_transitions(rng, a, s, s - 1)
    # far-apart means, tiny covariances: every observation names the state.  In paper mode the
    # zero-mean residuals must carry the information, so the covariances differ by orders of magnitude.
    offsets = 50.0 * np.eye(s)
    covs = np.stack([10.0 ** (-2 * i) * np.eye(s) for i in range(s)]) if mode == "paper" \
        else np.broadcast_to(1e-4 * np.eye(s), (s, s, s))
    obs = ObservationModel(np.zeros((s, 1, s, s)), offsets, covs)
    model = make_model(T, obs, [1.0, 0, 0, 0], goal)
    r = bound_until_pomdp(model, reach_part(model, k), k, maximize=True, options=PomdpOptions(mode=mode),
                          rng=np.random.default_rng(seed))
    target = mdp_value(T, [1.0, 0, 0, 0], goal, k)
    assert r.relaxation.mdp == pytest.approx(target)
    assert target - 0.03 <= r.bracket.lower <= r.bracket.upper + 1e-12
    assert r.bracket.upper == pytest.approx(target)


# ------------------------------------------------------------------ random models
@st.composite
def random_models(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    s = draw(st.integers(2, 4))
    a = draw(st.integers(1, 3))
    n = draw(st.integers(1, 2))
    r = draw(st.integers(0, 2))
    T = random_transitions(rng, a, s, s - 1)
    g = rng.standard_normal((s, n, n))
    obs = ObservationModel(0.5 * rng.standard_normal((s, r, n, n)) / max(1, r), rng.standard_normal((s, n)),
                           g @ g.transpose(0, 2, 1) + 0.2 * np.eye(n))
    b0 = rng.dirichlet(np.ones(s))
    goal = np.arange(s) == s - 1
    return make_model(T, obs, b0, goal, rng.standard_normal((r, n)))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_models(), st.integers(1, 4), st.booleans(), st.sampled_from(["paper", "history"]))
def test_random_models_bracket_is_consistent(model, k, maximize, mode):
    r = bound_until_pomdp(model, reach_part(model, k, maximize), k, maximize=maximize,
                          options=PomdpOptions(mode=mode, **SMALL), rng=np.random.default_rng(1))
    assert 0.0 <= r.bracket.lower <= r.bracket.estimate <= r.bracket.upper <= 1.0
    tol = 4.0 * np.sqrt(0.25 / SMALL["episodes"])
    if maximize:
        assert r.bracket.upper <= r.relaxation.mdp + 1e-12 and r.blind.value <= r.bracket.upper + 1e-12
        if r.statistical is not None:
            assert r.statistical.rate <= r.bracket.upper + tol  # an executed policy never beats QMDP
    else:
        assert r.bracket.lower >= r.relaxation.mdp - 1e-12 and r.blind.value >= r.bracket.lower - 1e-12
        if r.statistical is not None:
            assert r.statistical.rate >= r.bracket.lower - tol
    if r.statistical is not None:
        st_ = r.statistical
        assert st_.eps_B_sampled <= st_.eps_B + 1e-12 <= 2.0 + 1e-12
        assert st_.error_bound == pytest.approx(k * (st_.eps_B + st_.eps_obs / 2))


def permuted(model, perm):
    inv = np.argsort(perm)
    T = model.transition_tensor[:, perm][:, :, perm]
    o = model.observations
    obs = ObservationModel(o.lags[perm], o.offsets[perm], o.covs[perm])
    return make_model(T, obs, model.initial_belief[perm], model.labels["goal"][perm], model.initial_history,
                      names=[model.states[i] for i in perm]), inv


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_models(), st.integers(2, 4), st.randoms(use_true_random=False))
def test_permuting_states_changes_nothing_but_noise(model, k, rnd):
    perm = np.array(rnd.sample(range(model.num_states), model.num_states))
    other, _ = permuted(model, perm)
    opts = PomdpOptions(**SMALL)
    r1 = bound_until_pomdp(model, reach_part(model, k), k, maximize=True, options=opts, rng=np.random.default_rng(3))
    r2 = bound_until_pomdp(other, reach_part(other, k), k, maximize=True, options=opts, rng=np.random.default_rng(3))
    assert r1.relaxation.mdp == pytest.approx(r2.relaxation.mdp, abs=1e-12)
    assert r1.relaxation.qmdp == pytest.approx(r2.relaxation.qmdp, abs=1e-12)
    assert r1.blind.value == pytest.approx(r2.blind.value, abs=1e-12)
    assert r1.bracket.upper == pytest.approx(r2.bracket.upper, abs=1e-12)
    # both brackets contain the same p_max (up to their failure probability delta each)
    assert r1.bracket.lower <= r2.bracket.upper + 1e-12 and r2.bracket.lower <= r1.bracket.upper + 1e-12


def test_fixed_seed_is_reproducible():
    model = load_model(SPECS / "paper-example-3d.json")
    part = partition.until_partition(model, np.ones(3, bool), model.labels["Fail"], 4, maximize=True)
    runs = [bound_until_pomdp(model, part, 4, maximize=True, options=PomdpOptions(**SMALL),
                              rng=np.random.default_rng(42)) for _ in range(2)]
    a, b = ((r.bracket, r.relaxation, r.blind, {k: v for k, v in vars(r.statistical).items() if k != "policy"},
             r.notes) for r in runs)
    assert a == b
    assert json.dumps(runs[0].statistical.policy.to_json()) == json.dumps(runs[1].statistical.policy.to_json())


# ------------------------------------------------------------------ history dependence
def ar1_model(h0):
    """Modes o' = 0.9 o + e and o' = -0.9 o + e; ``wait`` keeps the mode, ``go_plus`` / ``go_minus``
    reach the goal w.p. 0.9 in the matching mode (else stay) and fail in the other one."""
    T = np.zeros((3, 4, 4))
    T[0] = np.eye(4)
    T[1, 0, 2], T[1, 0, 0], T[1, 1, 3] = 0.9, 0.1, 1.0
    T[2, 1, 2], T[2, 1, 1], T[2, 0, 3] = 0.9, 0.1, 1.0
    T[1:, 2, 2] = T[1:, 3, 3] = 1.0
    obs = ObservationModel(np.array([0.9, -0.9, 0.0, 0.0]).reshape(4, 1, 1, 1), np.zeros((4, 1)),
                           np.ones((4, 1, 1)))
    return VarPomdp(("plus", "minus", "goal", "fail"), ("wait", "go_plus", "go_minus"),
                    tuple(sp.csr_array(t) for t in T), {"goal": np.array([0, 0, 1, 0], bool)},
                    np.array([0.5, 0.5, 0, 0]), obs, np.array([[h0]]))


@pytest.fixture(scope="module")
def ar1_results():
    out = {}
    for h0 in (0.0, 5.0):
        model = ar1_model(h0)
        part = reach_part(model, 3)
        for mode in ("paper", "history"):
            out[h0, mode] = bound_until_pomdp(model, part, 3, maximize=True, options=PomdpOptions(mode=mode),
                                              rng=np.random.default_rng(7))
    return out


def test_ar1_exact_bounds(ar1_results):
    for r in ar1_results.values():
        assert r.blind.value == pytest.approx(0.4995)
        assert r.relaxation.mdp == pytest.approx(0.999)
        assert r.bracket.upper == pytest.approx(0.99)  # QMDP: the first action is chosen blind


def test_ar1_history_mode_sees_the_history(ar1_results):
    informative = ar1_results[5.0, "history"]
    assert informative.bracket.lower >= 0.975  # wait once, the mode is revealed, go: 0.99
    flat = ar1_results[0.0, "history"]
    optimum = 0.9 * (0.5 + np.arctan(0.9) / np.pi)  # wait twice, act on the posterior: 0.660
    assert optimum - 0.03 <= flat.bracket.lower <= optimum + 0.01
    assert flat.bracket.lower < informative.bracket.lower - 0.25
    assert "history-sharing" in flat.statistical.error_bound_model


def test_ar1_paper_mode_cannot_see_the_history(ar1_results):
    for h0 in (0.0, 5.0):
        paper = ar1_results[h0, "paper"]
        assert paper.bracket.lower <= 0.4995 + 0.01
        assert paper.bracket.lower < ar1_results[h0, "history"].bracket.lower - 0.1
        assert "surrogate" in paper.statistical.error_bound_model


# ------------------------------------------------------------------ the paper's example
@pytest.mark.parametrize("name", ["paper-example-3d.json", "paper-example.json"])
@pytest.mark.parametrize("mode", ["history", "paper"])
def test_paper_example_bracket(name, mode):
    model = load_model(SPECS / name)
    part = partition.until_partition(model, np.ones(3, bool), model.labels["Fail"], 4, maximize=True)
    r = bound_until_pomdp(model, part, 4, maximize=True, options=PomdpOptions(mode=mode),
                          rng=np.random.default_rng(0))
    assert 0.649 - 1e-9 <= r.bracket.lower and r.bracket.upper <= 0.6839 + 1e-9
    assert r.bracket.lower > 0.5  # P<=0.5 is violated
    assert r.blind.actions == (1, 0, 0, 0)
    lo = partition.until_partition(model, np.ones(3, bool), model.labels["Fail"], 4, maximize=False)
    rmin = bound_until_pomdp(model, lo, 4, maximize=False, options=PomdpOptions(mode=mode),
                             rng=np.random.default_rng(0))
    assert rmin.bracket.lower == pytest.approx(0.3439) and rmin.bracket.upper <= 0.402175 + 1e-9


# ------------------------------------------------------------------ unbounded until, interval models, errors
def test_unbounded_until_brackets():
    model = ar1_model(5.0)
    part_max = reach_part(model, None, True)
    r = bound_until_pomdp(model, part_max, None, maximize=True, options=PomdpOptions(**SMALL),
                          rng=np.random.default_rng(0))
    assert r.bracket.upper == pytest.approx(1.0) and r.relaxation.qmdp is None
    assert 0.97 <= r.bracket.lower <= r.bracket.upper and r.horizon_used >= 10
    part_min = reach_part(model, None, False)
    r = bound_until_pomdp(model, part_min, None, maximize=False,
                          options=PomdpOptions(unbounded_horizon=6, **SMALL), rng=np.random.default_rng(0))
    # p_min = 0 (identify the mode, then take the wrong action); the bound counts undecided mass
    assert r.bracket.lower == pytest.approx(0.0) and r.horizon_used == 6
    assert r.bracket.upper <= 0.5 + 1e-12  # at least as good as the blind 'go_plus forever'
    assert r.blind.value == pytest.approx(0.45)  # go_plus, then go_minus: fail unless the goal was hit


def test_interval_model_uses_robust_exact_sides():
    base = load_model(SPECS / "paper-example-3d.json")
    dense = base.transition_tensor
    mask = np.ones((3, 3))
    mk = lambda arr: tuple(sp.csr_array((arr[a].ravel(), np.tile(np.arange(3), 3), np.arange(0, 10, 3)),  # noqa: E731
                                        shape=(3, 3)) for a in range(2))
    lo = np.clip(dense - 0.03, 0, 1) * mask
    hi = np.clip(dense + 0.03, 0, 1)
    lo[:, 2], hi[:, 2] = dense[:, 2], dense[:, 2]
    model = VarPomdp(base.states, base.actions, mk(dense), base.labels, base.initial_belief, base.observations,
                     base.initial_history, mk(lo), mk(hi))
    part = partition.until_partition(model, np.ones(3, bool), model.labels["Fail"], 4, maximize=True)
    # default: the bracket holds for every model in the intervals, so only exact robust sides enter it
    r = bound_until_pomdp(model, part, 4, maximize=True, options=PomdpOptions(**SMALL),
                          rng=np.random.default_rng(0))
    point = bound_until_pomdp(base, part, 4, maximize=True, options=PomdpOptions(**SMALL),
                              rng=np.random.default_rng(0))
    assert r.bracket.upper >= point.bracket.upper - 1e-12 and r.blind.value <= point.blind.value + 1e-12
    assert r.bracket.lower == r.blind.value and r.bracket.lower_exact and r.bracket.upper_exact
    assert r.statistical is not None and not r.statistical.in_bracket and any("point estimate" in note for note in r.notes)
    opt_in = bound_until_pomdp(model, part, 4, maximize=True,
                               options=PomdpOptions(interval_policy="point", **SMALL), rng=np.random.default_rng(0))
    assert opt_in.bracket.lower == max(opt_in.blind.value, opt_in.statistical.bound)
    assert opt_in.bracket.lower_exact == (opt_in.bracket.lower == opt_in.blind.value)
    assert any("point model only" in note for note in opt_in.notes)


@pytest.mark.parametrize("kwargs", [dict(mode="exact"), dict(belief_points=0), dict(samples=-3),
                                    dict(episodes=1.5), dict(confidence=1.0), dict(interval_policy="x"),
                                    dict(unbounded_horizon=0), dict(belief_sources=("nowhere",))])
def test_bad_options_are_user_errors(kwargs):
    with pytest.raises(PctlVarpomdpError) as info:
        PomdpOptions(**kwargs)
    assert next(iter(kwargs)) in str(info.value)


def test_fully_observable_model_is_rejected():
    model = load_model(SPECS / "paper-example-mdp.json")
    part = partition.until_partition(model, np.ones(3, bool), model.labels["Fail"], 4, maximize=True)
    with pytest.raises(CheckError, match="partially observable"):
        bound_until_pomdp(model, part, 4, maximize=True)


def test_policy_json_is_executable_description():
    model = ar1_model(5.0)
    r = bound_until_pomdp(model, reach_part(model, 3), 3, maximize=True, options=PomdpOptions(**SMALL),
                          rng=np.random.default_rng(0))
    doc = json.loads(json.dumps(r.statistical.policy.to_json()))
    assert doc["horizon"] == 3 and doc["actions"] == ["wait", "go_plus", "go_minus"]
    assert [st_["steps_to_go"] for st_ in doc["stages"]] == [1, 2, 3]
    top = doc["stages"][-1]
    best = int(np.argmax(np.asarray(top["alpha"]) @ model.initial_belief))
    assert top["actions"][best] == "wait"  # from history 5, waiting once reveals the mode


def test_too_large_for_pbvi_falls_back_to_exact_bounds():
    rng = np.random.default_rng(0)
    s = 300
    T = random_transitions(rng, 2, s, s - 1)
    obs = ObservationModel(np.zeros((s, 1, 1, 1)), rng.standard_normal((s, 1)), np.ones((s, 1, 1)))
    b0 = np.r_[np.full(s - 1, 1 / (s - 1)), 0.0]
    model = make_model(T, obs, b0, np.arange(s) == s - 1)
    r = bound_until_pomdp(model, reach_part(model, 3), 3, maximize=True,
                          options=PomdpOptions(samples=5000), rng=np.random.default_rng(0))
    assert r.statistical is None and any("PBVI not run" in note for note in r.notes)
    assert r.bracket.lower == r.blind.value and r.bracket.upper == pytest.approx(min(r.relaxation.mdp, r.relaxation.qmdp))


def test_user_beliefs_are_used_and_validated():
    model = ar1_model(5.0)
    part = reach_part(model, 3)
    extra = np.array([[0.9, 0.1, 0, 0], [0.1, 0.9, 0, 0]])
    r = bound_until_pomdp(model, part, 3, maximize=True, options=PomdpOptions(user_beliefs=extra, **SMALL),
                          rng=np.random.default_rng(0))
    assert r.bracket.lower >= 0.95
    with pytest.raises(CheckError, match="user_beliefs"):
        bound_until_pomdp(model, part, 3, maximize=True, options=PomdpOptions(user_beliefs=[[0.5, 0.5]]))


def test_beam_width_is_a_check_option():
    model = ar1_model(5.0)
    part = reach_part(model, 12)  # 3^12 sequences: beyond exhaustive search
    narrow = bound_until_pomdp(model, part, 12, maximize=True, options=PomdpOptions(beam_width=1, **SMALL),
                               rng=np.random.default_rng(0))
    wide = bound_until_pomdp(model, part, 12, maximize=True, options=PomdpOptions(beam_width=50, **SMALL),
                             rng=np.random.default_rng(0))
    assert not narrow.blind.exhaustive and narrow.blind.value <= wide.blind.value + 1e-12
    with pytest.raises(PctlVarpomdpError, match="beam_width"):
        PomdpOptions(beam_width=0)
