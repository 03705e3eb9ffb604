"""Wall time of the checks whose work must stay bounded however large the input asks for.

    python benchmarks/bench_bounded_work.py [--repeat 5]

The unit tests (tests/checking/test_checking_soundness.py) assert what these cases return; how
long they take is measured here (median of ``--repeat`` runs, one BLAS thread), since a timed
assertion in a unit test fails on a loaded machine rather than on slow code.
"""

from __future__ import annotations

import argparse

from timing import median_time, pin_blas_threads

pin_blas_threads()

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from pctl_varpomdp.checking import check, mdp  # noqa: E402
from pctl_varpomdp.checking.beliefset import farthest_point_order  # noqa: E402
from pctl_varpomdp.checking.partition import until_partition  # noqa: E402
from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp  # noqa: E402


def _model(transitions, labels, *, observed: bool = True) -> VarPomdp:
    """A point model from dense (S, S) matrices; zero-lag unit-variance observations unless observed."""
    S = transitions[0].shape[0]
    obs = None if observed else ObservationModel(np.zeros((S, 0, 1, 1)), np.arange(S, dtype=float)[:, None],
                                                 np.ones((S, 1, 1)))
    b0 = np.eye(S)[0]
    return VarPomdp(tuple(f"s{i}" for i in range(S)), tuple(f"a{i}" for i in range(len(transitions))),
                    tuple(sp.csr_array(T) for T in transitions), labels, b0, observations=obs)


def _cases():
    # the paper's three-state MDP, and the slow POMDP and random POMDP of the unit tests
    paper = _model([np.array([[0.2, 0.7, 0.1], [0.2, 0.5, 0.3], [0, 0, 1.0]]),
                    np.array([[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0, 0, 1.0]])],
                   {"Fail": np.array([False, False, True])})
    part = until_partition(paper, np.ones(3, bool), paper.label_mask("Fail"), None, maximize=False, prob1=False)
    slow = _model([np.array([[0.999, 0.0005, 0.0005], [0, 1, 0], [0, 0, 1]]),
                   np.array([[0.998, 0.0015, 0.0005], [0, 1, 0], [0, 0, 1]])],
                  {"g": np.array([False, True, False])}, observed=False)
    rng = np.random.default_rng(3)
    rows = [rng.dirichlet(np.ones(50) * 0.3, 50) for _ in range(2)]
    big = _model(rows, {"l0": rng.random(50) < 0.35}, observed=False)
    cand, sel = rng.dirichlet(np.ones(6), 20_000), rng.dirichlet(np.ones(6), 5_000)
    return {
        "POMDP F<=100000 (planning prefix capped)":
            lambda: check(slow, 'Pmax=? [ F<=100000 "g" ]', episodes=200, belief_points=4, samples=10),
        "MDP bounded until, k = 10^9 (fixpoint stop)":
            lambda: mdp.bounded_until_values(paper, part, 10**9, maximize=False),
        "10^5 belief points requested (PBVI refused by memory)":
            lambda: check(big, 'Pmax=? [ F<=60 "l0" ]', belief_points=100_000, episodes=100, samples=10),
        "farthest-point order, 20000 candidates x 5000 points":
            lambda: farthest_point_order(cand, sel, 8),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    for name, run in _cases().items():
        timed = median_time(run, args.repeat)
        print(f"{name:58s} median {timed.wall:7.3f} s (max {timed.max:.3f} s)")


if __name__ == "__main__":
    main()
