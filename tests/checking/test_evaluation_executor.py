"""The checker's Monte Carlo episode batches on an executor: the same count whichever executor runs
them, and a Clopper-Pearson bracket that holds the exact value of a blind policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pctl_varpomdp.checking import belief as bf
from pctl_varpomdp.checking.evaluation import evaluate_policy
from pctl_varpomdp.checking.pbvi import PbviPolicy
from pctl_varpomdp.learning.workers import LocalExecutor
from pctl_varpomdp.model.io import load_model

MODEL = load_model(Path(__file__).resolve().parents[2] / "specs" / "paper-example.json")
K = 4


def _evaluate(executor, seed=5):
    fail = np.asarray(MODEL.labels["Fail"])
    trans = bf.absorbing_transitions(MODEL.transition_tensor, fail)
    S = MODEL.num_states
    blind = PbviPolicy(alphas=(np.zeros((1, S)),) * K, actions=(np.array([1]),) * K, maximize=True, mode="history")
    b0 = np.asarray(MODEL.initial_belief, dtype=float)
    ev = evaluate_policy(np.random.default_rng(seed), trans, MODEL.observations, b0, MODEL.initial_history, blind,
                         fail, episodes=3000, delta=1e-6, chunk=700, executor=executor)
    exact = float(b0 @ np.linalg.matrix_power(trans[1], K) @ fail)   # always a2: a Markov chain
    return ev, exact


def test_episode_batches_give_the_same_count_on_any_executor_and_a_sound_bracket():
    one, exact = _evaluate(LocalExecutor(1))
    two, _ = _evaluate(LocalExecutor(2))
    assert one == two
    assert one.lower <= exact <= one.upper and 0 < one.successes < one.episodes
    other, _ = _evaluate(LocalExecutor(1), seed=6)      # another seed: other episodes
    assert other.successes != one.successes
