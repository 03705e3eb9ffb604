"""Coverage of the initial belief: `check --initial robust` against the default estimate.

Run:  python benchmarks/bench_initial_coverage.py [--trials 500] [--series 2,4,8,32] [--length 1500]

For each number of series, ``--trials`` learned models are built from simulated runs of a known
3-state chain with a known b0 (``learning.synthetic.chain_counts`` / ``counts_model``: transitions
well estimated from long series, b0 from their few first states; beta-binomial intervals at
delta 0.05). It reports how often the bracket of ``P=? [ F<=8 "goal" ]`` holds the true value with
the robust initial belief (stated confidence 0.90) and with the estimated b0 (stated 0.95, but
conditional on b0), and the median widths.
"""

from __future__ import annotations

import argparse
import sys

from timing import pin_blas_threads

pin_blas_threads()

import numpy as np  # noqa: E402

from pctl_varpomdp.checking import check  # noqa: E402
from pctl_varpomdp.learning.synthetic import chain_counts, counts_model  # noqa: E402

P_TRUE = np.array([[0.97, 0.02, 0.01], [0.05, 0.55, 0.4], [0.3, 0.2, 0.5]])
B0_TRUE = np.array([0.6, 0.4, 0.0])
HORIZON = 8


def true_value() -> float:
    Q, v = P_TRUE.copy(), np.array([0.0, 0.0, 1.0])
    Q[2] = [0.0, 0.0, 1.0]
    for _ in range(HORIZON):
        v = Q @ v
    return float(B0_TRUE @ v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=500)
    ap.add_argument("--series", default="2,4,8,32")
    ap.add_argument("--length", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    truth, formula = true_value(), f'P=? [ F<={HORIZON} "goal" ]'
    streams = np.random.SeedSequence(args.seed).spawn(len(args.series.split(",")))
    print(f"true value {truth:.6f}; {args.trials} trials per row, series of {args.length} steps, delta 0.05")
    print("series  robust coverage (stated)  width   estimate coverage (stated)  width")
    for n, stream in zip(map(int, args.series.split(",")), streams):
        rng = np.random.default_rng(stream)
        hits, widths = np.zeros(2), [[], []]
        for _ in range(args.trials):
            m = counts_model(*chain_counts(rng, P_TRUE, B0_TRUE, n, args.length), 0.05, goal=2)
            for j, r in enumerate((check(m, formula, initial="robust"), check(m, formula))):
                hits[j] += r.lower <= truth <= r.upper
                widths[j].append(r.upper - r.lower)
        print(f"{n:6d}  {hits[0] / args.trials:8.3f} (0.90)           {np.median(widths[0]):.3f}   "
              f"{hits[1] / args.trials:8.3f} (0.95)             {np.median(widths[1]):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
