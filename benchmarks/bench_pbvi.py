"""PBVI performance: backup contraction GFLOP/s vs numpy's GEMM, linearity in L and |A|, episodes/s.

Run:  python benchmarks/bench_pbvi.py [--threads 1] [--quick]

BLAS threads are pinned (OMP/OPENBLAS/MKL_NUM_THREADS, default 1) before numpy is
imported, so the GEMM reference and the backup use the same number of threads.
Figures are medians over repeats, except --full-plan (one run) and the full-size backup
of each mode (one timed run without warm-up; the median of three after a warm-up with
--quick).  "Contraction GFLOP/s" counts the floating
point operations of the classification products actually done (2 * rows * S *
points * |A| * K per block) and divides by the wall time of the whole backup
(likelihoods, products, argmax, region averages, alpha assembly included).
"""

from __future__ import annotations

import argparse
import sys

from timing import Timing, median_time, pin_blas_threads

THREADS = pin_blas_threads(sys.argv)

import numpy as np  # noqa: E402

from pctl_varpomdp.checking import belief as bf  # noqa: E402
from pctl_varpomdp.checking import evaluation, pbvi  # noqa: E402
from pctl_varpomdp.checking.pbvi import BeliefPoints  # noqa: E402
from pctl_varpomdp.model.varpomdp import ObservationModel  # noqa: E402


CPU_TIME = False   # --cpu-time: figures in process CPU time instead of wall time


def seconds(timed: Timing) -> float:
    return timed.cpu if CPU_TIME else timed.wall


def median_seconds(fn, repeats) -> float:
    """Median seconds of ``fn()`` (wall time, or process CPU time with --cpu-time)."""
    return seconds(median_time(fn, repeats))


def gemm_rate(repeats=5) -> float:
    rng = np.random.default_rng(0)
    a, b = rng.random((2000, 2000)), rng.random((2000, 2000))
    a @ b
    return 2 * 2000 ** 3 / median_seconds(lambda: a @ b, repeats) / 1e9


def random_model(rng, s, a, n, r, goal_states=2):
    t = rng.random((a, s, s)) ** 4
    t[:, :, -goal_states:] += 0.02
    t /= t.sum(axis=2, keepdims=True)
    g = rng.standard_normal((s, n, n)) / np.sqrt(n)
    obs = ObservationModel(0.6 * rng.standard_normal((s, r, n, n)) / (n * max(1, r)) ** 0.5,
                           rng.standard_normal((s, n)), g @ g.transpose(0, 2, 1) + 0.5 * np.eye(n))
    yes = np.zeros(s, bool)
    yes[-1] = True
    no = np.zeros(s, bool)
    no[-2] = True
    return bf.absorbing_transitions(t, yes | no), obs, yes


def random_alphas(rng, k, yes, no):
    alphas = rng.random((k, yes.size))
    alphas[:, yes], alphas[:, no] = 1.0, 0.0
    return alphas


def backup_rate(rng, s, a, l, m, k, mode, n=4, r=1, repeats=3, warmup=True, seed=7):
    """(seconds, GFLOP/s) of one backup with K random alpha vectors at M random points.

    The model, points and alphas come from ``seed`` (a 3-action model, first ``a`` actions
    kept), so runs that differ in L or |A| differ in nothing else.
    """
    fixed = np.random.default_rng(seed)
    trans, obs, yes = random_model(fixed, s, max(3, a), n, r)
    trans = trans[:a]
    no = np.zeros(s, bool)
    no[-2] = True
    alphas = random_alphas(fixed, k, yes, no)
    beliefs = fixed.dirichlet(np.ones(s) * 0.3, size=m)
    hist = fixed.standard_normal((m, r, n))
    noise = rng.standard_normal((s, l, n))
    lik_bytes = 0 if mode == "paper" else 8 * 4 * s * s * l
    counter = pbvi._Counter()

    def run():
        lik = pbvi.likelihood_source(obs, mode, hist, noise)
        pbvi.backup(alphas, beliefs, trans, lik, l, maximize=True, counter=counter, lik_bytes_per_point=lik_bytes)
    if warmup:
        run()
        counter.flops = 0.0
    sec = median_seconds(run, repeats)
    flops = counter.flops / repeats
    return sec, flops / sec / 1e9


def full_plan(rng, s, a, l, m, horizon, mode, n=4, r=1):
    trans, obs, yes = random_model(rng, s, a, n, r)
    points = [BeliefPoints(np.vstack([np.eye(s), rng.dirichlet(np.ones(s) * 0.3, size=m - s)]),
                           rng.standard_normal((m, r, n))) for _ in range(horizon)]
    timed = median_time(lambda: pbvi.plan(trans, obs, yes.astype(float), points, l, mode=mode, maximize=True,
                                          rng=rng), 1)
    res, sec = timed.result, seconds(timed)
    return sec, res.flops / sec / 1e9, [al.shape[0] for al in res.policy.alphas]


