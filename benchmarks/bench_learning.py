"""Benchmark of one BP-AR-HMM sweep, split into its parts (time per iteration and per time step).

Data: 2,000 time steps, 12 channels, AR order 1, 12 active modes (synthetic, known modes), as one
series and as 4 series of 500 steps.  The chain starts at the true segmentation so that about 12
modes are active.  Parts: z (FFBS of all series + transition counts), params (eta Gibbs, MNIW Gibbs
of theta + soft evidence, kappa/alpha/gamma/c moves), features (shared flips + birth/death),
split_merge (3 trials).  BLAS is pinned to one thread, so the process CPU time of a part is its
compute time; it is reported next to the wall-clock time, which on a loaded machine includes
time spent waiting for a core.

    python benchmarks/bench_learning.py [--repeats 30]

``--stress DIR`` instead writes a motion-capture-like set (:func:`synthetic.mocap_like`: 6 series of
600-1000 frames, 12 channels, 12 behaviours, Student-t noise, drift; not an AR-HMM) as CSV files in
DIR, runs a default ``pctl-varpomdp learn DIR/seq*.csv --order 1`` and prints the wall time, the
Hamming distance to the true behaviours and the number of modes (``--seed``, ``--similarity``).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from pctl_varpomdp.learning import hyper, mniw  # noqa: E402
from pctl_varpomdp.learning.chain import ChainConfig, ChainData, ChainState  # noqa: E402
from pctl_varpomdp.learning.emission import regressors  # noqa: E402
from pctl_varpomdp.learning.splitmerge import split_merge  # noqa: E402
from pctl_varpomdp.learning.metrics import hamming_distance, num_modes  # noqa: E402
from pctl_varpomdp.learning.synthetic import mocap_like, random_modes, sample_series  # noqa: E402


def make_state(n_series: int, total: int = 2000, K: int = 12, n: int = 12, seed: int = 0) -> ChainState:
    rng = np.random.default_rng(seed)
    lags, offsets, covs = random_modes(rng, K, n, 1, spread=1.0)
    F = np.ones((n_series, K), dtype=bool)
    ys, zs = sample_series(rng, lags, offsets, covs, F, [total // n_series + 1] * n_series, mean_duration=60)
    pooled = np.concatenate(ys)
    xs = [(y - pooled.mean(0)) / pooled.std(0) for y in ys]
    X = np.concatenate([regressors(x, 1) for x in xs])
    lengths = np.array([len(x) - 1 for x in xs])
    data = ChainData(X=X, n=n, starts=np.concatenate([[0], np.cumsum(lengths)]), prior=mniw.default_prior(xs, 1))
    cfg = ChainConfig(n_iter=1, burn_in=0, gamma=5.0, c=1.0, alpha=1.0, kappa=25.0, split_merge=3)
    state = ChainState(data, cfg, np.random.default_rng(1))
    state.z = np.concatenate([z[1:] for z in zs])
    state.F = F.copy()
    state.invalidate()
    state.sample_eta()
    state.sample_theta()
    return state


def time_parts(state: ChainState, repeats: int, clock=time.process_time) -> dict:
    parts = {"z": [], "params": [], "features": [], "split_merge": []}
    for _ in range(repeats):
        t0 = clock()
        state.ll_series[:] = np.nan
        if state.data.N > 1:
            state.shared_flips()
        state.birth_death()
        t1 = clock()
        state.sample_z()
        state.counts()
        t2 = clock()
        for _ in range(state.cfg.split_merge):
            split_merge(state)
        t3 = clock()
        state.sample_eta()
        state.sample_theta()
        state.eta, state.alpha, state.kappa = hyper.update_alpha_kappa(state.rng, state.eta, state.F,
                                                                       state.alpha, state.kappa)
        state.gamma = hyper.update_gamma(state.rng, state.F, state.c)
        state.c = hyper.update_c(state.rng, state.F, state.gamma, state.c)
        t4 = clock()
        parts["features"].append(t1 - t0)
        parts["z"].append(t2 - t1)
        parts["split_merge"].append(t3 - t2)
        parts["params"].append(t4 - t3)
    return {k: float(np.median(v)) for k, v in parts.items()}


def stress(folder: Path, seed: int, similarity: float) -> None:
    """Default ``learn --order 1`` on a mocap-like set written to ``folder``; prints time and quality."""
    rng = np.random.default_rng(seed)
    lengths = tuple(int(v) for v in rng.integers(600, 1001, 6))
    series, labels = mocap_like(rng, lengths=lengths, similarity=similarity)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, y in enumerate(series):
        paths.append(str(folder / f"seq{i}.csv"))
        np.savetxt(paths[-1], y, delimiter=",", fmt="%.4f", comments="",
                   header=",".join(f"joint{j}" for j in range(y.shape[1])))
    seg = folder / "seg.json"
    cmd = [sys.executable, "-m", "pctl_varpomdp.cli", "learn", *paths, "--order", "1", "--out",
           str(folder / "model.json"), "--segmentation", str(seg), "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    est = [np.asarray(s["modes"]) for s in json.loads(seg.read_text())["series"]]
    print(f"mocap-like stress (seed {seed}, similarity {similarity}, {sum(lengths)} frames, 12 channels, "
          f"{num_modes(labels)} behaviours): learn wall {wall:.0f} s, Hamming {hamming_distance(labels, est):.3f}, "
          f"{num_modes(est)} modes")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--stress", metavar="DIR", type=Path, help="run the mocap-like learn stress test in DIR")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--similarity", type=float, default=0.5)
    args = ap.parse_args()
    if args.stress:
        stress(args.stress, args.seed, args.similarity)
        return
    for n_series in (1, 4):
        state = make_state(n_series)
        T = state.data.X.shape[0]
        time_parts(state, 3)   # warm-up
        cpu = time_parts(state, args.repeats)
        wall = time_parts(state, args.repeats, time.perf_counter)
        print(f"{n_series} series, {T} steps, n=12, r=1, active modes {np.unique(state.z).size}  "
              f"(median of {args.repeats} sweeps; CPU time | wall clock)")
        cpu["z+params"], wall["z+params"] = cpu["z"] + cpu["params"], wall["z"] + wall["params"]
        cpu["total"] = sum(cpu[k] for k in ("z", "params", "features", "split_merge"))
        wall["total"] = sum(wall[k] for k in ("z", "params", "features", "split_merge"))
        for k in cpu:
            print(f"  {k:12s} {cpu[k] * 1e3:8.2f} ms/iter {cpu[k] / T * 1e6:7.2f} us/step | "
                  f"{wall[k] * 1e3:8.2f} ms/iter {wall[k] / T * 1e6:7.2f} us/step")


if __name__ == "__main__":
    main()
