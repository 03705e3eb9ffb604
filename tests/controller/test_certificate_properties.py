"""Hypothesis: on random small discrete POMDPs and MDPs the exact certificate contains the controller's
value computed by brute force (every branch of the runtime's single-step API), for both optima."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pctl_varpomdp.controller import Controller, synthesize
from pctl_varpomdp.controller.evaluation import policy_partition, until_query
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.varpomdp import DiscreteObservations, VarPomdp
from pctl_varpomdp.testing import varpomdps
from tests.controller.test_certificate import _brute_force


@st.composite
def discrete_pomdps(draw):
    """2-4 states, 1-2 actions, 1-3 observations; probabilities multiples of 1/8 (exact sums)."""
    S, A, Z = draw(st.integers(2, 4)), draw(st.integers(1, 2)), draw(st.integers(1, 3))

    def rows(n, m):
        out = np.zeros((n, m))
        for i in range(n):
            cuts = sorted(draw(st.lists(st.integers(0, 8), min_size=m - 1, max_size=m - 1)))
            out[i] = np.diff([0, *cuts, 8]) / 8
        return out

    T = [sp.csr_array(rows(S, S)) for _ in range(A)]
    O = rows(S, Z)
    goal = np.array(draw(st.lists(st.booleans(), min_size=S, max_size=S)))
    safe = np.array(draw(st.lists(st.booleans(), min_size=S, max_size=S)))
    b0 = rows(1, S)[0]
    return VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(A)),
                    transitions=tuple(T), labels={"goal": goal, "safe": safe}, initial_belief=b0,
                    observations=DiscreteObservations(tuple(f"z{i}" for i in range(Z)), sp.csr_array(O)))


def _holds(model, prop, kind):
    try:
        res = synthesize(model, prop)
    except CheckError as err:          # decided before the first action: nothing to control
        assert "no controller" in str(err)
        return False
    cert = res.spec.certificate
    q = until_query(model, prop, require_optimum=True)
    part = policy_partition(model, q)
    value = _brute_force(model, Controller(res.spec), part.yes, part.no, q.horizon, kind)
    assert cert.exact and cert.lower <= value <= cert.upper, (value, cert)
    assert cert.upper - cert.lower < 1e-9
    # the controller is a real policy: it cannot beat the optimum's bracket
    if q.maximize:
        assert value <= res.checker.upper + 1e-9
    else:
        assert value >= res.checker.lower - 1e-9
    return True


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(discrete_pomdps(), st.sampled_from(["max", "min"]), st.integers(1, 3))
def test_discrete_certificate_contains_the_value(model, optimum, k):
    _holds(model, f'P{optimum}=? [ "safe" U<={k} "goal" ]', "discrete")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(varpomdps(num_states=(2, 4), num_actions=(1, 2), observable=True, interval=False, labels=("goal", "safe")),
       st.sampled_from(["max", "min"]), st.integers(1, 3))
def test_observable_certificate_contains_the_value(model, optimum, k):
    _holds(model, f'P{optimum}=? [ "safe" U<={k} "goal" ]', "observable")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(varpomdps(num_states=(2, 3), num_actions=(1, 2), order=(0, 2), dim=(1, 2), observable=False,
                 labels=("goal",)),
       st.sampled_from(["max", "min"]), st.integers(1, 3))
def test_var_controllers_round_trip_and_their_runtime_stays_in_the_certificate(tmp_path_factory, model, optimum, k):
    """Random small VAR-POMDPs (point and interval, AR order 0-2): the written file reloads to the same
    controller, and runtime episodes on the point model land inside the certificate."""
    from pctl_varpomdp.controller import write_controller
    from pctl_varpomdp.controller.evaluation import runtime_successes

    prop = f'P{optimum}=? [ F<={k} "goal" ]'
    try:
        res = synthesize(model, prop, episodes=600, belief_points=8, samples=16)
    except CheckError as err:
        assert "no controller" in str(err)
        return
    path = tmp_path_factory.mktemp("c") / "c.json"
    write_controller(res.spec, path)
    again = Controller.load(path).spec
    for a, b in zip(res.spec.alphas, again.alphas):
        np.testing.assert_array_equal(a, b)
    cert = res.spec.certificate
    assert 0.0 <= cert.lower <= cert.upper <= 1.0
    n = 800
    rate = runtime_successes(np.random.default_rng(1), res.spec, model,
                             until_query(model, prop, require_optimum=True), n) / n
    slack = 5 * np.sqrt(0.25 / n)
    assert cert.lower - slack <= rate <= cert.upper + slack


def test_product_nodes_merge_only_bit_equal_beliefs():
    # beliefs equal to 12 decimals may still lead the controller to different actions (a tie broken
    # by 1e-13), so the exact product must keep them apart; bit-equal ones share a node
    from pctl_varpomdp.controller.evaluation import _merge

    b = np.array([0.5, 0.5, 0.0])
    near = np.array([0.5 + 1e-13, 0.5 - 1e-13, 0.0])
    B = np.stack([b, near, b.copy()])
    W = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.3]])
    Bm, Wm, zm = _merge(B, W, np.zeros(3, np.int64))
    assert Bm.shape[0] == 2 and np.isclose(Wm.sum(), 0.6)
    merged = Wm[np.flatnonzero((Bm == b).all(1))[0]]
    assert np.array_equal(merged, W[0] + W[2])


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(discrete_pomdps(), st.sampled_from(["max", "min"]))
def test_unbounded_fsc_certificate_is_the_checkers_bound_and_brackets_the_runtime(model, optimum):
    """Unbounded until: the FSC's exact certificate is at least the checker's lower bound (Pmin: at most the
    upper), inside the checker's bracket, and between the runtime's P(yes within 3 steps) and that plus
    P(undecided after 3), enumerated branch by branch through the runtime's API."""
    from tests.controller.test_certificate import _runtime_mass

    prop = f'P{optimum}=? [ "safe" U "goal" ]'
    try:
        res = synthesize(model, prop, time_limit=2)
    except CheckError as err:
        assert "no controller" in str(err)
        return
    spec, cert = res.spec, res.spec.certificate
    assert cert.exact and cert.upper - cert.lower < 1e-9 and spec.horizon == 0
    if optimum == "max":
        assert res.checker.lower - 1e-9 <= cert.lower and cert.upper <= res.checker.upper + 1e-9
    else:
        assert cert.upper <= res.checker.upper + 1e-9 and res.checker.lower - 1e-9 <= cert.lower
    if spec.fsc_uniform.any():         # a random draw per branch: enumeration cannot average it
        return
    part = policy_partition(model, until_query(model, prop, require_optimum=True))
    yes, undecided = _runtime_mass(model, Controller(spec), part.yes, part.no, 3)
    assert yes - 1e-12 <= cert.lower and cert.upper <= yes + undecided + 1e-12