def episodes_rate(rng, s=50, a=3, n=12, r=2, horizon=10, episodes=10_000, repeats=3):
    trans, obs, yes = random_model(rng, s, a, n, r)
    points = [BeliefPoints(np.vstack([np.eye(s), rng.dirichlet(np.ones(s) * 0.3, size=50)]),
                           rng.standard_normal((s + 50, r, n))) for _ in range(horizon)]
    policy = pbvi.plan(trans, obs, yes.astype(float), points, 32, mode="history", maximize=True, rng=rng).policy
    b0 = np.zeros(s)
    b0[:5] = 0.2
    h0 = np.zeros((r, n))

    def run():
        evaluation.evaluate_policy(np.random.default_rng(1), trans, obs, b0, h0, policy, yes, episodes=episodes,
                                   delta=0.01)
    run()
    sec = median_seconds(run, repeats)
    return episodes / sec, sec


def ar1_model(h0):
    """The history-dependence example of docs/semantics.md (same as tests/checking/test_pbvi_bounds.py)."""
    import scipy.sparse as sp
    from pctl_varpomdp.model.varpomdp import VarPomdp
    t = np.zeros((3, 4, 4))
    t[0] = np.eye(4)
    t[1, 0, 2], t[1, 0, 0], t[1, 1, 3] = 0.9, 0.1, 1.0
    t[2, 1, 2], t[2, 1, 1], t[2, 0, 3] = 0.9, 0.1, 1.0
    t[1:, 2, 2] = t[1:, 3, 3] = 1.0
    obs = ObservationModel(np.array([0.9, -0.9, 0.0, 0.0]).reshape(4, 1, 1, 1), np.zeros((4, 1)), np.ones((4, 1, 1)))
    return VarPomdp(("plus", "minus", "goal", "fail"), ("wait", "go_plus", "go_minus"),
                    tuple(sp.csr_array(x) for x in t), {"goal": np.array([0, 0, 1, 0], bool)},
                    np.array([0.5, 0.5, 0, 0]), obs, np.array([[h0]]))


def random_pomdp(seed, zero_lags=False, s=6):
    """``s`` states (goal last), 3 specialist actions, 2-D AR(1) observations."""
    import scipy.sparse as sp
    from pctl_varpomdp.model.varpomdp import VarPomdp
    rng = np.random.default_rng(seed)
    a, n = 3, 2
    t = rng.random((a, s, s)) ** 2
    t[:, :, -1] += 1.5 * ((np.arange(s)[None, :] % a) == np.arange(a)[:, None])
    t[:, -1, :] = 0
    t[:, -1, -1] = 1
    t /= t.sum(axis=2, keepdims=True)
    lags = np.zeros((s, 1, n, n)) if zero_lags else 0.6 * rng.standard_normal((s, 1, n, n))
    g = rng.standard_normal((s, n, n))
    obs = ObservationModel(lags, rng.standard_normal((s, n)), 0.3 * g @ g.transpose(0, 2, 1) + 0.2 * np.eye(n))
    b0 = np.r_[np.full(s - 1, 1 / (s - 1)), 0.0]
    return VarPomdp(tuple(f"s{i}" for i in range(s)), tuple(f"a{i}" for i in range(a)),
                    tuple(sp.csr_array(x) for x in t), {"goal": np.arange(s) == s - 1}, b0, obs,
                    rng.standard_normal((1, n)))


def compare_modes():
    """Certified lower bounds of both modes (default sizes, seed 0) on models with known structure."""
    from pathlib import Path
    from pctl_varpomdp.checking import partition
    from pctl_varpomdp.checking.options import CheckOptions
    from pctl_varpomdp.checking.pomdp import bound_until_pomdp
    from pctl_varpomdp.model.io import load_model
    specs = Path(__file__).resolve().parent.parent / "specs"
    cases = []
    for h0 in (0.0, 5.0):
        cases.append((f"AR(1) example, h0={h0:g}, k=3", ar1_model(h0), "goal", 3))
    for name in ("paper-example.json", "paper-example-3d.json"):
        cases.append((f"{name}, k=4", load_model(specs / name), "Fail", 4))
    for seed in range(4):
        cases.append((f"random 6-state AR(1) #{seed}, k=5", random_pomdp(seed), "goal", 5))
    for seed in range(2):
        cases.append((f"random 6-state zero-lag #{seed}, k=5", random_pomdp(100 + seed, True), "goal", 5))
    print(f"{'model':38s} {'blind':>7s} {'QMDP':>7s} {'paper lower':>12s} {'history lower':>14s}")
    for name, model, label, k in cases:
        part = partition.until_partition(model, np.ones(model.num_states, bool), model.labels[label], k,
                                         maximize=True)
        low = {}
        for mode in ("paper", "history"):
            r = bound_until_pomdp(model, part, k, maximize=True, options=CheckOptions().with_(mode=mode),
                                  rng=np.random.default_rng(0))
            low[mode] = r
        print(f"{name:38s} {low['paper'].blind.value:7.4f} {low['paper'].bracket.upper:7.4f} "
              f"{low['paper'].bracket.lower:12.4f} {low['history'].bracket.lower:14.4f}")


