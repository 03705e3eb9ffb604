"""Action-free VAR-POMDPs (one action): the exact chain check of checking/hidden_chain.py.

Run:  python benchmarks/bench_hidden_chain.py [--modes 10] [--horizon 256] [--runs 5]

Builds a learned-style interval model with ``--modes`` modes, one action and AR(1) emissions in 12
channels (transition counts from a simulated sticky chain of 6 series x 400 rows, beta-binomial
intervals at delta 0.01, via ``learning.build.build_model``), and times ``check`` of
``P=? [ F<=H "goal" ]`` on it and on its point model (median over ``--runs``, BLAS pinned to one
thread). Before the action-free branch this property ran PBVI (about 42 s at k = 256 on a comparable
10-mode model, printing an eps_B that meant nothing there).
"""

from __future__ import annotations

import argparse
import sys

from timing import median_time, pin_blas_threads

pin_blas_threads()

import numpy as np  # noqa: E402

from pctl_varpomdp.checking import check  # noqa: E402
from pctl_varpomdp.learning.build import build_model  # noqa: E402
from pctl_varpomdp.model.transforms import point_model  # noqa: E402


def learned_style_model(modes: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(modes, 0.3), size=modes) * 0.2 + 0.8 * np.eye(modes)   # sticky
    segs, series = [], []
    for _ in range(6):
        z = np.empty(400, dtype=int)
        z[0] = rng.integers(modes)
        for t in range(1, 400):
            z[t] = rng.choice(modes, p=P[z[t - 1]])
        z[0] = -1                                  # the AR(1) conditioning row
        segs.append(z)
        series.append(rng.normal(size=(400, 12)))
    return build_model(lags=np.zeros((modes, 1, 12, 12)), offsets=rng.normal(size=(modes, 12)),
                       covs=np.broadcast_to(np.eye(12), (modes, 12, 12)).copy(), segmentations=segs,
                       series=series, actions=None, labels={"goal": [modes - 1]}, delta=0.01, name="bench")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", type=int, default=10)
    ap.add_argument("--horizon", type=int, default=256)
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args(argv)
    model = learned_style_model(args.modes)
    formula = f'P=? [ F<={args.horizon} "goal" ]'
    for name, m in (("interval", model), ("point", point_model(model))):
        timed = median_time(lambda: check(m, formula), args.runs)
        r = timed.result
        print(f"{name:8s} {args.modes} modes k={args.horizon}: [{r.lower:.12f}, {r.upper:.12f}] width "
              f"{r.upper - r.lower:.2e} confidence {r.confidence} method {r.method}; median "
              f"{timed.wall * 1000:.1f} ms over {args.runs} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
