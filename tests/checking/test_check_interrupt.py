"""Ctrl-C during ``check``: the properties already checked are returned in full, the running one
with the bracket reached so far and ``interrupted``, the rest not at all (library and CLI, exit 130);
an engine hands over its partial bracket through ``checking.interrupt.offer``."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

from pctl_varpomdp import check, model_from_dict
from pctl_varpomdp.checking import CheckInterrupted, check_properties, interrupt
from pctl_varpomdp.logic import parse_properties
from tests.processes import HAVE_PROC


def _pomdp(S=24, A=3, Z=4, seed=1):
    rng = np.random.default_rng(seed)
    states = [f"s{i}" for i in range(S)]
    T = {}
    for a in range(A):
        M = rng.dirichlet(np.full(S, 0.3), size=S)
        M[M < 0.02] = 0.0
        M /= M.sum(1, keepdims=True)
        T[f"a{a}"] = M.tolist()
    obs = {s: f"z{rng.integers(Z)}" for s in states}
    return {"format": "var-pomdp/1", "name": "slow", "states": states, "actions": list(T),
            "labels": {"goal": ["s0", "s1"]}, "transitions": T, "initial": {"belief": {"s5": 1.0}},
            "observations": {"discrete": sorted(set(obs.values())), "probs": obs}}


PROPS = 'Pmax=? [ F<=0 "goal" ]; P<=0.9 [ X "goal" ]; Pmax=? [ F<=60 "goal" ]; Pmin=? [ F "goal" ]'


def _discrete_until(monkeypatch, until) -> None:
    """The checker's engine for discrete observations with ``until`` in place of the belief search."""
    import dataclasses

    from pctl_varpomdp.checking import checker, discrete_pomdp
    engines = tuple(dataclasses.replace(e, until=until) if e is discrete_pomdp.ENGINE else e for e in checker.ENGINES)
    monkeypatch.setattr(checker, "ENGINES", engines)


def test_engine_offer_reaches_the_interrupted_result(monkeypatch):
    """An engine that offered [0.2, 0.7] for Pmin of the until and was then interrupted: the G
    property (a negated until) gets the complement [0.3, 0.8]; the first property is kept."""
    def engine(*args, **kwargs):
        interrupt.offer(0.2, 0.7, "engine test offer")
        raise KeyboardInterrupt

    model = model_from_dict(_pomdp(S=6))
    _discrete_until(monkeypatch, engine)
    pf = parse_properties('P<=0.9 [ X "goal" ]; Pmax=? [ G !"goal" ]; Pmax=? [ F "goal" ]')
    with pytest.raises(CheckInterrupted) as info:
        check_properties(model, pf)
    done, stopped = info.value.results
    assert not done.interrupted and done.verdict in ("satisfied", "violated", "unknown")
    assert stopped.interrupted and (stopped.lower, stopped.upper) == pytest.approx((0.3, 0.8))
    assert "engine test offer" in stopped.notes[-1]
    with pytest.raises(CheckInterrupted) as info:
        check(model, 'P>=0.9 [ G !"goal" ]')
    (only,) = info.value.results
    assert only.interrupted and only.verdict == "violated"      # [0.3, 0.8] already decides >= 0.9


def test_interrupt_without_an_engine_offer_gives_the_precomputation_bracket(monkeypatch):
    doc = _pomdp(S=6)
    doc["initial"]["belief"] = {"s0": 0.5, "s5": 0.5}             # half the mass already in goal
    model = model_from_dict(doc)
    _discrete_until(monkeypatch, lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(CheckInterrupted) as info:
        check(model, 'Pmax=? [ F "goal" ]')
    (r,) = info.value.results
    assert r.interrupted and r.lower == pytest.approx(0.5) and r.lower <= 0.5 and r.upper == 1.0


@pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals")
def test_ctrl_c_prints_finished_results_and_exits_130(run_cli, tmp_path):
    path = tmp_path / "slow.json"
    path.write_text(json.dumps(_pomdp()))
    proc = run_cli.start("check", "--json", path, PROPS)
    time.sleep(6.0)
    assert proc.poll() is None, "the check finished before it could be interrupted"
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted:" in err
    doc = json.loads(out)
    assert doc["interrupted"] is True
    props = doc["properties"]
    flags = [p["interrupted"] for p in props]
    # finished ones first (each exactly what a run of that property alone gives), then at most one running
    assert flags == sorted(flags) and flags.count(True) <= 1
    assert len(props) + len(doc["unchecked"]) == 4
    model = model_from_dict(_pomdp())
    for p in props:
        if not p["interrupted"]:
            alone = check(model, p["formula"])
            assert (p["lower"], p["upper"], p["verdict"]) == (alone.lower, alone.upper, alone.verdict)
        else:
            assert 0.0 <= p["lower"] <= p["upper"] <= 1.0 and "interrupted (Ctrl-C)" in p["notes"][-1]
    table = run_cli.start("check", path, PROPS)
    time.sleep(6.0)
    os.killpg(table.pid, signal.SIGINT)
    out, err = table.communicate(timeout=120)
    assert table.returncode == 130 and "model: slow" in out and "not checked" in err
