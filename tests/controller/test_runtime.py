"""The controller runtime: numpy only, the checker's filter and policy reproduced, the protocol enforced."""

from __future__ import annotations

import subprocess
from pathlib import Path
import sys

import numpy as np
import pytest

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking.pbvi import PbviPolicy
from pctl_varpomdp.controller import synthesize
from pctl_varpomdp.controller.format import ControllerError, spec_from_json
from pctl_varpomdp.controller.runtime import Controller, VarFilter
from pctl_varpomdp.model.varpomdp import ObservationModel

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "benchmarks"))
from bench_controller import synthetic_spec  # noqa: E402


def test_importing_the_runtime_pulls_in_neither_lark_nor_the_checker():
    code = ("import sys; import pctl_varpomdp.controller.runtime as r; "
            "bad = [m for m in sys.modules if m == 'lark' or m.startswith(('lark.', 'pctl_varpomdp.checking', "
            "'pctl_varpomdp.logic', 'scipy'))]; print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def test_var_filter_and_policy_equal_the_checkers(rng=np.random.default_rng(3)):
    """Batched: the runtime's whitened update is the checker's log-space filter, its choice PbviPolicy.act."""
    spec = synthetic_spec(rng, S=6, n=3, r=2, K=5, horizon=4)
    obs_model = ObservationModel(spec.lags, spec.offsets, spec.covs)
    f = VarFilter(spec)
    N = 200
    B = rng.dirichlet(np.ones(6), size=N)
    H = rng.normal(size=(N, 2, 3))
    O = rng.normal(size=(N, 3)) * 2
    acts = rng.integers(0, 3, N)
    mine, h2 = f.update(B, acts, O, H)
    ref = bf.to_linear(bf.update_log(np.log(B), spec.transitions, acts, O, H, obs_model))
    np.testing.assert_allclose(mine, ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(h2, bf.shift_history(H, O))
    pol = PbviPolicy(spec.alphas, spec.vector_actions, True, "history")
    c = Controller(spec)
    for t in (4, 1):
        np.testing.assert_array_equal(c._policy.act(B, t), pol.act(B, t))


def test_runtime_follows_the_checker_filter_along_an_episode(paper_pomdp):
    spec = synthesize(paper_pomdp, 'Pmax=? [ true U<=4 "Fail" ]', episodes=500).spec
    c = Controller(spec)
    c.reset()
    log_b = np.log(np.clip(paper_pomdp.initial_belief, 1e-300, None))[None]
    hist = paper_pomdp.initial_history[None]
    rng = np.random.default_rng(0)
    for _ in range(spec.horizon):
        a = spec.actions.index(c.act())
        o = rng.normal(size=(1, 1))
        log_b = bf.update_log(log_b, spec.transitions, np.array([a]), o, hist, paper_pomdp.observations)
        hist = bf.shift_history(hist, o)
        c.observe(o[0])
        np.testing.assert_allclose(c.belief, bf.to_linear(log_b)[0], atol=1e-12)
    assert c.steps_left == 0


def _small():
    return synthetic_spec(np.random.default_rng(1), S=3, n=2, r=1, K=2, horizon=2)


@pytest.mark.parametrize("calls, message", [
    (lambda c: c.act(), "reset"),
    (lambda c: (c.reset(), c.observe([0.0, 0.0])), "call act"),
    (lambda c: (c.reset(), c.act(), c.act()), "observe"),
    (lambda c: (c.reset(), c.act(), c.observe([0.0])), "shape"),
    (lambda c: (c.reset(), c.act(), c.observe([np.nan, 0.0])), "non-finite"),
    (lambda c: (c.reset(), c.act(), c.observe("x")), "numbers"),
    (lambda c: c.reset(history=np.zeros((2, 2))), "shape"),
    (lambda c: c.reset(observation=1), "history="),
    (lambda c: (c.reset(), c.act(), c.observe([0, 0]), c.act(), c.observe([0, 0]), c.act()), "horizon"),
])
def test_protocol_errors_are_clear(calls, message):
    with pytest.raises(ControllerError, match=message):
        calls(Controller(_small()))


def test_discrete_runtime_needs_its_initial_observation_and_refuses_impossible_ones():
    doc = {"format": "pctl-varpomdp-controller", "version": 1, "kind": "discrete", "property": "p",
           "objective": "max", "horizon": 1, "states": ["a", "b"], "actions": ["go"], "source": "plan",
           "model": {"name": "", "sha256": "-"},
           "filter": {"initial_belief": [0.5, 0.5], "transitions": [[[0, 1], [0, 1]]], "decided": [False, False],
                      "observations": ["x", "y"], "observation_matrix": [[1, 0], [0, 1]], "enabled": [[True], [True]]},
           "policy": {"type": "alpha", "select": "max", "stages": [{"alpha": [[0, 1]], "actions": [0]}]}}
    c = Controller(spec_from_json(doc))
    with pytest.raises(ControllerError, match="initial observation"):
        c.reset()
    c.reset(observation="x")
    np.testing.assert_array_equal(c.belief, [1.0, 0.0])
    assert c.act() == "go"
    with pytest.raises(ControllerError, match="impossible"):
        c.observe("x")
    with pytest.raises(ControllerError, match="unknown observation"):
        c.reset(observation="zz")


def test_an_observation_only_the_world_beyond_a_decided_state_gives_settles_the_property():
    """b is the until's goal (absorbing in the filter); the world leaves it and shows y, which no undecided
    path explains: the controller takes it as the news that the until is decided, not as an error."""
    doc = {"format": "pctl-varpomdp-controller", "version": 1, "kind": "discrete", "property": "p",
           "objective": "max", "horizon": 3, "states": ["a", "b", "c"], "actions": ["go"], "source": "plan",
           "model": {"name": "", "sha256": "-"},
           "filter": {"initial_belief": [1, 0, 0], "transitions": [[[0.5, 0.5, 0], [0, 1, 0], [0, 0, 1]]],
                      "decided": [False, True, False], "observations": ["x", "y", "w"],
                      "observation_matrix": [[1, 0, 0], [0, 0, 1], [0, 1, 0]], "enabled": [[True]] * 3},
           "policy": {"type": "alpha", "select": "max",
                      "stages": [{"alpha": [[0.5, 1, 0]], "actions": [0]}] * 3}}
    c = Controller(spec_from_json(doc))
    c.reset(observation="x")
    c.act()
    c.observe("y")           # impossible from a (it goes to a or b, showing x or w) -> via b, decided
    assert c.decided and c.belief[1] == 1.0
    c.act()
    c.observe("x")           # news-free once decided
    assert c.decided


def test_discrete_runtime_plays_only_actions_the_world_enables():
    """maze_2, horizon 5: after the until is decided (the belief in the bad states) the runtime still acts;
    every action it picks is enabled in the world's state, on episodes simulated here."""
    from pctl_varpomdp import load_model

    model = load_model(Path(__file__).resolve().parents[2] / "tests" / "model" / "storm" / "maze_2.drn")
    c = Controller(synthesize(model, 'Pmax=? [ F<=5 "goal" ]').spec)
    T, O = model.transition_tensor, model.observations.matrix
    rng = np.random.default_rng(11)
    played = 0
    for _ in range(300):
        s = rng.choice(model.num_states, p=model.initial_belief)
        c.reset(observation=int(rng.choice(O.shape[1], p=O[s])))
        while c.steps_left:
            a = model.actions.index(c.act())
            assert model.enabled[s, a], (s, model.actions[a], c.belief)
            s = rng.choice(model.num_states, p=T[a, s])
            c.observe(int(rng.choice(O.shape[1], p=O[s])))
            played += 1
    assert played == 300 * 5


def test_fsc_runtime_draws_its_uniform_nodes_from_its_seed_and_keeps_its_horizon():
    """maze_2 `F "goal"`: the FSC's leaves are the search's uniform policy (the runtime draws from its seed:
    the same seed, the same actions; none without a horizon); a `U<=3` FSC refuses a fourth action."""
    from pctl_varpomdp import load_model

    model = load_model(Path(__file__).resolve().parents[2] / "tests" / "model" / "storm" / "maze_2.drn")
    spec = synthesize(model, 'Pmax=? [ F "goal" ]').spec
    assert spec.fsc_uniform.any() and spec.horizon == 0

    z0 = int(np.flatnonzero(spec.fsc_uniform[spec.fsc_initial])[0])   # an initial observation led to a leaf
    choices = (spec.observation_matrix > 0).T.astype(int) @ spec.enabled.astype(int)
    z = int(np.flatnonzero((choices > 0).sum(axis=1) >= 2)[0])          # ... and z leaves a choice

    def actions(seed):
        c = Controller(spec, seed=seed)
        c.reset(observation=z0)
        assert c.steps_left is None
        out = []
        for _ in range(30):
            out.append(c.act())
            c.observe(z)
        return out

    assert actions(5) == actions(5) != actions(6)
    bounded = Controller(synthesize(model, 'Pmax=? [ F<=3 "goal" ]').spec)
    bounded.reset(observation=0)
    for _ in range(3):
        bounded.act()
        bounded.observe(0)
    with pytest.raises(ControllerError, match="horizon of 3 steps is over"):
        bounded.act()
