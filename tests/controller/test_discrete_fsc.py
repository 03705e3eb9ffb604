"""The discrete controller is a finite-state controller behind the belief search's bound (docs/controllers.md).

On Storm's mazes its exact certificate (the value of its product with the model) is at least the lower bound
``check`` prints for ``Pmax`` (at most the upper one for ``Pmin``), equal to it where the search converged,
unbounded until included; an independent brute force of the runtime lies in the certificate, and so does the
rate of runtime episodes at the certificate's confidence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp import check, load_model
from pctl_varpomdp.checking.evaluation import clopper_pearson_lower, clopper_pearson_upper
from pctl_varpomdp.controller import Controller, check_controller, synthesize
from pctl_varpomdp.controller.evaluation import policy_partition, until_query

from .test_certificate import _brute_force

ROOT = Path(__file__).resolve().parents[2]
MAZE = ROOT / "tests" / "model" / "storm" / "maze_2.drn"
CONCISE = ROOT / "tests" / "checking" / "storm_pomdp" / "maze_concise.drn"


@pytest.mark.parametrize("path, prop, brute, converged", [
    (MAZE, 'Pmax=? [ !"bad" U<=6 "goal" ]', True, True),
    (MAZE, 'Pmax=? [ !"bad" U "goal" ]', False, True),
    (MAZE, 'Pmax=? [ F "goal" ]', False, True),
    (CONCISE, 'Pmax=? [ F<=10 "goal" ]', False, True),
    (CONCISE, 'Pmin=? [ F<=10 "goal" ]', False, True),
    (CONCISE, 'Pmax=? [ F<=5 "goal" ]', True, True),
    (CONCISE, 'Pmin=? [ F<=5 "goal" ]', True, True),
    (CONCISE, 'Pmax=? [ F "goal" ]', False, True),
    (CONCISE, 'Pmin=? [ F "goal" ]', False, True),
    (CONCISE, 'Pmax=? [ !"bad" U "goal" ]', False, True),
    (CONCISE, 'Pmax=? [ F<=1000 "goal" ]', False, False),
])
def test_certificate_of_the_synthesised_fsc_is_the_checkers_printed_bound(path, prop, brute, converged):
    model = load_model(path)
    res = synthesize(model, prop, time_limit=3)
    cert = res.spec.certificate
    assert res.spec.source == "fsc" and cert.exact
    q = until_query(model, prop, require_optimum=True)
    # never worse than the bound the synthesis printed (beyond rounding) ...
    inner = res.checker.lower if q.maximize else res.checker.upper
    assert (cert.bound >= inner - 1e-9) if q.maximize else (cert.bound <= inner + 1e-9)
    # ... and inside the bracket of a separate check (a real controller's value lies below the optimum)
    printed = check(model, prop, time_limit=3)
    assert printed.lower - 1e-9 <= cert.bound if not q.maximize else cert.bound <= printed.upper + 1e-9
    if converged and res.checker.upper - res.checker.lower < 1e-7:   # the search converged within its limit
        assert cert.bound == pytest.approx(inner, abs=1e-7)
    assert (res.spec.horizon == 0) == (q.horizon is None)     # no horizon for an unbounded until
    if brute:
        part = policy_partition(model, q)
        value = _brute_force(model, Controller(res.spec), part.yes, part.no, q.horizon, "discrete")
        assert cert.lower - 1e-12 <= value <= cert.upper + 1e-12


def _episodes(model, c: Controller, yes, no, steps: int, n: int, rng) -> int:
    """Runtime episodes (the world drawn from the model, the controller fed its observations): successes."""
    T, O = model.transition_tensor, model.observations.matrix
    b0 = np.asarray(model.initial_belief, float)
    wins = 0
    for _ in range(n):
        s = int(rng.choice(b0.size, p=b0))
        c.reset(observation=int(rng.choice(O.shape[1], p=O[s])))
        for _ in range(steps):
            if yes[s] or no[s]:
                break
            a = model.actions.index(c.act())
            s = int(rng.choice(T.shape[2], p=T[a, s] / T[a, s].sum()))
            c.observe(int(rng.choice(O.shape[1], p=O[s])))
        wins += bool(yes[s])
    return wins


@pytest.mark.parametrize("prop, steps", [('Pmax=? [ !"bad" U "goal" ]', 400), ('Pmin=? [ F<=10 "goal" ]', 10)])
def test_runtime_rate_lies_in_the_certificate(prop, steps):
    """Episodes of the runtime for ``steps`` steps against the certificate of the same controller for
    those steps (``check --controller``; for the unbounded until below the unbounded certificate)."""
    model = load_model(CONCISE)
    res = synthesize(model, prop, time_limit=5)
    q = until_query(model, prop, require_optimum=True)
    bounded = prop.replace("Pmax=?", "P=?").replace("Pmin=?", "P=?").replace(" U ", f" U<={steps} ")
    cert = check_controller(model, res.spec, bounded)
    assert cert.details["certificate"]["exact"]
    if q.horizon is None:
        assert cert.upper <= res.spec.certificate.upper + 1e-9      # more steps only reach more
    part = policy_partition(model, q)
    n, delta = 2000, 1e-3
    wins = _episodes(model, Controller(res.spec, seed=3), part.yes, part.no, steps, n, np.random.default_rng(7))
    # at confidence 1 - 2 delta the rate's two-sided Clopper-Pearson interval meets the certificate
    assert clopper_pearson_lower(wins, n, delta) <= cert.upper
    assert clopper_pearson_upper(wins, n, delta) >= cert.lower


def test_a_huge_step_bound_is_the_unbounded_value_up_to_the_mass_still_undecided():
    """`U<=10^9` of an FSC without a horizon: the forward recursion stops once at most 1e-15 is undecided,
    and that mass counts on the upper side, so the bracket holds the unbounded certificate."""
    model = load_model(MAZE)
    spec = synthesize(model, 'Pmax=? [ !"bad" U "goal" ]', time_limit=3).spec
    res = check_controller(model, spec, 'P=? [ !"bad" U<=1000000000 "goal" ]')
    cert = spec.certificate
    assert res.details["certificate"]["exact"] and "forward recursion" in res.method
    assert res.lower <= cert.upper + 1e-12 and cert.lower - 1e-9 <= res.lower
    assert res.upper >= cert.lower - 1e-12 and res.upper - res.lower < 1e-9


def test_the_checkers_fsc_moves_as_the_runtime_does():
    """The checker's ``Fsc.move`` (its product's transitions) and the runtime's ``FscPolicy.move`` (what the
    robot plays) agree on every (node, observation) of a synthesised controller, explicit edges included."""
    from pctl_varpomdp.controller.evaluation import _fsc
    from pctl_varpomdp.controller.runtime import FscPolicy

    spec = synthesize(load_model(CONCISE), 'Pmax=? [ !"bad" U "goal" ]', time_limit=4.0).spec
    machine = _fsc(spec)
    Q, Z = spec.fsc_actions.size, spec.fsc_fallback.shape[1]
    nodes, z = np.repeat(np.arange(Q), Z), np.tile(np.arange(Z), Q)
    assert spec.fsc_edges.shape[0] > 0
    np.testing.assert_array_equal(machine.move(nodes, z), FscPolicy(spec).move(nodes, z))
    explicit = spec.fsc_edges
    np.testing.assert_array_equal(machine.move(explicit[:, 0], explicit[:, 1]), explicit[:, 2])
