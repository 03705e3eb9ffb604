"""Controller runtime: one belief update + one action per step, median over steps (docs/controllers.md).

Run:  python benchmarks/bench_controller.py [--threads 1] [--modes 40] [--dim 12] [--order 2]
                                           [--vectors 64] [--steps 20000]

BLAS threads are pinned (OMP/OPENBLAS/MKL_NUM_THREADS, default 1) before numpy is imported.  The
controller is a synthetic VAR controller (random stable AR modes, random alpha vectors per stage,
3 actions), run through the public runtime (`Controller.observe` then `Controller.act`) on
observations simulated from its own model; the figure is the median wall time of one
observe + act pair (target: under 50 us for 40 modes, 12-dim order-2 observations).
"""

from __future__ import annotations

import argparse
import sys

from timing import pin_blas_threads

THREADS = pin_blas_threads(sys.argv)

import time  # noqa: E402

import numpy as np  # noqa: E402

from pctl_varpomdp.controller.format import ControllerSpec  # noqa: E402
from pctl_varpomdp.controller.runtime import Controller  # noqa: E402


def synthetic_spec(rng: np.random.Generator, S: int, n: int, r: int, K: int, horizon: int, A: int = 3
                   ) -> ControllerSpec:
    """A VAR controller with random (stable) modes and random alpha vectors."""
    T = rng.dirichlet(np.ones(S) * 0.3, size=(A, S))
    lags = rng.normal(scale=0.3 / (n * r) ** 0.5, size=(S, r, n, n))
    L = rng.normal(scale=0.2, size=(S, n, n))
    covs = L @ L.transpose(0, 2, 1) + 0.1 * np.eye(n)
    return ControllerSpec(
        kind="var", property="Pmax=? [ F<=H \"goal\" ]", objective="max", horizon=horizon,
        states=tuple(f"m{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(A)),
        model_name="synthetic", model_sha256="-", initial_belief=np.full(S, 1.0 / S), transitions=T, decided=np.zeros(S, bool),
        lags=lags, offsets=rng.normal(size=(S, n)), covs=covs, initial_history=np.zeros((r, n)),
        alphas=tuple(rng.random((K, S)) for _ in range(horizon)),
        vector_actions=tuple(rng.integers(0, A, K) for _ in range(horizon)))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--modes", type=int, default=40)
    p.add_argument("--dim", type=int, default=12)
    p.add_argument("--order", type=int, default=2)
    p.add_argument("--vectors", type=int, default=64, help="alpha vectors per stage")
    p.add_argument("--steps", type=int, default=20000)
    args = p.parse_args()
    rng = np.random.default_rng(0)
    horizon = 100
    spec = synthetic_spec(rng, args.modes, args.dim, args.order, args.vectors, horizon)
    c = Controller(spec)
    # the work of an update does not depend on the observation's value
    obs = rng.normal(size=(args.steps, args.dim))
    times = np.empty(args.steps)
    c.reset()
    c.act()
    for i in range(args.steps):
        if c.steps_left == 0:
            c.reset()
            c.act()
        t0 = time.perf_counter()
        c.observe(obs[i])
        if c.steps_left:
            c.act()
        times[i] = time.perf_counter() - t0
    med = float(np.median(times)) * 1e6
    print(f"controller runtime: {args.modes} modes, {args.dim}-dim order-{args.order} observations, "
          f"{args.vectors} alpha vectors per stage, {THREADS} BLAS thread(s)")
    print(f"  observe + act: median {med:.1f} us, 90th percentile {np.percentile(times, 90) * 1e6:.1f} us "
          f"over {args.steps} steps (target < 50 us)")


if __name__ == "__main__":
    main()
