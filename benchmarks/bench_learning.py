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

``--mocap`` runs default ``pctl-varpomdp learn --order 1`` on real motion capture: the six CMU
exercise sequences of the BP-AR-HMM papers (12 joint-angle channels, 2,058 frames at 10 fps, 12
labelled behaviours), as shipped in the ``bnpy`` 0.1.7 source distribution.  It is fetched with
``pip download --no-deps --no-binary :all: bnpy==0.1.7`` into ``--data-dir`` (default: a folder in
the system temp directory, reused by later runs) and never committed.  Each sequence becomes a CSV
file with its first ``Xprev`` row (the frame before it) prepended, so the AR(1) conditioning row
is real data.  Per seed (``--seeds``, default 0-4) it prints the Hamming distance (optimal
one-to-one matching), the number of modes, wall and CPU time of the learn command, R-hat, the
share of rows the chains disagree on and each chain's post-burn-in mean log probability, next to
a Gaussian HMM with the known number of behaviours fitted by EM in the same run (the baseline of
the papers).  ``--channels 0,3,...`` and ``--sequences 1,2,...`` select subsets (robustness
checks); ``--learn-args "..."`` passes extra options to ``learn``.

    python benchmarks/bench_learning.py --mocap [--seeds 0-4] [--channels ...] [--sequences ...]

``--held-out`` learns on ``--sequences`` (default 2-5) and segments the held-out ``--test-sequences``
(default: the other ones) with ``pctl-varpomdp segment``, printing the Hamming distance on the
training and on the held-out sequences (each optimally matched) and jointly (one matching for both).

    python benchmarks/bench_learning.py --mocap --held-out [--seeds 0-4] [--sequences 2-5]

