"""The discrete controller is the plan behind the belief search's bound (docs/controllers.md).

On Storm's mazes, where the search converges, the synthesised controller's exact certificate is the
bound ``check`` prints (the lower one of ``Pmax``, the upper one of ``Pmin``); an independent brute force
of the runtime (tests/controller/test_certificate.py) lies in the certificate.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pctl_varpomdp import check, load_model
from pctl_varpomdp.controller import Controller, synthesize
from pctl_varpomdp.controller.evaluation import policy_partition, until_query

from .test_certificate import _brute_force

ROOT = Path(__file__).resolve().parents[2]
MAZE = ROOT / "tests" / "model" / "storm" / "maze_2.drn"
CONCISE = ROOT / "tests" / "checking" / "storm_pomdp" / "maze_concise.drn"


@pytest.mark.parametrize("path, prop, brute", [
    (MAZE, 'Pmax=? [ !"bad" U<=6 "goal" ]', True),
    (MAZE, 'Pmax=? [ F "goal" ]', False),
    (CONCISE, 'Pmax=? [ F<=10 "goal" ]', False),
    (CONCISE, 'Pmin=? [ F<=10 "goal" ]', False),
    (CONCISE, 'Pmax=? [ F<=5 "goal" ]', True),
    (CONCISE, 'Pmin=? [ F<=5 "goal" ]', True),
    (CONCISE, 'Pmax=? [ F "goal" ]', False),
])
def test_certificate_of_the_synthesised_plan_is_the_checkers_printed_bound(path, prop, brute):
    model = load_model(path)
    res = synthesize(model, prop, time_limit=10)
    cert = res.spec.certificate
    assert res.spec.source == "plan" and cert.exact
    printed = check(model, prop, time_limit=10)
    assert printed.upper - printed.lower < 1e-8          # the search converged on these
    q = until_query(model, prop, require_optimum=True)
    inner = printed.lower if q.maximize else printed.upper
    assert cert.bound == pytest.approx(inner, abs=1e-9)
    # never worse than the bound it stands behind (beyond rounding)
    assert (cert.bound >= inner - 1e-9) if q.maximize else (cert.bound <= inner + 1e-9)
    if brute:
        part = policy_partition(model, q)
        value = _brute_force(model, Controller(res.spec), part.yes, part.no, q.horizon, "discrete")
        assert cert.lower - 1e-12 <= value <= cert.upper + 1e-12
        assert value == pytest.approx(inner, abs=1e-9)
