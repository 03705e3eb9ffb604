"""The demo's loop: which multiple it collects, how much data, when it stops."""

from __future__ import annotations

import numpy as np

from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.examples import driving
from pctl_varpomdp.examples.more_data import choose_multiple, collect_until_decided
from pctl_varpomdp.learning.build import build_model
from pctl_varpomdp.model.counts import recorded_counts


def _result(name, verdict, needed=None, projected=True):
    details = {"data_needed": needed} if projected else {}
    return CheckResult(name=name, formula="P<=0.2 [ F<=3 \"off_lane\" ]", verdict=verdict, details=details)


def test_choose_multiple_serves_every_verdict_within_the_budget():
    results = [_result("a", "unknown", 10), _result("b", "unknown", 2), _result("c", "unknown", None),
               _result("d", "satisfied", projected=False), _result("e", "unknown", 100)]
    assert choose_multiple(results, 20)[0::2] == (10, ("a", "b"))
    m, reason, names = choose_multiple(results, 5)
    assert (m, names) == (2, ("b",))
    m, reason, _ = choose_multiple([_result("e", "unknown", 100)], 50)
    assert m is None and "100x" in reason and "beyond the budget" in reason
    assert choose_multiple([_result("c", "unknown", None)], 50)[0] is None
    assert choose_multiple([_result("d", "satisfied", projected=False)], 50)[1].startswith("no unknown")


def _model():
    sc = driving.default_scenario()
    demos = driving.simulate(sc, [120, 120], rng=np.random.default_rng(3))
    segs = [np.where(np.arange(len(d.modes)) >= 1, d.modes, -1) for d in demos]
    return build_model(lags=sc.lags[:, None], offsets=sc.offsets, covs=sc.covs, segmentations=segs,
                       series=[d.observations for d in demos], actions=[d.actions for d in demos],
                       action_names=sc.actions, labels={"off_lane": [3]}, delta=0.01, name="m")


def test_rounds_collect_what_is_asked_and_stop_when_nothing_is_left(tmp_path):
    model = _model()
    answers = iter([[_result("a", "unknown", 2)], [_result("a", "satisfied", projected=False)]])
    seen = []

    def check(m):
        seen.append(m)
        return next(answers)

    more = collect_until_decided(model, [_result("a", "unknown", 3)], check, base_series=2, length=120,
                                 max_total=20, data_dir=tmp_path)
    assert [r.multiple for r in more.rounds] == [3, 2]
    # round 1: (3 - 1) x 2 series; round 2: (2 - 1) x (3 x 2) series
    assert [r.demonstrations for r in more.rounds] == [4, 6]
    assert [r.total_multiple for r in more.rounds] == [3, 6]
    assert more.final.model is seen[-1] and more.stopped.startswith("no unknown verdict")
    first, second = (recorded_counts(r.model).sum() for r in more.rounds)
    assert first == recorded_counts(model).sum() + more.rounds[0].transitions
    assert second == first + more.rounds[1].transitions


def test_budget_limits_the_multiple(tmp_path):
    model = _model()
    more = collect_until_decided(model, [_result("a", "unknown", 10)], lambda m: [], base_series=2,
                                 max_total=5, data_dir=tmp_path)
    assert more.rounds == () and "beyond the budget" in more.stopped


def test_the_loop_decides_a_verdict_on_the_driving_scenario(tmp_path):
    """Six true-mode demonstrations leave P<=0.2 [F<=10 off_lane] unknown; the rounds collect what the
    projections ask for and the verdict is decided (exact sides only, to stay fast)."""
    from pctl_varpomdp.checking import check_properties
    from pctl_varpomdp.logic import parse_properties

    sc = driving.default_scenario()
    demos = driving.simulate(sc, driving.DEFAULT_LENGTHS, rng=np.random.default_rng(driving.DEFAULT_SEED))
    segs = [np.where(np.arange(len(d.modes)) >= 1, d.modes, -1) for d in demos]
    model = build_model(lags=sc.lags[:, None], offsets=sc.offsets, covs=sc.covs, segmentations=segs,
                        series=[d.observations for d in demos], actions=[d.actions for d in demos],
                        action_names=sc.actions, labels={"off_lane": [3]}, delta=0.01, name="truth-modes")
    pfile = parse_properties('const int H = 10; "moderate": P<=0.2 [ F<=H "off_lane" ];')
    check = lambda m: check_properties(m, pfile, exact_only=True)  # noqa: E731
    first = check(model)
    assert first[0].verdict == "unknown" and first[0].details["data_needed"] is not None
    more = collect_until_decided(model, first, check, base_series=len(demos), data_dir=tmp_path)
    assert more.final is not None and more.final.results[0].verdict == "satisfied"
    assert more.final.total_multiple <= 50
    assert "data_needed" not in more.final.results[0].details    # decided: nothing to project