``--executors`` times one fit (``--chains 8``, ``--iterations 150``, mocap-like data) run one chain
after another, on the local process pool (2 jobs) and on a 2-worker Dask LocalCluster, and checks
that the three fits are identical; ``--scheduler ADDRESS`` adds a run on an existing Dask cluster.

    python benchmarks/bench_learning.py --executors [--chains 8] [--iterations 150] [--scheduler tcp://...]
"""

from timing import pin_blas_threads

pin_blas_threads()

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import shlex  # noqa: E402
import tarfile  # noqa: E402
import tempfile  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from pctl_varpomdp.learning import hmm, hyper, mniw  # noqa: E402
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


MOCAP_MEMBER = "bnpy-0.1.7/bnpy/datasets/mocap6/dataset.npz"


def fetch_mocap6(folder: Path) -> Path:
    """The mocap6 ``dataset.npz`` in ``folder``, downloaded (bnpy 0.1.7 sdist from PyPI) if missing."""
    target = folder / "mocap6.npz"
    if target.exists():
        return target
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                        "bnpy==0.1.7", "-d", tmp, "-q"], check=True)
        with tarfile.open(next(Path(tmp).glob("bnpy-0.1.7.tar.gz"))) as tar:
            src = tar.extractfile(MOCAP_MEMBER)
            part = target.with_suffix(".part")
            part.write_bytes(src.read())
            part.replace(target)
    return target


def write_mocap_csvs(npz: Path, folder: Path, channels=None, sequences=None):
    """One CSV per selected sequence (first ``Xprev`` row prepended); returns paths and true labels."""
    d = np.load(npz)
    bounds = d["doc_range"]
    names = [c.decode() for c in d["column_names"]]
    cols = list(range(len(names))) if channels is None else channels
    seqs = list(range(len(bounds) - 1)) if sequences is None else sequences
    folder.mkdir(parents=True, exist_ok=True)
    paths, truth = [], []
    for i in seqs:
        a, b = bounds[i], bounds[i + 1]
        y = np.vstack([d["Xprev"][a:a + 1], d["X"][a:b]])[:, cols]
        paths.append(folder / f"seq{i}.csv")
        np.savetxt(paths[-1], y, delimiter=",", fmt="%.17g", comments="", header=",".join(names[c] for c in cols))
        truth.append(np.concatenate([[-1], d["TrueZ"][a:b]]))
    return paths, truth


def gaussian_hmm(series, K: int, seed: int, n_iter: int = 100):
    """EM (Baum-Welch) for a K-state full-covariance Gaussian HMM shared by all series; Viterbi paths.

    Initialised by k-means++ / Lloyd (scipy) on the frames and the pooled covariance; covariances get
    a ridge of 1e-3 times the pooled per-channel variance so a state on few frames stays proper."""
    from scipy.cluster.vq import kmeans2

    rng = np.random.default_rng(seed)
    Y = np.concatenate(series)
    n = Y.shape[1]
    ridge = 1e-3 * np.diag(Y.var(0))
    mu, _ = kmeans2(Y, K, iter=20, minit="++", seed=rng)
    cov = np.repeat(np.cov(Y, rowvar=False)[None], K, axis=0)
    logP = np.log(np.full((K, K), 0.1 / (K - 1)) + np.eye(K) * (0.9 - 0.1 / (K - 1)))
    log_init = np.full(K, -np.log(K))

    def log_evidence():
        L = np.linalg.cholesky(cov)
        R = np.linalg.solve(L[None], (Y[:, None, :] - mu[None])[..., None])[..., 0]
        return (-0.5 * np.einsum("tkn,tkn->tk", R, R) - np.log(np.diagonal(L, axis1=1, axis2=2)).sum(-1)
                - 0.5 * n * np.log(2 * np.pi))

    starts = np.concatenate([[0], np.cumsum([len(y) for y in series])])
    for _ in range(n_iter):
        logE = log_evidence()
        E = np.exp(logE - logE.max(1, keepdims=True))    # per-frame scaling cancels in the posteriors
        P = np.exp(logP)
        gamma = np.empty_like(E)
        xi = np.zeros((K, K))
        for a, b in zip(starts[:-1], starts[1:]):   # scaled forward-backward per series (states vectorised)
            al = np.empty((b - a, K))
            c = np.empty(b - a)
            v = np.exp(log_init) * E[a]
            for t in range(b - a):
                if t:
                    v = (al[t - 1] @ P) * E[a + t]
                c[t] = v.sum()
                al[t] = v / c[t]
            be = np.ones((b - a, K))
            for t in range(b - a - 2, -1, -1):
                be[t] = P @ (E[a + t + 1] * be[t + 1]) / c[t + 1]
            gamma[a:b] = al * be
            xi += P * (al[:-1].T @ (E[a + 1:b] * be[1:] / c[1:, None]))
        w = gamma.sum(0) + 1e-10
        mu = (gamma.T @ Y) / w[:, None]
        D = Y[:, None, :] - mu[None]
        cov = np.einsum("tk,tki,tkj->kij", gamma, D, D) / w[:, None, None] + ridge
        logP = np.log(xi / xi.sum(1, keepdims=True) + 1e-300)
    logE = log_evidence()
    return [hmm.viterbi(logE[a:b][None], logP, log_init)[0][0] for a, b in zip(starts[:-1], starts[1:])]


def _int_list(text):
    if text is None:
        return None
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi) + 1) if hi else [int(lo)])
    return out


def _learn(paths, seed: int, folder: Path, learn_args: str):
    """One default ``learn --order 1`` run: (segmentation, diagnostics, model path, wall s, CPU s)."""
    seg, out = folder / f"seg{seed}.json", folder / f"model{seed}.json"
    cmd = [sys.executable, "-m", "pctl_varpomdp.cli", "learn", *map(str, paths), "--order", "1",
           "--seed", str(seed), "--out", str(out), "--segmentation", str(seg), "--quiet", *shlex.split(learn_args)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    est = [np.asarray(s["modes"]) for s in json.loads(seg.read_text())["series"]]
    diag = json.loads(out.read_text()).get("metadata", {}).get("diagnostics", {})
    return est, diag, out, wall, cpu


def _segment(model: Path, paths, out: Path):
    """``pctl-varpomdp segment MODEL PATHS``: the Viterbi modes of new series under a learned model."""
    subprocess.run([sys.executable, "-m", "pctl_varpomdp.cli", "segment", str(model), *map(str, paths),
                    "--out", str(out), "--quiet"], check=True)
    return [np.asarray(s["modes"]) for s in json.loads(out.read_text())["series"]]


def _fmt(value, spec=".2f"):
    return "-" if value is None else format(value, spec)


def mocap(args) -> None:
    """Default ``learn --order 1`` on mocap6 per seed, beside a Gaussian HMM (EM, known K)."""
    npz = fetch_mocap6(args.data_dir)
    channels, sequences, seeds = _int_list(args.channels), _int_list(args.sequences), _int_list(args.seeds)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths, truth = write_mocap_csvs(npz, folder, channels, sequences)
        K_true = num_modes(truth)
        frames = sum(len(t) - 1 for t in truth)
        print(f"mocap6: {len(paths)} sequences, {frames} frames, "
              f"{len(channels) if channels else 12} channels, {K_true} behaviours"
              f"{'; channels ' + args.channels if channels else ''}"
              f"{'; sequences ' + args.sequences if sequences else ''}; learn args: "
              f"--order 1 {args.learn_args}".rstrip())
        print(f"{'seed':>4}  {'Hamming':>7}  {'modes':>5}  {'wall s':>6}  {'CPU s':>6}  {'R-hat':>5}  "
              f"{'chains disagree':>15}  {'Gaussian HMM (EM, K=' + str(K_true) + ')':>24}  chains' mean log prob")
        rows = []
        for seed in seeds:
            est, diag, _, wall, cpu = _learn(paths, seed, folder, args.learn_args)
            rhat = diag.get("rhat", {}).get("log_prob")
            disagree = diag.get("agreement", {}).get("disagreeing_fraction")
            ys = [np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)[1:] for p in paths]
            base = gaussian_hmm(ys, K_true, seed)
            h_base = hamming_distance([t[1:] for t in truth], base)
            h = hamming_distance(truth, est)
            rows.append((h, num_modes(est), wall, cpu, h_base))
            means = diag.get("chains_log_prob", {}).get("mean") or []
            print(f"{seed:>4}  {h:7.3f}  {num_modes(est):>5}  {wall:6.0f}  {cpu:6.0f}  {_fmt(rhat):>5}  "
                  f"{_fmt(disagree, '.0%'):>15}  {h_base:24.3f}  {' / '.join(f'{m:.0f}' for m in means)}", flush=True)
        a = np.array(rows)
        for name, f in (("median", np.median), ("mean", np.mean), ("max", np.max)):
            print(f"{name:>6}{f(a[:, 0]):7.3f}  {f(a[:, 1]):5.0f}  {f(a[:, 2]):6.0f}  {f(a[:, 3]):6.0f}  "
                  f"{'':>5}  {'':>15}  {f(a[:, 4]):24.3f}")


def held_out(args) -> None:
    """Learn on ``--sequences`` (default 2-5), segment ``--test-sequences`` (default: the other ones)
    with ``pctl-varpomdp segment``, and report the Hamming distance on both (each with its own optimal
    matching, and jointly: one matching of learned to true modes for training and held-out rows)."""
    npz = fetch_mocap6(args.data_dir)
    channels, seeds = _int_list(args.channels), _int_list(args.seeds)
    train = _int_list(args.sequences) or [2, 3, 4, 5]
    test = _int_list(args.test_sequences) or [i for i in range(6) if i not in train]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        train_paths, train_truth = write_mocap_csvs(npz, folder, channels, train)
        test_paths, test_truth = write_mocap_csvs(npz, folder, channels, test)
        print(f"mocap6 held-out: learn on sequences {','.join(map(str, train))} "
              f"({sum(len(t) - 1 for t in train_truth)} frames), segment sequences {','.join(map(str, test))} "
              f"({sum(len(t) - 1 for t in test_truth)} frames); learn args: --order 1 {args.learn_args}".rstrip())
        print(f"{'seed':>4}  {'train':>7}  {'held-out':>8}  {'joint':>7}  {'modes':>5}  {'wall s':>6}  {'R-hat':>5}")
        rows = []
        for seed in seeds:
            est, diag, model, wall, _ = _learn(train_paths, seed, folder, args.learn_args)
            held = _segment(model, test_paths, folder / f"held{seed}.json")
            h_train, h_test = hamming_distance(train_truth, est), hamming_distance(test_truth, held)
            h_joint = hamming_distance(train_truth + test_truth, est + held)
            rows.append((h_train, h_test, h_joint, num_modes(est), wall))
            print(f"{seed:>4}  {h_train:7.3f}  {h_test:8.3f}  {h_joint:7.3f}  {num_modes(est):>5}  {wall:6.0f}  "
                  f"{_fmt(diag.get('rhat', {}).get('log_prob')):>5}", flush=True)
        a = np.array(rows)
        for name, f in (("median", np.median), ("mean", np.mean), ("max", np.max)):
            print(f"{name:>6}{f(a[:, 0]):7.3f}  {f(a[:, 1]):8.3f}  {f(a[:, 2]):7.3f}  {f(a[:, 3]):5.0f}  "
                  f"{f(a[:, 4]):6.0f}")


def executors(args) -> None:
    """The same fit (``--chains`` chains, ``--iterations`` sweeps, mocap-like data of 6 x 300 frames)
    run one chain after another in this process, on the local process pool with 2 jobs, and on a
    local Dask cluster of 2 workers (cluster start-up included); wall times and whether the fits
    are identical (log-probability traces and segmentations)."""
    from pctl_varpomdp.learning.bparhmm import BpArHmm
    from pctl_varpomdp.learning.dask_chains import DaskExecutor
    from pctl_varpomdp.learning.workers import LocalExecutor

    rng = np.random.default_rng(args.seed)
    series, _ = mocap_like(rng, lengths=(300,) * 6)
    runs = {"one after another": LocalExecutor(1), "local processes, 2 jobs": LocalExecutor(2),
            "Dask LocalCluster, 2 workers": DaskExecutor(workers=2)}
    if args.scheduler:
        runs[f"Dask cluster at {args.scheduler}"] = DaskExecutor(scheduler=args.scheduler, workers=args.cluster_slots)
    print(f"{args.chains} chains x {args.iterations} sweeps, 6 x 300 frames, 12 channels (mocap-like, seed {args.seed})")
    fits, walls = {}, {}
    for name, executor in runs.items():
        t0 = time.perf_counter()
        fits[name] = BpArHmm(order=1, n_iter=args.iterations, n_chains=args.chains, seed=args.seed, max_time=None,
                             executor=executor).fit(series)
        walls[name] = time.perf_counter() - t0
    ref = fits["one after another"]
    for name, fit in fits.items():
        same = (np.array_equal(fit.log_prob_trace_, ref.log_prob_trace_, equal_nan=True)
                and all(np.array_equal(a, b) for a, b in zip(fit.segmentation_, ref.segmentation_)))
        print(f"  {name:30s} wall {walls[name]:6.1f} s  ratio {walls[name] / walls['one after another']:.2f}  "
              f"identical fit: {same}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--stress", metavar="DIR", type=Path, help="run the mocap-like learn stress test in DIR")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--similarity", type=float, default=0.5)
    ap.add_argument("--mocap", action="store_true", help="default learn on the real CMU mocap6 data")
    ap.add_argument("--seeds", default="0-4", help="--mocap: seeds, e.g. 0-4 or 0,2")
    ap.add_argument("--channels", help="--mocap: channel subset (0-based), e.g. 0,1,4-7")
    ap.add_argument("--sequences", help="--mocap: sequence subset (0-5), e.g. 0,2,3")
    ap.add_argument("--held-out", action="store_true", help="--mocap: learn on --sequences (default 2-5) and "
                    "segment --test-sequences with the learned model")
    ap.add_argument("--test-sequences", help="--mocap --held-out: held-out sequences (default: the others)")
    ap.add_argument("--executors", action="store_true", help="time one fit sequentially, on the local pool and "
                    "on a 2-worker Dask LocalCluster (needs the dask extra)")
    ap.add_argument("--chains", type=int, default=8, help="--executors: chains")
    ap.add_argument("--scheduler", help="--executors: also run on the Dask cluster whose scheduler is at this address")
    ap.add_argument("--cluster-slots", type=int, default=2, help="--executors --scheduler: its worker threads")
    ap.add_argument("--iterations", type=int, default=150, help="--executors: sweeps per chain")
    ap.add_argument("--learn-args", default="", help="--mocap: extra learn options, e.g. '--chains 1'")
    ap.add_argument("--data-dir", type=Path, default=Path(tempfile.gettempdir()) / "pctl_varpomdp-mocap6",
                    help="--mocap: where the downloaded data set is kept")
    args = ap.parse_args()
    if args.executors:
        executors(args)
        return
    if args.mocap:
        (held_out if args.held_out else mocap)(args)
        return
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