def sweep_defaults():
    """Certified lower bound and CPU seconds vs belief points M and samples L (history mode)."""
    from pctl_varpomdp.checking import partition
    from pctl_varpomdp.checking.options import CheckOptions
    from pctl_varpomdp.checking.pomdp import bound_until_pomdp
    cases = [("AR(1) h0=0, k=3", ar1_model(0.0), 3), ("AR(1) h0=0, k=6", ar1_model(0.0), 6),
             ("random 6-state #3, k=5", random_pomdp(3), 5), ("random 15-state #0, k=8", random_pomdp(0, s=15), 8)]
    for name, model, k in cases:
        part = partition.until_partition(model, np.ones(model.num_states, bool), model.labels["goal"], k,
                                         maximize=True)
        print(name)
        for m in (16, 32, 64, 128):
            cells = []
            for l in (50, 100, 200, 400):
                opts = CheckOptions().with_(belief_points=m, samples=l)
                timed = median_time(lambda: bound_until_pomdp(model, part, k, maximize=True, options=opts,
                                                              rng=np.random.default_rng(0)), 1)
                cells.append(f"L={l}: {timed.result.bracket.lower:.4f} ({timed.cpu:.2f}s)")
            print(f"  M={m:3d}  " + "  ".join(cells))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads (pinned before numpy is imported)")
    ap.add_argument("--quick", action="store_true", help="smaller sizes for a smoke run")
    ap.add_argument("--full-plan", action="store_true", help="also time the complete k=10 plan (minutes)")
    ap.add_argument("--sweep", action="store_true", help="only sweep belief points and samples (defaults)")
    ap.add_argument("--modes", action="store_true", help="only compare the certified lower bounds of the two modes")
    ap.add_argument("--cpu-time", action="store_true",
                    help="time with process CPU time (fair on a shared machine when threads = 1)")
    args = ap.parse_args()
    global CPU_TIME
    CPU_TIME = args.cpu_time
    if args.modes:
        compare_modes()
        return
    if args.sweep:
        sweep_defaults()
        return
    rng = np.random.default_rng(0)
    m, l, s, a, k = (100, 100, 20, 3, 100) if args.quick else (500, 500, 50, 3, 500)
    print(f"BLAS threads pinned to {THREADS}; numpy {np.__version__}; clock: "
          f"{'process CPU time' if args.cpu_time else 'wall time'}")
    g64 = gemm_rate()
    print(f"numpy float64 2000x2000 matmul: {g64:.1f} GFLOP/s")
    for mode in ("paper", "history"):
        sec, rate = backup_rate(rng, s, a, l, m, k, mode, repeats=1 if not args.quick else 3,
                                warmup=args.quick)
        print(f"backup [{mode:7s}] M={m} L={l} |S|={s} |A|={a} K={k}: {sec:.2f} s/stage, "
              f"{rate:.1f} GFLOP/s = {rate / g64:.2f} x float64 matmul")
    print("linearity (history mode, M=%d, K=%d):" % (m // 4, k // 2))
    base = None
    for ll in (l // 4, l // 2, l):
        sec, _ = backup_rate(rng, s, a, ll, m // 4, k // 2, "history", repeats=3)
        base = base or sec / ll
        print(f"  L={ll:4d}: {sec:.2f} s  (time/L relative to L={l // 4}: {sec / ll / base:.2f})")
    # History-mode likelihoods do not depend on |A|, so the cost is affine in |A|: report the
    # increments, and the paper mode (shared likelihoods) where the contraction is everything.
    for mode in ("history", "paper"):
        times = [backup_rate(rng, s, aa, l // 2, m // 4, k // 2, mode, repeats=3)[0] for aa in (1, 2, 3)]
        print(f"  [{mode}] |A|=1,2,3: " + ", ".join(f"{t:.2f} s" for t in times)
              + f"; increments {times[1] - times[0]:.2f} s, {times[2] - times[1]:.2f} s per extra action")
    if args.full_plan:
        for mode in ("paper", "history"):
            sec, rate, sizes = full_plan(rng, s, a, l, m, 10, mode)
            print(f"full plan [{mode}] k=10: {sec:.1f} s, {rate:.1f} GFLOP/s = {rate / g64:.2f} x matmul, "
                  f"alpha set sizes {sizes}")
    eps, sec = episodes_rate(rng, horizon=10, episodes=2000 if args.quick else 10_000)
    print(f"Monte Carlo evaluation (|S|=50, n=12, order 2, |A|=3, k=10): {eps:,.0f} episodes/s ({sec:.2f} s)")


if __name__ == "__main__":
    main()
